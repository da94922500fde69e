"""Joint position commands that never step faster than the joints' velocity and acceleration limits.

``RateLimiter.step`` takes where the arm should be (a reference) and the time
since the last command, and returns the next command: the reference itself
whenever it can be reached within the limits, else the closest command that
can, braking early enough to arrive at a resting reference without overshoot.
Every step obeys ``|Δq| / dt <= velocity`` and ``|Δv| / dt <= acceleration``
per joint, whatever the reference does (a jump, a reversal, noise).
"""

from dataclasses import dataclass

import numpy as np

from digitact.service.models import NUM_JOINTS, RobotModel

__all__ = ["DEFAULT_ACCELERATION_RAD_S2", "DEFAULT_VELOCITY_SCALE", "JointLimits", "RateLimiter"]

# Share of the model's joint velocity limits a command may use: an arm that shares its space with a
# person moves well below its rated speed (the iiwa's rated speeds are 1.3-2.4 rad/s).
DEFAULT_VELOCITY_SCALE = 0.5
# The model files give no acceleration limits (SDFormat has none, Drake reads them as infinite);
# this one takes a joint from the demo's 0.45 rad/s to rest in a quarter second [rad/s²].
DEFAULT_ACCELERATION_RAD_S2 = 2.0


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits a command must keep: velocity [rad/s] and acceleration [rad/s²], each (7,)."""

    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration"):
            value = np.asarray(getattr(self, name), float)
            if value.shape != (NUM_JOINTS,):
                raise ValueError(f"{name}: expected {NUM_JOINTS} limits, got shape {value.shape}")
            if not (np.isfinite(value).all() and (value > 0).all()):
                raise ValueError(f"{name}: every limit must be finite and positive, got {value.tolist()}")
            object.__setattr__(self, name, value)

    @staticmethod
    def from_model(
        model: RobotModel,
        *,
        velocity_scale: float = DEFAULT_VELOCITY_SCALE,
        acceleration: float = DEFAULT_ACCELERATION_RAD_S2,
    ) -> "JointLimits":
        """The model's velocity limits times ``velocity_scale``; its acceleration limits where it has
        finite ones, else ``acceleration`` (the lower of the two when both are given)."""
        if not 0 < velocity_scale <= 1:
            raise ValueError(f"velocity_scale: must be in (0, 1], got {velocity_scale}")
        plant = model.plant
        model_acceleration = np.asarray(plant.GetAccelerationUpperLimits(), float)
        return JointLimits(
            velocity=np.asarray(plant.GetVelocityUpperLimits(), float) * velocity_scale,
            acceleration=np.minimum(model_acceleration, acceleration),
        )


class RateLimiter:
    """The last command (q, v) and the next one toward a reference; see the module docstring."""

    def __init__(self, q: np.ndarray, limits: JointLimits) -> None:
        self.limits = limits
        self.q = np.asarray(q, float).copy()
        self.v = np.zeros(NUM_JOINTS)
        self._reference: np.ndarray | None = None

    def step(self, reference: np.ndarray, dt: float) -> np.ndarray:
        """The command ``dt`` [s] after the last one, as close to ``reference`` as the limits allow."""
        if not dt > 0:
            raise ValueError(f"dt: must be positive, got {dt}")
        reference = np.asarray(reference, float)
        v_max, a_max = self.limits.velocity, self.limits.acceleration
        previous = self.q if self._reference is None else self._reference
        # The reference's own velocity: following it exactly needs no correction.
        w = np.clip((reference - previous) / dt, -v_max, v_max)
        gap = reference - self.q - w * dt  # what is left after moving with the reference this step
        # The fastest approach from which braking at a_max in steps of dt still stops at the gap
        # (the discrete sum a·dt²·n(n+1)/2 <= |gap|, solved for the velocity n·a·dt).
        braking = a_max * dt * (np.sqrt(0.25 + 2.0 * np.abs(gap) / (a_max * dt * dt)) - 0.5)
        approach = np.sign(gap) * np.minimum(np.abs(gap) / dt, braking)
        v = np.clip(w + approach, -v_max, v_max)
        v = np.clip(v, self.v - a_max * dt, self.v + a_max * dt)
        self.q = self.q + v * dt
        self.v = v
        self._reference = reference.copy()
        return self.q.copy()
