"""Pad wrench fit and touch point: round trips through Drake's own Jᵀ F, singular poses, the Jacobian cache."""

import numpy as np
import pytest
from conftest import drake_generalized_force
from pydrake.math import RigidTransform

from digitact.service.estimation.wrench import (
    PadWrenchConfig,
    PadWrenchSolver,
    damped_pseudo_inverse,
    touch_point_from_wrench,
)

Q = np.array([0.2, 0.5, -0.2, -1.5, 0.2, 0.7, 0.9])


def pad_press(model, q, point_xy, force_S):
    """τ_ext (Drake) and the true pad wrench for ``force_S`` (pad frame) at ``point_xy`` on the surface."""
    plant, context = model.plant, model.create_context()
    plant.SetPositions(context, q)
    X_WS = plant.CalcRelativeTransform(context, model.world_frame, model.pad_surface_frame)
    X_BS: RigidTransform = model.pad_surface_frame.GetFixedPoseInBodyFrame()
    p_SC = np.array([point_xy[0], point_xy[1], 0.0])
    tau = drake_generalized_force(model, q, "touchpad", X_BS @ p_SC, X_WS.rotation() @ np.asarray(force_S, float))
    wrench = np.concatenate([force_S, np.cross(p_SC, force_S)])
    return tau, wrench, context


def solve_one(solver: PadWrenchSolver, q, tau) -> tuple[np.ndarray, float]:
    """The solver on a batch of one sample: (wrench (6,), residual)."""
    wrench, residual = solver.solve(np.asarray(q, float)[None], np.asarray(tau, float)[None])
    return wrench[0], float(residual[0])


@pytest.mark.parametrize("point", [(0.0, 0.0), (0.04, -0.03), (-0.055, 0.05)])
def test_pad_wrench_round_trips_through_drake(model, point):
    force = np.array([0.6, -0.9, -3.0])
    tau, wrench_true, _ = pad_press(model, Q, point, force)
    solver = PadWrenchSolver(model)
    wrench, residual = solve_one(solver, Q, tau)
    np.testing.assert_allclose(wrench, wrench_true, atol=1e-9)
    assert residual < 1e-9
    np.testing.assert_allclose(touch_point_from_wrench(wrench, 0.5), point, atol=1e-9)


def test_touch_point_is_nan_below_the_threshold():
    assert np.isnan(touch_point_from_wrench(np.array([0, 0, -0.3, 0.01, 0.0, 0.0]), 0.5)).all()
    x, y = touch_point_from_wrench(np.array([0, 0, -2.0, -0.04, 0.06, 0.0]), 0.5)
    assert (x, y) == pytest.approx((0.03, 0.02))


def test_a_touch_on_the_arm_leaves_a_residual(model):
    tau = drake_generalized_force(model, Q, "iiwa_link_3", [0.07, 0.0, 0.1], [0.0, 5.0, 2.0])
    context = model.create_context()
    model.plant.SetPositions(context, Q)
    _, residual = solve_one(PadWrenchSolver(model), Q, tau)
    assert residual > 0.05 * np.linalg.norm(tau)


def test_damped_pseudo_inverse_is_exact_when_well_conditioned_and_bounded_at_a_singularity():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(6, 7))
    np.testing.assert_allclose(
        damped_pseudo_inverse(A, threshold=0.02, max_damping=0.02), np.linalg.pinv(A.T), atol=1e-12
    )
    A[5] = A[4]  # rank 5
    P = damped_pseudo_inverse(A, threshold=0.02, max_damping=0.02)
    assert np.isfinite(P).all()
    assert np.linalg.norm(P, 2) <= 1.0 / (2 * 0.02) + 1e-9  # σ/(σ²+λ²) ≤ 1/(2λ)


def test_fit_stays_bounded_at_the_stretched_out_singular_pose(model):
    """q = 0: joints 1, 3, 5, 7 share an axis; the fit must not blow up on noise."""
    q = np.zeros(7)
    context = model.create_context()
    model.plant.SetPositions(context, q)
    rng = np.random.default_rng(3)
    solver = PadWrenchSolver(model)
    for _ in range(20):
        wrench, _ = solve_one(solver, q, rng.normal(scale=0.05, size=7))
        assert np.isfinite(wrench).all()
        assert np.abs(wrench[:3]).max() < 50.0


def test_jacobian_is_reused_while_still_and_refreshed_after_moving(model):
    solver = PadWrenchSolver(model, PadWrenchConfig(jacobian_refresh_rad=1e-3))
    force = np.array([0.0, 0.0, -2.0])
    tau, _, _ = pad_press(model, Q, (0.02, 0.01), force)
    solve_one(solver, Q, tau)
    cached = solver._q_cached
    solve_one(solver, Q + 1e-4, tau)
    assert solver._q_cached is cached
    q_moved = Q + 0.01
    tau2, wrench2, _ = pad_press(model, q_moved, (0.02, 0.01), force)
    wrench, _ = solve_one(solver, q_moved, tau2)
    assert solver._q_cached is not cached
    np.testing.assert_allclose(wrench, wrench2, atol=1e-9)


def test_a_stale_jacobian_within_tolerance_costs_under_one_percent(model):
    """The default refresh tolerance, used at its limit, against a fresh fit."""
    tolerance = PadWrenchConfig().jacobian_refresh_rad
    direction = np.random.default_rng(4).normal(size=7)
    q_now = Q + direction / np.linalg.norm(direction) * tolerance * 0.999
    solver = PadWrenchSolver(model)
    solve_one(solver, Q, np.zeros(7))
    tau, wrench_true, _ = pad_press(model, q_now, (0.03, -0.02), np.array([0.5, 0.8, -3.0]))
    wrench, _ = solve_one(solver, q_now, tau)
    assert np.linalg.norm(wrench[:3] - wrench_true[:3]) < 0.01 * np.linalg.norm(wrench_true[:3])
    assert np.linalg.norm(wrench[3:] - wrench_true[3:]) < 0.01 * np.linalg.norm(wrench_true[3:])
