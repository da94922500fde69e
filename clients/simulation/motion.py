"""Joint motions decided while the simulation runs: move to, stop (hold), resume, cancel.

``MotionPlanner`` is plain Python the simulated robot changes between steps;
``MotionReference`` is the Drake system that outputs its [q_d; v_d] to the
arm's impedance controller.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from digitact.service.models import NUM_JOINTS

__all__ = ["MotionPlanner", "MotionReference"]

# Shortest time a resumed remainder of a motion may take [s]: no jerk back into motion.
MIN_RESUME_S = 0.5


def _profile(s: float) -> tuple[float, float]:
    """Minimum-jerk position and its derivative (per unit s) at s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


@dataclass
class _Segment:
    q_from: np.ndarray
    q_to: np.ndarray
    t_start: float
    duration: float
    command_id: str


class MotionPlanner:
    """Where the arm should be; state ``idle``, ``moving`` or ``paused`` (stopped mid-motion)."""

    def __init__(self, q_start: np.ndarray) -> None:
        self._hold = np.asarray(q_start, float).copy()
        self._segment: _Segment | None = None
        self._paused: _Segment | None = None
        self.state = "idle"

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_d, v_d) at ``t``."""
        segment = self._segment
        if segment is None:
            return self._hold, np.zeros(NUM_JOINTS)
        s = (t - segment.t_start) / segment.duration
        p, dp = _profile(s)
        delta = segment.q_to - segment.q_from
        velocity = delta * dp / segment.duration if 0.0 <= s <= 1.0 else np.zeros(NUM_JOINTS)
        return segment.q_from + p * delta, velocity

    def update(self, t: float) -> str | None:
        """Advances the bookkeeping to ``t``; returns the id of a motion that finished, if one did."""
        segment = self._segment
        if segment is not None and t >= segment.t_start + segment.duration:
            self._hold = segment.q_to.copy()
            self._segment = None
            self.state = "idle"
            return segment.command_id
        return None

    def move_to(self, t: float, q: np.ndarray, duration_s: float, command_id: str, *, delay_s: float = 0.0) -> None:
        """Starts a motion to ``q`` [rad] taking ``duration_s``, from where the arm is told to be now."""
        q_now, _ = self.desired(t)
        self._segment = _Segment(q_now.copy(), np.asarray(q, float).copy(), t + delay_s, duration_s, command_id)
        self._paused = None
        self.state = "moving"

    def stop(self, t: float) -> str | None:
        """Holds where the arm is told to be now; the motion is kept for ``resume``. Returns its id."""
        segment = self._segment
        if segment is None:
            return None
        self._hold, _ = self.desired(t)
        remaining = max(1.0 - (t - segment.t_start) / segment.duration, 0.0)
        self._paused = _Segment(
            self._hold.copy(), segment.q_to, t, max(remaining * segment.duration, MIN_RESUME_S), segment.command_id
        )
        self._segment = None
        self.state = "paused"
        return segment.command_id

    def resume(self, t: float) -> str | None:
        """Continues a paused motion from here; returns its id (None when nothing was paused)."""
        paused = self._paused
        if paused is None:
            return None
        self._segment = _Segment(self._hold.copy(), paused.q_to, t, paused.duration, paused.command_id)
        self._paused = None
        self.state = "moving"
        return paused.command_id

    def cancel(self, t: float) -> str | None:
        """Abandons the running or paused motion, holding where the arm is told to be now."""
        segment = self._segment or self._paused
        if segment is None:
            return None
        self._hold, _ = self.desired(t)
        self._segment = self._paused = None
        self.state = "idle"
        return segment.command_id


class MotionReference(LeafSystem):
    """The planner's desired state for the arm's controller.

    .. code-block:: yaml

        name: MotionReference
        output_ports:
        - desired_state   # [q_d; v_d] (14,) rad, rad/s
    """

    def __init__(self, planner: MotionPlanner) -> None:
        super().__init__()
        self.planner = planner
        self.desired_state_output = self.DeclareVectorOutputPort("desired_state", 2 * NUM_JOINTS, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        q, v = self.planner.desired(context.get_time())
        output.SetFromVector(np.concatenate([q, v]))
