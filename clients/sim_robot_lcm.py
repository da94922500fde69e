"""The simulated robot on Drake's iiwa driver wire: ``IIWA_STATUS`` out every 5 ms, ``IIWA_COMMAND`` in.

``LcmSimRobot`` plays the same scenario as ``SimRobot`` (the scripted user
draws, taps, waits for the arm), but it talks LCM as drake-iiwa-driver does:
each 5 ms it publishes an ``lcmt_iiwa_status`` of the Drake world's arm
(τ_measured link-side, as the iiwa measures it), and its arm's controller
tracks the joint positions of the latest ``lcmt_iiwa_command`` (with their
finite-difference velocity), holding the start pose until the first command
and the last one when they stop, as the driver does. A bridge
(``digitact lcm-bridge``) connects it to the service.

What the scripted user sees of the arm is its commands: it is ``moving`` while
they change, ``idle`` at rest at its start pose and ``paused`` at rest anywhere
else (the wire says nothing of why it rests). The fingertip leaves the pad after each stroke (the arm may move
at any time: no motion command announces it) and comes back for the next one
once the arm rests at its start pose.

Drake's ``IiwaStatusSender``/``IiwaCommandReceiver`` talk through ``DrakeLcm``,
whose ``memq://`` is not the ``lcm`` package's; the messages are filled here as
``IiwaStatusSender`` fills them (``tests/test_lcm_bridge.py`` compares the bytes).
"""

import logging
import threading
import time

import lcm
import numpy as np

from digitact.clients.client import RobotSampleBatch
from digitact.clients.lcm_wire import (
    COMMAND_CHANNEL,
    STATUS_CHANNEL,
    STATUS_PERIOD_S,
    LcmWireError,
    decode_command,
    status_message,
)
from digitact.clients.sim_robot import SimRobot, SimRobotResult
from digitact.clients.simulation.arm import ArmSimulationConfig
from digitact.clients.simulation.live import LiveArm
from digitact.clients.simulation.scenario_files import Scenario, Step
from digitact.service.models import NUM_JOINTS

__all__ = ["CommandFollower", "LcmSimRobot"]

log = logging.getLogger("digitact.sim_robot")

# The arm counts as moving this long after its command last changed [s].
MOVING_FOR_S = 0.05
# Without a new command for this long the command holds (velocity zero) [s]; a status may be up to a
# period late on its grid (steps of the world do not always end on it), its command a period after.
STALE_COMMAND_S = 3 * STATUS_PERIOD_S
# How close to the start pose the arm must rest before the finger comes back to the pad [rad].
AT_START_RAD = 1e-3
# Fast runs wait this long [s, wall clock] for the command answering each status (lock-step with the bridge).
LOCKSTEP_TIMEOUT_S = 1.0


class CommandFollower:
    """The sim arm's reference from IIWA_COMMAND messages; a MotionPlanner's stand-in for ``LiveArm``."""

    def __init__(self, q_start: np.ndarray) -> None:
        self.q_start = np.asarray(q_start, float).copy()
        self._q = self.q_start.copy()
        self._v = np.zeros(NUM_JOINTS)
        self._mean_v = np.zeros(NUM_JOINTS)
        self._a = np.zeros(NUM_JOINTS)
        self._utime: int | None = None
        self._changed_at = -np.inf
        self._now = 0.0
        self._arrived = threading.Condition()
        self.commands = 0

    def on_command(self, q: np.ndarray, utime: int) -> None:
        """A new command (the pump's thread): position ``q`` [rad] answering the status of ``utime`` [µs]."""
        q = np.asarray(q, float)
        with self._arrived:
            t = utime * 1e-6
            if self._utime is not None and utime > self._utime:
                dt = (utime - self._utime) * 1e-6
                mean_v = (q - self._q) / dt  # the velocity half a period ago
                self._a = (mean_v - self._mean_v) / dt
                self._mean_v = mean_v
                self._v = mean_v + self._a * dt / 2
            if (q != self._q).any():
                self._changed_at = t
            self._q, self._utime = q.copy(), utime
            self.commands += 1
            self._arrived.notify_all()

    def wait_for(self, utime: int, timeout_s: float) -> bool:
        """Waits until the command answering the status of ``utime`` is here; False on timeout."""
        with self._arrived:
            return self._arrived.wait_for(lambda: self._utime is not None and self._utime >= utime, timeout_s)

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, v_d) for the arm's controller at ``t``: the last command carried on with its velocity and
        acceleration, as the robot's interpolator smooths between commands (a position or velocity that
        steps every 5 ms shakes the arm's torques at 200 Hz), for at most STALE_COMMAND_S; then it holds."""
        with self._arrived:
            if self._utime is None:
                return self._q.copy(), np.zeros(NUM_JOINTS)
            age = t - self._utime * 1e-6
            ahead = min(max(age, 0.0), STALE_COMMAND_S)
            q = self._q + self._v * ahead + 0.5 * self._a * ahead * ahead
            v = self._v + self._a * ahead if age < STALE_COMMAND_S else np.zeros(NUM_JOINTS)
            return q, v

    def update(self, t: float) -> None:
        """Notes the time (the simulated robot calls it each step); no motion of its own ever finishes."""
        self._now = t

    @property
    def state(self) -> str:
        """``moving`` while the commands change; at rest, ``idle`` at the start pose and ``paused`` elsewhere."""
        if self._now - self._changed_at <= MOVING_FOR_S:
            return "moving"
        with self._arrived:
            at_start = np.max(np.abs(self._q - self.q_start)) < AT_START_RAD
        return "idle" if at_start else "paused"


