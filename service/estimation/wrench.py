"""Pad wrench from external joint torques, by damped least squares on the pad frame's Jacobian.

The wrench F_P = [Fx, Fy, Fz, Mx, My, Mz] is the force [N] the finger applies
to the pad and its moment [N·m] about the origin of ``touchpad_surface``,
both expressed in that frame (z = outward normal, so a press has Fz < 0).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context

from digitact.service.models import RobotModel

__all__ = [
    "PadWrenchConfig",
    "PadWrenchSolver",
    "damped_pseudo_inverse",
    "pad_jacobian",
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
    jacobian_refresh_rad: float = 2e-3
    """Recompute the fit's pseudo-inverse when the joints have moved more than this (Euclidean norm) [rad].

    The pad Jacobian changes smoothly with q (relative change ~|Δq|), so a
    pseudo-inverse up to 2e-3 rad old errs by a few tenths of a percent of
    the wrench while the arm moves, and is reused for free while it holds
    still, as it does while a person writes (tests/test_wrench_fit.py measures this).
    """
    touch_force_threshold_n: float = 0.5
    """|Fz| above which a touch point is reported [N]."""


def damped_pseudo_inverse(A: np.ndarray, *, threshold: float, max_damping: float) -> np.ndarray:
    """(A Aᵀ + λ² I)⁻¹ A for a wide ``A`` (6, 7), with λ growing only near singularities.

    λ² = max_damping² · (1 − (σ_min/threshold)²) when the smallest singular
    value σ_min of A is below ``threshold``, else 0 (Maciejewski & Klein's
    damping schedule): exact least squares wherever the pad frame is well
    conditioned, bounded gains near singular poses. Computed from the
    eigen-decomposition of the 6×6 Gram matrix A Aᵀ (eigenvalues σ²), which
    costs less than an SVD of A.
    """
    eigenvalues, V = np.linalg.eigh(A @ A.T)
    s_min2 = max(float(eigenvalues[0]), 0.0)
    threshold2 = threshold * threshold
    damping2 = max_damping * max_damping * (1.0 - s_min2 / threshold2) if s_min2 < threshold2 else 0.0
    return ((V / (eigenvalues + damping2)) @ V.T) @ A


def pad_jacobian(model: RobotModel, context: Context) -> np.ndarray:
    """(6, 7) A with τ = Aᵀ F_P for F_P = [F; M] at the pad surface origin, in the pad frame.

    ``context`` holds the positions. Drake's spatial Jacobian rows are [ω; v]; wrenches here are [F; M].
    """
    J = model.plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        model.pad_surface_frame,
        np.zeros(3),
        model.world_frame,
        model.pad_surface_frame,
    )
    return J[_FORCE_THEN_MOMENT]


_FORCE_THEN_MOMENT = np.r_[3:6, 0:3]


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
        self._weights = np.r_[np.ones(3), np.full(3, 1.0 / self.config.moment_length_m)]
        # Refresh when |q − q_cached| exceeds the tolerance (Euclidean, cheaper than max-abs per sample).
        self._refresh_tolerance2 = self.config.jacobian_refresh_rad**2
        self._q_cached: np.ndarray | None = None
        self._fit = np.zeros((13, 7))
        self._scratch: Context | None = None  # the plant's context at the q of the last refresh

    def _refresh(self, q: np.ndarray, context: Context) -> None:
        A = pad_jacobian(self.model, context)
        # Weigh forces [N] and moments [N·m] alike before damping: scale the moment
        # unknowns by a length, solve, and scale back.
        Aw = A / self._weights[:, None]
        pinv_w = damped_pseudo_inverse(
            Aw, threshold=self.config.singular_value_threshold_m, max_damping=self.config.max_damping_m
        )
        pinv = pinv_w / self._weights[:, None]
        # One matrix gives the wrench (rows 0-5) and the unexplained torque
        # τ − Aᵀ F = (I − Aᵀ A⁺) τ (rows 6-12) in a single product per sample.
        self._fit = np.vstack([pinv, np.eye(A.shape[1]) - A.T @ pinv])
        self._q_cached = q.copy()

    def solve(
        self,
        q: np.ndarray,
        tau_ext: np.ndarray,
        wrench_out: np.ndarray | None = None,
        residual_out: np.ndarray | None = None,
        last_context: Context | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(F_P (n, 6), residuals (n,) [N·m]) for external torques ``tau_ext`` (n, 7) at positions ``q``
        (n, 7), sample by sample in order (the fit is refreshed where the arm has moved); written into
        ``wrench_out`` and ``residual_out`` when given. ``last_context``: a plant context that holds
        ``q[-1]`` (the observer's, after the batch), whose kinematics a refresh at the last sample
        reuses (a stream of one sample per message refreshes there on every moving sample).

        The residual |τ_ext − Aᵀ F_P| is the part of τ_ext that no pad wrench explains (a touch
        elsewhere on the arm). Between refreshes the samples' products are one stacked product of
        matrix-vector pairs: the same numbers as one product per sample (a plain matrix product of
        the batch rounds differently, and a stream's numbers must not depend on how it was cut into
        messages).
        """
        n = len(q)
        wrench = np.empty((n, 6)) if wrench_out is None else wrench_out
        residual = np.empty(n) if residual_out is None else residual_out
        start = 0
        while start < n:
            cached = self._q_cached
            if cached is None or (moved := q[start] - cached) @ moved > self._refresh_tolerance2:
                context = last_context if start == n - 1 else None
                self._refresh(q[start], context or self._context_at(q[start]))
            # Sample ``start`` is within the tolerance now; the fit holds up to the next one beyond it.
            stop = n
            if start + 1 < n and (moved := q[start + 1] - self._q_cached) @ moved > self._refresh_tolerance2:
                stop = start + 1  # moving: the next sample refreshes too (no look further ahead)
            elif start + 2 < n:
                moved = q[start + 2 :] - self._q_cached
                # Stacked dot products, as the per-sample test above computes them (a refresh decided
                # the same however the stream was cut).
                distance2 = np.matmul(moved[:, None, :], moved[:, :, None])[:, 0, 0]
                beyond = np.flatnonzero(distance2 > self._refresh_tolerance2)
                if beyond.size:
                    stop = start + 2 + int(beyond[0])
            if stop - start == 1:  # one sample (a stream of one per message): the plain product is cheaper
                product = self._fit @ tau_ext[start]
                wrench[start] = product[:6]
                unexplained = product[6:]
                residual[start] = math.sqrt(unexplained @ unexplained)
            else:
                products = np.matmul(self._fit, tau_ext[start:stop, :, None])  # (m, 13, 1)
                wrench[start:stop] = products[:, :6, 0]
                unexplained = products[:, 6:]
                residual[start:stop] = np.sqrt(np.matmul(unexplained.transpose(0, 2, 1), unexplained)[:, 0, 0])
            start = stop
        return wrench, residual

    def wrench_bound(self, tau_bound: np.ndarray) -> np.ndarray:
        """The largest |F_P| (6,) the fit at its last refresh makes of a τ_ext whose joints are each
        within ±``tau_bound`` (7,): |A⁺| ``tau_bound``."""
        return np.abs(self._fit[:6]) @ tau_bound

    def _context_at(self, q: np.ndarray) -> Context:
        if self._scratch is None:
            self._scratch = self.model.create_context()
        self.model.plant.SetPositions(self._scratch, q)
        return self._scratch
