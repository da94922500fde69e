"""The service's motion commands (move to, stop, resume, cancel) as joint position commands, one per robot status.

``CommandedMotion`` is what a bridge to a position-controlled arm keeps: it
starts holding the measured position, plans each ``move_to`` as a
minimum-jerk motion stretched to fit the joint limits, brakes to rest within
the acceleration limit on ``stop``/``cancel`` (and before a new motion replaces
a running one), holds where it came to rest, and ``resume`` continues a paused
motion from there. Every position it hands out has passed a ``RateLimiter``,
so no step is faster than the limits whatever the commands. It reports the
commands' progress as the simulated robot does (accepted, running, paused,
done, failed, cancelled).
"""

from dataclasses import dataclass

import numpy as np

from digitact.clients.rate_limiter import JointLimits, RateLimiter
from digitact.service.models import NUM_JOINTS
from digitact_client.commands import Command, CommandStatus

__all__ = ["MIN_RESUME_S", "PLAN_MARGIN", "CommandedMotion"]

# Plans use this share of the limits; the rest is the rate limiter's room (rounding, 5 ms steps).
PLAN_MARGIN = 0.9
# Shortest time a resumed remainder of a motion may take [s] (as the simulated robot's planner).
MIN_RESUME_S = 0.5
# Minimum-jerk peaks per unit distance: velocity 15/8 Δ/T, acceleration 10/√3 Δ/T².
_PEAK_VELOCITY = 1.875
_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)


@dataclass
class _Move:
    """A minimum-jerk motion from rest to rest."""

    command_id: str
    q_from: np.ndarray
    q_to: np.ndarray
    t_start: float
    duration: float

    def at(self, t: float) -> np.ndarray:
        s = min(max((t - self.t_start) / self.duration, 0.0), 1.0)
        return self.q_from + (s**3 * (10 - 15 * s + 6 * s * s)) * (self.q_to - self.q_from)

    def remaining(self, t: float) -> float:
        return max(self.t_start + self.duration - t, 0.0)


@dataclass
class _Brake:
    """Constant deceleration from (q0, v0) at t0 to rest T later, every joint stopping together."""

    q0: np.ndarray
    v0: np.ndarray
    t0: float
    duration: float

    def at(self, t: float) -> np.ndarray:
        tau = min(max(t - self.t0, 0.0), self.duration)
        if self.duration == 0.0:
            return self.q0.copy()
        return self.q0 + self.v0 * (tau - tau * tau / (2.0 * self.duration))

    @property
    def end(self) -> np.ndarray:
        return self.q0 + self.v0 * self.duration / 2.0


