"""The simulated robot: runs a scenario in the Drake touch world and streams it to a DigiTact server.

It plays the scripted user's steps (draw, tap, wait for the arm to move, ...),
executes the motion commands task clients send it through the server (move
to, stop, resume, cancel) and reports their progress back on its state stream.
"""

import logging
import queue
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.clients.simulation.arm_touch import double_tap, push, tap
from digitact.clients.simulation.live import PARK_LEAD_S, LiveArm
from digitact.clients.simulation.scenario_files import Scenario, Step
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.writers import Writer
from digitact.service.models import RobotModel
from digitact_client.commands import Command, CommandStatus

__all__ = ["SimRobot", "SimRobotResult"]

log = logging.getLogger("digitact.sim_robot")

# After the arm is back and the finger unparked, it settles before the next stroke [s].
FINGER_SETTLE_S = 0.5
# A stroke starts this long after its step begins (the finger descends from hover) [s].
STROKE_LEAD_S = 0.3


@dataclass
class SimRobotResult:
    """What a run did."""

    samples: int = 0
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    steps_done: int = 0
    digits_drawn: list[int] = field(default_factory=list)
    commands: list[str] = field(default_factory=list)
    """'kind:id' of every command executed, in order."""
    failure: str = ""
    """Why the scenario stopped early (a wait_for that timed out), else empty."""


