"""The momentum observer in isolation: its filter law, its time steps, and a static load it must recover."""

import math

import numpy as np
import pytest
from conftest import drake_generalized_force

from digitact.service.estimation.observer import (
    FirstOrderFilter,
    MomentumObserver,
    MomentumObserverConfig,
    momentum_innovation,
    smoothing_factor,
)

Q = np.array([0.2, 0.5, -0.2, -1.5, 0.2, 0.7, 0.9])


def static_torques(model, q, tau_ext):
    """What the sensors read when the arm is at rest under τ_ext: τ = −τ_g − τ_ext."""
    context = model.create_context()
    model.plant.SetPositions(context, q)
    return -model.plant.CalcGravityGeneralizedForces(context) - tau_ext


def test_smoothing_factor_is_the_exact_first_order_step():
    assert smoothing_factor(100.0, 0.01) == pytest.approx(1 - math.exp(-1))
    # Two half steps compose to one full step (exact discretization, any dt).
    a = smoothing_factor(300.0, 0.002)
    half = smoothing_factor(300.0, 0.001)
    assert 1 - a == pytest.approx((1 - half) ** 2)
    assert 0 < smoothing_factor(1e6, 1.0) <= 1.0


def test_innovation_reduces_to_inertia_times_acceleration_plus_h():
    rng = np.random.default_rng(1)
    M, M_prev = rng.normal(size=(7, 7)), rng.normal(size=(7, 7))
    v, v_prev, h, h_prev = (rng.normal(size=7) for _ in range(4))
    dt = 0.002
    np.testing.assert_allclose(
        momentum_innovation(M, M_prev, v, v_prev, h, h_prev, dt, "hold"), M_prev @ (v - v_prev) / dt + h_prev
    )
    np.testing.assert_allclose(
        momentum_innovation(M, M_prev, v, v_prev, h, h_prev, dt, "trapezoid"),
        0.5 * (M + M_prev) @ (v - v_prev) / dt + 0.5 * (h + h_prev),
    )


def test_inverse_dynamics_path_matches_the_mass_matrix_balance(model):
    """With v measured, the observer's one Newton–Euler pass per sample equals the momentum balance
    built from Drake's mass matrix, bias term and gravity on a moving arm."""
    rng = np.random.default_rng(3)
    observer = MomentumObserver(model)
    context = model.create_context()
    gain = observer.config.gain
    r, previous = np.zeros(7), None
    t = 0.0
    for _ in range(50):
        t += rng.uniform(0.0005, 0.002)
        q, v, tau = Q + rng.normal(0.0, 0.3, 7), rng.normal(0.0, 1.0, 7), rng.normal(0.0, 20.0, 7)
        model.plant.SetPositions(context, q)
        model.plant.SetVelocities(context, v)
        M = model.plant.CalcMassMatrix(context)
        h = model.plant.CalcBiasTerm(context) - tau - model.plant.CalcGravityGeneralizedForces(context)
        if previous is not None:
            t_prev, M_prev, v_prev, h_prev = previous
            innovation = momentum_innovation(M, M_prev, v, v_prev, h, h_prev, t - t_prev, "hold")
            r = r + smoothing_factor(gain, t - t_prev) * (innovation - r)
        previous = (t, M, v, h)
        np.testing.assert_allclose(observer.update(t, q, v, tau), r, rtol=1e-9, atol=1e-9)


def test_config_rejects_nonsense():
    with pytest.raises(ValueError, match="quadrature"):
        MomentumObserverConfig(quadrature="simpson")
    with pytest.raises(ValueError, match="gain"):
        MomentumObserverConfig(gain=0.0)


def test_static_load_is_recovered_with_a_first_order_response(model):
    """A pad force applied at rest (Drake's Jᵀ F) appears in τ̂_ext as 1 − exp(−K t)."""
    tau_ext = drake_generalized_force(model, Q, "touchpad", [0.01, -0.02, 0.02], [1.0, -0.5, 3.0])
    tau = static_torques(model, Q, tau_ext)
    gain = 200.0
    observer = MomentumObserver(model, MomentumObserverConfig(gain=gain))
    zero = np.zeros(7)
    outputs = [observer.update(k * 1e-3, Q, zero, tau).copy() for k in range(200)]
    np.testing.assert_allclose(outputs[0], 0.0)  # no interval yet
    # After 1/K = 5 ms (5 samples after the first), 63 % of the step.
    np.testing.assert_allclose(outputs[5], (1 - math.exp(-1)) * tau_ext, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(outputs[-1], tau_ext, rtol=1e-9, atol=1e-9)


def test_non_uniform_time_steps_follow_the_timestamps(model):
    tau_ext = drake_generalized_force(model, Q, "iiwa_link_4", [0.05, 0.0, 0.1], [0.0, 4.0, 0.0])
    tau = static_torques(model, Q, tau_ext)
    gain = 100.0
    observer = MomentumObserver(model, MomentumObserverConfig(gain=gain))
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.0005, 0.004, size=300))  # jittery 250–2000 Hz
    for tk in t:
        r = observer.update(float(tk), Q, np.zeros(7), tau)
    elapsed = t[-1] - t[0]
    np.testing.assert_allclose(r, (1 - math.exp(-gain * elapsed)) * tau_ext, rtol=1e-9, atol=1e-12)


def test_time_must_increase(model):
    observer = MomentumObserver(model)
    tau = static_torques(model, Q, np.zeros(7))
    observer.update(1.0, Q, np.zeros(7), tau)
    with pytest.raises(ValueError, match="t must increase"):
        observer.update(1.0, Q, np.zeros(7), tau)
    with pytest.raises(ValueError, match="t must increase"):
        observer.update(0.5, Q, np.zeros(7), tau)


def test_reset_forgets_the_history(model):
    tau_ext = drake_generalized_force(model, Q, "touchpad", [0, 0, 0.02], [0, 0, 2.0])
    tau = static_torques(model, Q, tau_ext)
    observer = MomentumObserver(model)
    for k in range(50):
        observer.update(k * 1e-3, Q, np.zeros(7), tau)
    observer.reset()
    np.testing.assert_allclose(observer.update(0.0, Q, np.zeros(7), tau), 0.0)


def test_first_order_filter_starts_at_its_first_input_and_converges():
    f = FirstOrderFilter(cutoff_hz=10.0)
    np.testing.assert_allclose(f.step(0.0, np.ones(3)), 1.0)
    for _ in range(1000):
        out = f.step(0.001, np.full(3, 5.0))
    np.testing.assert_allclose(out, 5.0, rtol=1e-6)