class CommandedMotion:
    """See the module docstring. Times [s] are the robot's status clock; call ``step`` once per status."""

    def __init__(
        self,
        q_measured: np.ndarray,
        t: float,
        limits: JointLimits,
        *,
        position_lower: np.ndarray | None = None,
        position_upper: np.ndarray | None = None,
    ) -> None:
        q_measured = np.asarray(q_measured, float)
        self.limits = limits
        self.limiter = RateLimiter(q_measured, limits)
        self.position_lower = np.full(NUM_JOINTS, -np.inf) if position_lower is None else np.asarray(position_lower)
        self.position_upper = np.full(NUM_JOINTS, np.inf) if position_upper is None else np.asarray(position_upper)
        self.hold = q_measured.copy()
        self.t = t
        self._move: _Move | None = None  # the motion running (or braking, if _brake is set)
        self._brake: _Brake | None = None
        self._after_brake: str = "hold"  # "hold", "pause" or "start" (the next motion, _next)
        self._next: _Move | None = None
        self._paused: _Move | None = None  # what resume continues: the target and the time left

    @property
    def state(self) -> str:
        """``idle``, ``moving``, ``stopping`` (braking) or ``paused``."""
        if self._brake is not None:
            return "stopping"
        if self._move is not None:
            return "moving"
        return "paused" if self._paused is not None else "idle"

    # --- commands ----------------------------------------------------------------------------

    def command(self, command: Command, t: float) -> list[CommandStatus]:
        """Applies one command at ``t``; returns the statuses it causes at once."""
        if command.kind == "move_to":
            return self._move_to(command, t)
        if command.kind == "stop":
            running = self._running_id()
            if running is None or self._paused is not None or self._after_brake == "pause":
                return []
            self._start_brake("pause")
            return [CommandStatus(running, "paused", f"stopped by {command.command_id}")]
        if command.kind == "resume":
            return self._resume(command, t)
        if command.kind == "cancel":
            cancelled = self._running_id() or (self._paused.command_id if self._paused else None)
            if cancelled is None:
                return []
            self._paused = self._next = None
            if self._move is not None or self._brake is not None:
                self._start_brake("hold")
            return [CommandStatus(cancelled, "cancelled", f"cancelled by {command.command_id}")]
        return [CommandStatus(command.command_id, "failed", f"kind: {command.kind!r} is not a motion command")]

    def halt(self, t: float, reason: str) -> list[CommandStatus]:
        """Brakes and holds, abandoning any motion (e.g. the service went away); its status is failed."""
        abandoned = self._running_id() or (self._paused.command_id if self._paused else None)
        self._paused = self._next = None
        if self._move is not None or self._brake is not None:
            self._start_brake("hold")
        return [] if abandoned is None else [CommandStatus(abandoned, "failed", reason)]

    def _move_to(self, command: Command, t: float) -> list[CommandStatus]:
        problem = self._check_target(command.q)
        if problem:
            return [CommandStatus(command.command_id, "failed", problem)]
        statuses = []
        replaced = self._running_id() or (self._paused.command_id if self._paused else None)
        if replaced is not None:
            statuses.append(CommandStatus(replaced, "cancelled", f"replaced by {command.command_id}"))
        self._paused = None
        q_to = np.asarray(command.q, float)
        if self._move is not None or self._brake is not None:
            # Never from motion into another motion: brake to rest, then start (see _step_reference).
            self._start_brake("start")
            start, t_start = self._brake.end, self._brake.t0 + self._brake.duration
        else:
            start, t_start = self.hold, t
        duration, stretched = self._duration(q_to - start, command.duration_s)
        self._next = _Move(command.command_id, start.copy(), q_to, t_start, duration)
        if self._brake is None:
            self._move, self._next = self._next, None
        detail = f"{duration:.2f} s (the joint limits stretched it from {command.duration_s:.2f} s)"
        return [
            *statuses,
            CommandStatus(command.command_id, "accepted"),
            CommandStatus(command.command_id, "running", detail if stretched else ""),
        ]

    def _resume(self, command: Command, t: float) -> list[CommandStatus]:
        paused = self._paused
        if paused is not None:
            left = paused.duration  # the time that was left when it stopped
        elif self._brake is not None and self._after_brake == "pause" and self._move is not None:
            paused = self._move  # still braking from the stop: continue once at rest
            left = max(paused.remaining(self._brake.t0), MIN_RESUME_S)
        else:
            return [CommandStatus(command.command_id, "failed", "nothing to resume")]
        target = paused.q_to
        if self._brake is not None:
            start, t_start = self._brake.end, self._brake.t0 + self._brake.duration
            self._after_brake = "start"
        else:
            start, t_start = self.hold, t
        duration, _ = self._duration(target - start, left)
        resumed = _Move(paused.command_id, start.copy(), target, t_start, duration)
        self._paused = None
        if self._brake is not None:
            self._next = resumed
        else:
            self._move = resumed
        return [CommandStatus(paused.command_id, "running", f"resumed by {command.command_id}")]

    # --- stepping ------------------------------------------------------------------------------

    def step(self, t: float) -> tuple[np.ndarray, list[CommandStatus]]:
        """The joint position command for the status at ``t`` and the statuses reached by then."""
        dt = t - self.t
        statuses = []
        reference = self._reference(t, statuses)
        if dt > 0:
            self.t = t
            # A gap in the statuses (lost packets) does not license a bigger step than two periods' worth.
            q = self.limiter.step(reference, min(dt, 0.01))
        else:
            q = self.limiter.q.copy()  # a repeated status: the same command again
        return q, statuses

    def _reference(self, t: float, statuses: list[CommandStatus]) -> np.ndarray:
        if self._brake is not None:
            brake = self._brake
            if t < brake.t0 + brake.duration:
                return brake.at(t)
            self._brake = None
            self.hold = brake.end
            if self._after_brake == "pause" and self._move is not None:
                left = max(self._move.remaining(brake.t0), MIN_RESUME_S)
                self._paused = _Move(self._move.command_id, self.hold.copy(), self._move.q_to, t, left)
            self._move = None
            if self._after_brake == "start" and self._next is not None:
                self._move, self._next = self._next, None
            self._after_brake = "hold"
        move = self._move
        if move is None:
            return self.hold
        if t >= move.t_start + move.duration:
            self.hold = move.q_to.copy()
            self._move = None
            statuses.append(CommandStatus(move.command_id, "done"))
            return self.hold
        return move.at(t)

    # --- helpers ---------------------------------------------------------------------------------

    def _running_id(self) -> str | None:
        if self._next is not None:
            return self._next.command_id
        return None if self._move is None else self._move.command_id

    def _start_brake(self, then: str) -> None:
        """Brakes from the last command's velocity, all joints together, at most PLAN_MARGIN of a_max."""
        if self._brake is None:
            # From the last command (at self.t, not t): the braking starts where the arm was told to be.
            q0, v0 = self.limiter.q.copy(), self.limiter.v.copy()
            duration = float(np.max(np.abs(v0) / (PLAN_MARGIN * self.limits.acceleration)))
            self._brake = _Brake(q0, v0, self.t, duration)
        if then == "pause" and self._next is not None:
            self._move, self._next = self._next, None  # the motion that was about to start is the one paused
        self._after_brake = then
        if then != "start":
            self._next = None

    def _duration(self, delta: np.ndarray, asked: float) -> tuple[float, bool]:
        """The asked duration, or the shortest minimum-jerk one within the limits if that is longer."""
        distance = np.abs(delta)
        by_velocity = np.max(_PEAK_VELOCITY * distance / (PLAN_MARGIN * self.limits.velocity))
        by_acceleration = np.max(np.sqrt(_PEAK_ACCELERATION * distance / (PLAN_MARGIN * self.limits.acceleration)))
        shortest = float(max(by_velocity, by_acceleration, 0.05))
        return (asked, False) if asked >= shortest else (shortest, True)

    def _check_target(self, q) -> str:
        """Why ``q`` cannot be a target ('' when it can)."""
        q = np.asarray(q, float)
        if q.shape != (NUM_JOINTS,):
            return f"q: expected {NUM_JOINTS} joint angles, got {q.size}"
        for j in range(NUM_JOINTS):
            if not np.isfinite(q[j]):
                return f"q[{j}]: not a number ({q[j]})"
            if not self.position_lower[j] <= q[j] <= self.position_upper[j]:
                return (
                    f"q[{j}]: {q[j]:.3f} rad is outside the joint's limits "
                    f"[{self.position_lower[j]:.3f}, {self.position_upper[j]:.3f}]"
                )
        return ""