class SimRobot:
    """Streams one scenario's simulated robot to a server (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        client: DigiTactClient | None,
        *,
        robot_id: str | None = None,
        realtime: bool = True,
        batch: int = 10,
        noise_nm: float = 0.02,
        tail_s: float = 2.0,
        keep_alive: threading.Event | None = None,
        meshcat=None,
    ) -> None:
        self.scenario = scenario
        self.client = client
        self.robot_id = robot_id or scenario.robot_id
        self.realtime = realtime
        self.batch = batch
        self.noise_nm = noise_nm
        self.tail_s = tail_s
        self.keep_alive = keep_alive
        self.meshcat = meshcat
        self.stop = threading.Event()
        self.result = SimRobotResult()
        self._commands: queue.Queue[Command] = queue.Queue()
        self._rng = np.random.default_rng(scenario.seed)
        writer = Writer.random(f"scenario-{scenario.seed}", self._rng)
        # The same hand (size, slant, speed, press, ...) in the scenario's style family, if it names one.
        self._writer = writer if scenario.style is None else replace(writer, style_family=scenario.style)

    @property
    def writer(self) -> Writer:
        """The scripted user's hand: its style family is the scenario's ``style`` (if it names one)."""
        return self._writer

    # --- the run -----------------------------------------------------------------------------

    def run(self) -> SimRobotResult:
        """Streams until the scenario (and its tail) is over; grpc.RpcError if the server refuses."""
        started = time.perf_counter()
        listener = threading.Thread(target=self._listen, name="sim-robot-commands", daemon=True)
        listener.start()
        try:
            for _ in self.client.stream_robot_state(self.robot_id, self._messages(), reply="none"):
                pass
        finally:
            self.stop.set()
            self.result.wall_s = time.perf_counter() - started
        return self.result

    def _listen(self) -> None:
        try:
            for command in self.client.commands(self.robot_id, stop=self.stop):
                self._commands.put(command)
        except Exception as error:
            if not self.stop.is_set():
                log.warning("no motion commands for %s: %s", self.robot_id, error)

    def _messages(self):
        model = RobotModel()
        q_start = home_pose(model) if self.scenario.pose == "home" else np.asarray(self.scenario.pose, float)
        arm = self._make_arm(q_start)
        self._arm, self._q_start = arm, q_start
        steps = list(self.scenario.steps)
        busy_until, step_started, step = 0.0, 0.0, None
        self._parked = False
        self._unparked_at = 0.0
        self._state_since: float | None = None
        end_at = None
        dt = self.batch / arm.config.sample_rate_hz
        while not self.stop.is_set():
            now = arm.time
            statuses = self._apply_commands(now)
            finished = arm.planner.update(now)
            if finished is not None:
                statuses.append(CommandStatus(finished, "done"))
            self._park_while_away(now)
            # The scripted user: start the next step once the last is over and it can be done.
            while end_at is None and now >= busy_until:
                if step is None:
                    if not steps:
                        end_at = now + self.tail_s
                        break
                    step, step_started = steps.pop(0), now
                outcome = self._try_step(step, now, now - step_started)
                if outcome is None:
                    break  # waiting (for the arm, or for a wait_for state)
                busy_until, step = outcome, None
                self.result.steps_done += 1
            if self.result.failure:
                break
            if end_at is not None and now >= end_at and not (self.keep_alive and self.keep_alive.is_set()):
                break
            if statuses:
                yield statuses
            samples = arm.advance(now + dt)
            if samples.t.size:
                tau = samples.tau_measured
                if self.noise_nm:
                    tau = tau + self._rng.normal(0.0, self.noise_nm, tau.shape)
                self.result.samples += samples.t.size
                yield RobotSampleBatch(samples.t, samples.q, samples.v, tau)
        self.result.sim_time_s = arm.time

    def _make_arm(self, q_start: np.ndarray) -> LiveArm:
        return LiveArm(q_start, meshcat=self.meshcat, realtime_rate=1.0 if self.realtime else 0.0)

    # --- the scripted user ---------------------------------------------------------------------

    def _try_step(self, step: Step, now: float, waited: float) -> float | None:
        """Starts ``step`` if it can start now; returns when it is over (None: not yet)."""
        arm = self._arm
        if step.action == "wait":
            return now + float(step.value)
        if step.action == "wait_for":
            if arm.planner.state != step.value:
                self._state_since = None
            elif self._state_since is None:
                self._state_since = now
            if self._state_since is not None and now - self._state_since >= step.hold_s:
                self._state_since = None
                return now
            if waited > step.timeout_s:
                self.result.failure = f"wait_for {step.value}: not reached within {step.timeout_s:.0f} s"
            return None
        if step.action == "draw":
            if self._parked or now < self._unparked_at + FINGER_SETTLE_S:
                return None  # the arm is away or just back: the finger cannot reach the pad yet
            plan = self._writer.plan(int(step.value), step.variant, self._rng, rate_hz=arm.config.sample_rate_hz)
            self.result.digits_drawn.append(int(step.value))
            return arm.draw(plan, now + STROKE_LEAD_S) + 0.2
        if step.action in ("tap", "double_tap", "push"):
            make = {"tap": tap, "double_tap": double_tap, "push": push}[step.action]
            return arm.touch(make(int(step.value), now + 0.05)) + 0.1
        if step.action == "move":
            self._start_motion(now, np.asarray(step.value), step.duration_s, "scenario-move")
            return now + PARK_LEAD_S + step.duration_s
        raise AssertionError(step.action)

    # --- motion commands -------------------------------------------------------------------------

    def _start_motion(self, now: float, q: np.ndarray, duration_s: float, command_id: str) -> None:
        arm = self._arm
        if not self._parked:
            arm.park_finger(now)
            self._parked = True
        # A motion from rest first waits for the finger to be out of the way.
        delay = PARK_LEAD_S if arm.planner.state == "idle" else 0.0
        arm.planner.move_to(now, q, duration_s, command_id, delay_s=delay)

    def _park_while_away(self, now: float) -> None:
        """Unparks the finger once the arm rests at its start pose again."""
        arm = self._arm
        if self._parked and arm.planner.state == "idle":
            q_d, _ = arm.planner.desired(now)
            if np.max(np.abs(q_d - self._q_start)) < 1e-3:
                arm.unpark_finger(now)
                self._parked = False
                self._unparked_at = now

    def _apply_commands(self, now: float) -> list[CommandStatus]:
        statuses = []
        planner = self._arm.planner
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return statuses
            self.result.commands.append(f"{command.kind}:{command.command_id}")
            log.info("command %s %s %s", command.kind, command.command_id, command.label)
            if command.kind == "move_to":
                if planner.state != "idle":
                    cancelled = planner.cancel(now)
                    statuses.append(CommandStatus(cancelled, "cancelled", "replaced by a new motion"))
                self._start_motion(now, np.asarray(command.q), command.duration_s, command.command_id)
                statuses += [
                    CommandStatus(command.command_id, "accepted"),
                    CommandStatus(command.command_id, "running"),
                ]
            elif command.kind == "stop":
                stopped = planner.stop(now)
                if stopped is not None:
                    statuses.append(CommandStatus(stopped, "paused", f"stopped by {command.command_id}"))
            elif command.kind == "resume":
                resumed = planner.resume(now)
                if resumed is not None:
                    statuses.append(CommandStatus(resumed, "running", f"resumed by {command.command_id}"))
                else:
                    statuses.append(CommandStatus(command.command_id, "failed", "nothing to resume"))
            elif command.kind == "cancel":
                cancelled = planner.cancel(now)
                if cancelled is not None:
                    statuses.append(CommandStatus(cancelled, "cancelled", f"cancelled by {command.command_id}"))