class LcmSimRobot(SimRobot):
    """A scenario's simulated robot on LCM (see the module docstring); ``run`` until the scenario is over."""

    def __init__(
        self,
        scenario: Scenario,
        lc: lcm.LCM,
        *,
        realtime: bool = True,
        noise_nm: float = 0.02,
        tail_s: float = 2.0,
        status_channel: str = STATUS_CHANNEL,
        command_channel: str = COMMAND_CHANNEL,
        lockstep: bool | None = None,
        meshcat=None,
    ) -> None:
        # One status per step of the world (5 samples of its 1 kHz: 5 ms).
        batch = round(STATUS_PERIOD_S * ArmSimulationConfig().sample_rate_hz)
        super().__init__(
            scenario, None, realtime=realtime, batch=batch, noise_nm=noise_nm, tail_s=tail_s, meshcat=meshcat
        )
        self.lc = lc
        self.status_channel, self.command_channel = status_channel, command_channel
        self.lockstep = (not realtime) if lockstep is None else lockstep
        self.follower: CommandFollower | None = None
        self.statuses_published = 0
        self._subscription = None

    def run(self) -> SimRobotResult:
        """Publishes statuses and follows commands until the scenario (and its tail) is over."""
        started = time.perf_counter()
        self._subscription = self.lc.subscribe(self.command_channel, self._on_command)
        late = False
        period_us, sample_us = round(STATUS_PERIOD_S * 1e6), round(1e6 / ArmSimulationConfig().sample_rate_hz)
        try:
            for item in self._messages():
                if not isinstance(item, RobotSampleBatch):
                    continue  # no command statuses here: the bridge reports them
                for k in range(len(item.t)):
                    # A fixed 5 ms grid, on the last sample of each step of the world: it is 1 ms old
                    # then (the recorder's lag), about the latency of a real arm's status.
                    utime = round(item.t[k] * 1e6)
                    if utime % period_us != period_us - sample_us:
                        continue
                    msg = status_message(utime, item.q[k], item.v[k], item.tau_measured[k], q_commanded=self._q_d())
                    self.lc.publish(self.status_channel, msg.encode())
                    self.statuses_published += 1
                    if self.lockstep and self.follower.commands and not late:
                        if not self.follower.wait_for(utime, LOCKSTEP_TIMEOUT_S):
                            late = True
                            wait = LOCKSTEP_TIMEOUT_S
                            log.warning("no %s within %.1f s: no longer waiting", self.command_channel, wait)
        finally:
            self.stop.set()
            self.lc.unsubscribe(self._subscription)
            self.result.wall_s = time.perf_counter() - started
        return self.result

    def _q_d(self) -> np.ndarray:
        return self.follower.desired(self._arm.time)[0]

    def _on_command(self, channel: str, data: bytes) -> None:
        try:
            msg = decode_command(channel, data)
        except LcmWireError as error:
            log.warning("%s; ignored", error)
            return
        if self.follower is not None:
            self.follower.on_command(np.asarray(msg.joint_position, float), int(msg.utime))

    # --- SimRobot's hooks ------------------------------------------------------------------------

    def _make_arm(self, q_start: np.ndarray) -> LiveArm:
        self.follower = CommandFollower(q_start)
        return LiveArm(
            q_start, meshcat=self.meshcat, realtime_rate=1.0 if self.realtime else 0.0, planner=self.follower
        )

    def _park_while_away(self, now: float) -> None:
        """The finger comes back only for a stroke (see ``_try_step``)."""

    def _try_step(self, step: Step, now: float, waited: float) -> float | None:
        if step.action == "move":
            self.result.failure = "a scenario 'move' step: over LCM the arm obeys IIWA_COMMAND only"
            return None
        if step.action == "draw" and self._parked:
            if self.follower.state == "idle":  # at rest at the start pose
                self._arm.unpark_finger(now)
                self._parked, self._unparked_at = False, now
            return None
        ends = super()._try_step(step, now, waited)
        if step.action == "draw" and ends is not None:
            self._arm.park_finger(ends)  # the user's hand leaves once the digit is drawn
            self._parked = True
        return ends
