"""Contact isolation: is a contact on the touchpad, or on which link of the arm.

A contact on link j exerts torque on joints 1..j only, so the most distal
joint with significant τ_ext names the link (Haddadin, De Luca &
Albu-Schäffer 2017, collision isolation). That rule alone misreads the pad:
a press near the pad's centre acts along the wrist axes and shows on joints
1–4 only. So the pad is tested first, physically: a finger can only push
(Fz < 0), from inside a friction cone, at a point on the plate, with a
wrench that explains τ_ext.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from digitact.service.estimation.wrench import touch_point_from_wrench

# The link numbers are on the wire (TouchEvent.link), so the client distribution defines them.
from digitact_client.events import NO_CONTACT, PAD_CONTACT

__all__ = ["NO_CONTACT", "PAD_CONTACT", "ContactIsolationConfig", "isolate_contact"]


@dataclass
class ContactIsolationConfig:
    """Thresholds that tell no contact, a pad touch and an arm contact apart."""

    joint_threshold_nm: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.25, 0.25, 0.15, 0.15, 0.15])
    """|τ_ext| per joint above which that joint feels a contact [N·m].

    About 6σ of the observer's output for sensor noise of 0.05 N·m per joint
    (the observer passes ~half of it at its default gain); a 1 N press on the
    pad gives 0.3–0.8 N·m on joints 2 and 4 in the home pose. Offsets and
    drift of real sensors are the baseline correction's job, upstream of this.
    """
    press_threshold_n: float = 0.5
    """A pad touch presses with at least this normal force (−Fz) [N]."""
    pad_half_size_m: float = 0.06
    """Half the side of the square touch surface [m]."""
    pad_margin_m: float = 0.01
    """Tolerance on the touch point beyond the pad's edge [m]."""
    friction_cone: float = 1.0
    """A finger's tangential force stays below this multiple of its normal force."""
    residual_fraction: float = 0.2
    """A pad touch leaves at most this fraction of |τ_ext| unexplained..."""
    residual_floor_nm: float = 0.05
    """...plus this much [N·m] (noise)."""


def _is_pad_touch(wrench: np.ndarray, residual: float, tau_norm: float, config: ContactIsolationConfig) -> bool:
    press = -float(wrench[2])
    if press <= config.press_threshold_n:
        return False
    if math.hypot(float(wrench[0]), float(wrench[1])) > config.friction_cone * press:
        return False
    reach = config.pad_half_size_m + config.pad_margin_m
    x, y = touch_point_from_wrench(wrench, force_threshold=0.0)
    if abs(x) > reach or abs(y) > reach:
        return False
    return residual <= config.residual_fraction * tau_norm + config.residual_floor_nm


def isolate_contact(
    tau_ext: np.ndarray,
    wrench: np.ndarray,
    residual: float,
    config: ContactIsolationConfig,
    joint_threshold: np.ndarray | None = None,
) -> int:
    """Where the robot is touched: NO_CONTACT, PAD_CONTACT, or the arm link 1..7.

    tau_ext: (7,) [N·m]; wrench: (6,) pad wrench fitted to it; residual: the
    fit's residual [N·m]. ``joint_threshold`` may pass the config's per-joint
    thresholds as a ready array (the hot path does).
    """
    if joint_threshold is None:
        joint_threshold = np.asarray(config.joint_threshold_nm, float)
    significant = np.abs(tau_ext) > joint_threshold
    if -float(wrench[2]) <= config.press_threshold_n and not significant.any():
        return NO_CONTACT
    if _is_pad_touch(wrench, residual, float(np.linalg.norm(tau_ext)), config):
        return PAD_CONTACT
    joints = np.flatnonzero(significant)
    return int(joints[-1]) + 1 if joints.size else NO_CONTACT
