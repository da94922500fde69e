"""Pad wrench from external joint torques, by damped least squares on the pad frame's Jacobian.

The wrench F_P = [Fx, Fy, Fz, Mx, My, Mz] is the force [N] the finger applies
to the pad and its moment [N·m] about the origin of ``touchpad_surface``,
both expressed in that frame (z = outward normal, so a press has Fz < 0).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context

from digitact.service.models import RobotModel

__all__ = [
    "PadWrenchConfig",
    "PadWrenchSolver",
    "damped_pseudo_inverse",
    "touch_point_from_wrench",
]


@dataclass
class PadWrenchConfig:
    """Settings of the pad wrench fit."""

    moment_length_m: float = 0.1
    """Length that weighs moments against forces in the damping [m] (a pad-sized lever)."""
    singular_value_threshold_m: float = 0.02
    """Below this smallest weighted singular value of the Jacobian the fit is damped [m]."""
    max_damping_m: float = 0.02
    """Damping λ reached at an exact singularity [m]."""
    jacobian_refresh_rad: float = 1e-4
    """Recompute the fit's pseudo-inverse when any joint has moved more than this [rad].

    The arm holds still while a person writes, so the Jacobian is reused
    between samples; 1e-4 rad changes it by ~1e-4 relative, far below the
    sensors' noise.
    """
    touch_force_threshold_n: float = 0.5
    """|Fz| above which a touch point is reported [N]."""


def damped_pseudo_inverse(A: np.ndarray, *, threshold: float, max_damping: float) -> np.ndarray:
    """(A Aᵀ + λ² I)⁻¹ A for a (6, 7) ``A``, with λ growing only near singularities.

    λ² = max_damping² · (1 − (σ_min/threshold)²) when the smallest singular
    value σ_min of A is below ``threshold``, else 0 (Maciejewski & Klein's
    damping schedule): exact least squares wherever the pad frame is well
    conditioned, bounded gains near singular poses.
    """
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    s_min = s[-1]
    damping2 = max_damping**2 * (1.0 - (s_min / threshold) ** 2) if s_min < threshold else 0.0
    return (U * (s / (s * s + damping2))) @ Vt


def touch_point_from_wrench(wrench: np.ndarray, force_threshold: float) -> tuple[float, float]:
    """Centre of pressure (x, y) [m] on the pad plane from a pad wrench; NaN when |Fz| ≤ threshold.

    A push at (x, y, 0) without torsion has Mx = y·Fz and My = −x·Fz.
    """
    fz = float(wrench[2])
    if abs(fz) <= force_threshold:
        return (float("nan"), float("nan"))
    return (-float(wrench[4]) / fz, float(wrench[3]) / fz)


class PadWrenchSolver:
    """Fits the pad wrench that best explains τ_ext: minimises |τ_ext − J_Pᵀ F_P| (damped).

    ``solve`` reuses the pseudo-inverse while the arm has not moved (see
    ``PadWrenchConfig.jacobian_refresh_rad``).
    """

    def __init__(self, model: RobotModel, config: PadWrenchConfig | None = None) -> None:
        self.config = config or PadWrenchConfig()
        self.model = model
        self._plant = model.plant
        self._frame = model.pad_surface_frame
        self._world = model.world_frame
        # Rows of Drake's spatial Jacobian are [ω; v]; we order wrenches [F; M].
        self._row_order = np.r_[3:6, 0:3]
        self._weights = np.r_[np.ones(3), np.full(3, 1.0 / self.config.moment_length_m)]
        self._q_cached: np.ndarray | None = None
        self._A = np.zeros((6, 7))
        self._pinv = np.zeros((6, 7))

    def jacobian(self, context: Context) -> np.ndarray:
        """(6, 7) A with τ = Aᵀ F_P for F_P = [F; M] at the pad surface origin, expressed in the pad frame."""
        J = self._plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, self._frame, np.zeros(3), self._world, self._frame
        )
        return J[self._row_order]

    def _refresh(self, q: np.ndarray, context: Context) -> None:
        A = self.jacobian(context)
        # Weigh forces [N] and moments [N·m] alike before damping: scale the moment
        # unknowns by a length, solve, and scale back.
        Aw = A / self._weights[:, None]
        pinv_w = damped_pseudo_inverse(
            Aw, threshold=self.config.singular_value_threshold_m, max_damping=self.config.max_damping_m
        )
        self._A = A
        self._pinv = pinv_w / self._weights[:, None]
        self._q_cached = q.copy()

    def solve(self, q: np.ndarray, tau_ext: np.ndarray, context: Context) -> tuple[np.ndarray, float]:
        """(F_P (6,), residual [N·m]) for external torques ``tau_ext`` (7,) at positions ``q``.

        ``context`` must hold the positions ``q``. The residual |τ_ext − Aᵀ F_P| is
        the part of τ_ext that no pad wrench explains (a touch elsewhere on the arm).
        """
        cached = self._q_cached
        if cached is None or np.abs(q - cached).max() > self.config.jacobian_refresh_rad:
            self._refresh(q, context)
        wrench = self._pinv @ tau_ext
        residual = float(np.linalg.norm(tau_ext - self._A.T @ wrench))
        return wrench, residual
