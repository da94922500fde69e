"""The robot's word that a commanded motion runs, read from the commanded joint positions it streams.

Every real robot interface streams where its controller is commanded to beside where the arm is
(``lcmt_iiwa_status.joint_position_commanded``, KUKA FRI's ``commandedJointPosition``, lbr-stack's
``LBRState.commanded_joint_position``). A commanded position that changes means a commanded motion:
it changes before the arm moves and before the torques show it, which is what the split estimator
needs to route the static torque through its matched path from a motion's first sample (without it,
the ~10-16 ms the filtered kinematics take to show the motion leave its inertial torque in τ_ext).
While a person writes on a held arm the commanded position stays constant, so writing is unaffected.

The rule only says when the commanded position moves; the hold after a motion and the fade back to
the fast path are the estimator's own (``motion_hold_s``, ``motion_fade_s``: ``set_motion_hint(False)``
starts them), not repeated here.
"""

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["CommandedMotion", "HintedLog", "MotionHintConfig"]


@dataclass
class MotionHintConfig:
    """How the service reads a commanded motion from the streamed commanded joint positions."""

    commanded_step_rad: float = 1e-6
    """A commanded position that moves by more than this [rad] on any joint between two samples means a
    commanded motion runs. A hold's commanded position is exactly constant; the margin is for float
    noise (a driver that recomputes its hold, a conversion to float32 and back: ~1e-7 rad at 1 rad).
    1e-6 rad per sample is 1e-3 rad/s at 1 kHz: a slower motion makes no inertial torque to hide."""


class CommandedMotion:
    """The rule, per robot stream: moving while the commanded position changes (see the module docstring).

    ``moving`` gives the verdict per sample, ``message_moving`` the one of a whole message (any of its
    samples). The comparison spans messages (the last commanded
    position is kept); a message without commanded positions forgets it. A commanded position equal to
    the measured one ``q`` in every sample of a message is a sender's copy of it (lcm_wire's default,
    a driver with no command to report), not a command: as none.
    """

    def __init__(self, config: MotionHintConfig | None = None) -> None:
        self.config = config or MotionHintConfig()
        step = self.config.commanded_step_rad
        if not (isinstance(step, int | float) and math.isfinite(step) and step > 0):
            raise ValueError(f"commanded_step_rad must be a positive finite number [rad], got {step!r}")
        self._threshold = float(step)
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        """Forgets the last commanded position (a new stream: its first sample is never a change)."""
        self._last = None

    def _steps(self, q_commanded: np.ndarray | None, q: np.ndarray | None) -> np.ndarray | None:
        """(n, 7) how far the commanded position moved at each sample (0 at a stream's first), or None
        (and the last position forgotten) when the message has none, or only a copy of ``q``."""
        if q_commanded is None or len(q_commanded) == 0 or (q is not None and np.array_equal(q_commanded, q)):
            self._last = None
            return None
        q_commanded = np.asarray(q_commanded, float)
        previous = q_commanded[:1] if self._last is None else self._last[None, :]
        self._last = q_commanded[-1].copy()
        return np.abs(np.diff(q_commanded, axis=0, prepend=previous))

    def moving(self, q_commanded: np.ndarray | None, q: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: whether the commanded position changed at each sample of (n, 7) ``q_commanded``
        by more than ``commanded_step_rad`` since the sample before (this message's or the last one's);
        all False without one (or with only a copy of the measured ``q``, (n, 7))."""
        steps = self._steps(q_commanded, q)
        if steps is None:
            return np.zeros(0 if q_commanded is None else len(q_commanded), bool)
        return steps.max(axis=1) > self._threshold

    def message_moving(self, q_commanded: np.ndarray | None, q: np.ndarray | None = None) -> bool:
        """Whether the commanded position changed anywhere in the message (False without one)."""
        return bool(self.moving(q_commanded, q).any())


class HintedLog:
    """A RobotLog (``service.logs``) whose ``batches()`` tells ``set_hint`` (a recognizer's or an
    estimator's ``set_motion_hint``) whenever the rule's verdict changes, before the samples it holds
    for: offline, as the service does for a stream of one sample per message. A log without
    ``q_commanded`` runs as it is. Everything else is the log's own (``estimate_log``, ``recognize_log``
    take it as a log)."""

    def __init__(self, log, set_hint: Callable[[bool], None], config: MotionHintConfig | None = None) -> None:
        self._log = log
        self._set_hint = set_hint
        self._rule = CommandedMotion(config)

    def __getattr__(self, name: str):
        return getattr(self._log, name)

    def batches(self):
        """The log as SampleBatches cut where the rule's verdict changes, ``set_hint`` told the verdict
        before each part; a log without ``q_commanded`` is one part, as ``RobotLog.batches``."""
        q_commanded = self._log.q_commanded
        if q_commanded is None or self._log.num_samples == 0:
            yield from self._log.batches()
            return
        self._rule.reset()
        moving = self._rule.moving(q_commanded, self._log.q)
        batch = self._log.batch()
        changes = np.flatnonzero(np.diff(moving.astype(np.int8))) + 1
        bounds = [0, *changes.tolist(), len(batch)]
        for start, stop in itertools.pairwise(bounds):
            self._set_hint(bool(moving[start]))
            yield batch[start:stop]
