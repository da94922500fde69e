"""The split estimator and its chain filter: exact where they claim to be, quiet on noisy joints."""

import math

import numpy as np
import pytest
from conftest import drake_generalized_force
from pydrake.trajectories import PiecewisePolynomial

from digitact.clients.simulation.arm import simulate_arm
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.service.estimation import chain_filter
from digitact.service.estimation.chain_filter import (
    ChainFilter,
    acceleration_noise_gain,
    chain_coefficients,
    chain_coefficients_for_steps,
    difference_matrix,
)
from digitact.service.estimation.estimator import ContactEstimator, EstimatorConfig, estimate_log
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.estimation.split_observer import (
    RunningPositionNoise,
    SplitObserver,
    choose_kinematic_bandwidth,
    momentum_noise,
    position_noise,
)
from digitact.service.logs import validate_robot_log
from digitact.service.recognition.online import OnlinePipeline
from digitact.service.samples import SampleBatch

Q = np.array([0.2, 0.5, -0.2, -1.5, 0.2, 0.7, 0.9])


def test_chain_steps_match_the_matrix_exponential_with_a_linear_input():
    from scipy.linalg import expm

    order, omega, dt = 4, 2 * math.pi * 30.0, 0.004
    A = omega * (-np.eye(order) + np.eye(order, k=-1))
    b = np.zeros(order)
    b[0] = omega
    # [x; u; u̇]: the input runs linearly over the step.
    augmented = np.zeros((order + 2, order + 2))
    augmented[:order, :order], augmented[:order, order], augmented[order, order + 1] = A, b, 1.0
    E = expm(augmented * dt)
    phi, g0, g1 = chain_coefficients(order, omega, dt)
    np.testing.assert_allclose(phi, E[:order, :order], atol=1e-14)
    np.testing.assert_allclose(g0 + g1, E[:order, order], atol=1e-14)  # a constant input
    np.testing.assert_allclose(g1, E[:order, order + 1] / dt, atol=1e-14)  # the slope's share


def test_coefficients_for_a_block_of_steps_are_those_of_each_step_bit_for_bit():
    """A jittery block's coefficients computed together (``ChainFilter.prepare``) are the very numbers
    each step computes alone: a stream's estimates must not depend on how it was cut into messages."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        order, omega = int(rng.integers(3, 7)), float(rng.uniform(1.0, 400.0))
        steps = (1e-3 * rng.lognormal(0.0, 1.0, int(rng.integers(2, 40)))).tolist()
        for dt, together in zip(steps, chain_coefficients_for_steps(order, omega, steps), strict=True):
            for alone, same in zip(chain_coefficients(order, omega, dt), together, strict=True):
                np.testing.assert_array_equal(same, alone)
    chain = ChainFilter(4, 30.0)
    chain.prepare([1e-3, 1.1e-3, 0.9e-3])
    assert set(chain._cache) == {1e-3, 1.1e-3, 0.9e-3}  # ready before any step asks


MEASURED_FMA_KERNELS = {"Haswell", "Zen"}
"""OpenBLAS kernels whose small products ``chain_run`` was measured to reproduce (an AMD EPYC, 2026-12-25;
Zen runs Haswell's). On another (Sandybridge's has no fused multiply-add) the run steps in numpy."""


def _blas_kernels() -> set[str]:
    from threadpoolctl import threadpool_info

    return {str(info.get("architecture")) for info in threadpool_info() if info.get("internal_api") == "openblas"}


@pytest.mark.parametrize("way", ["compiled", "plain", "step by step"])
def test_a_run_of_steps_is_each_step_bit_for_bit(way, monkeypatch):
    """``ChainFilter.run`` (a held block's filter, compiled) gives ``step``'s numbers: its coefficients by
    the same operations, Φ @ x accumulated as numpy's BLAS does it (fused multiply-adds in order) at the
    split observer's shape, step by step at a shape or on a machine where BLAS accumulates otherwise.
    On the kernels measured the split observer's shape must run compiled: else a real robot's held
    samples cost ~8 µs more each."""
    if way == "compiled" and chain_filter.COMPILED and _blas_kernels() <= MEASURED_FMA_KERNELS:
        message = "chain_run differs from numpy's BLAS here at the split observer's 4 x 14"
        assert chain_filter.compiled_run_matches(4, 14), message
    if way == "plain":
        if not _blas_kernels() <= MEASURED_FMA_KERNELS:
            pytest.skip(f"the plain loop mirrors the kernels measured, not {sorted(_blas_kernels())}")
        monkeypatch.setattr(chain_filter, "chain_run", chain_filter.chain_run.py_func)
        monkeypatch.setattr(chain_filter, "compiled_run_matches", lambda order, channels: (order, channels) == (4, 14))
    if way == "step by step":
        monkeypatch.setattr(chain_filter, "compiled_run_matches", lambda order, channels: False)
    rng = np.random.default_rng(11)
    for trial in range(4 if way == "plain" else 40):
        order, m = (4, 14) if trial % 2 == 0 else (int(rng.integers(3, 7)), int(rng.integers(1, 15)))
        omega, n = float(rng.uniform(1.0, 400.0)), int(rng.integers(1, 6 if way == "plain" else 60))
        steps = 1e-3 * rng.lognormal(0.0, 1.0, n)
        inputs = rng.normal(size=(n, m)) * np.logspace(-2, 3, m)
        stepped, run = ChainFilter(order, omega), ChainFilter(order, omega)
        for chain in (stepped, run):
            chain.reset(inputs[0] * 0.5)
        expected = np.array([stepped.step(dt, u).copy() for dt, u in zip(steps.tolist(), inputs, strict=True)])
        np.testing.assert_array_equal(run.run(steps, inputs), expected)
        np.testing.assert_array_equal(run.state, stepped.state)
        np.testing.assert_array_equal(run.last_input, stepped.last_input)


def test_chain_derivatives_are_the_filter_applied_to_the_derivatives():
    """H[q], H[q̇], H[q̈], H[q⃛] of a slow sine: the sine's derivatives, delayed by n/ω."""
    chain = ChainFilter(4, 10.0)
    t = np.arange(0.0, 3.0, 1e-3)
    for k, tk in enumerate(t):
        chain.step(1e-3 if k else 0.0, np.array([np.sin(3.0 * tk)]))
    late = t[-1] - chain.delay_s
    expected = [np.sin(3 * late), 3 * np.cos(3 * late), -9 * np.sin(3 * late), -27 * np.cos(3 * late)]
    np.testing.assert_allclose(chain.derivatives(4)[:, 0], expected, rtol=0.02, atol=0.01)


def test_the_acceleration_noise_gain_is_what_a_simulation_of_the_chain_shows():
    rng = np.random.default_rng(0)
    chain = ChainFilter(4, 30.0)
    row = difference_matrix(4, chain.omega)[2]
    samples = []
    for k in range(20000):
        chain.step(2e-3 if k else 0.0, rng.normal(0.0, 1.0, size=1))
        samples.append(float(row @ chain.state[:, 0]))
    measured = np.std(samples[2000:])
    assert measured == pytest.approx(acceleration_noise_gain(4, chain.omega, 2e-3), rel=0.05)


def test_position_noise_reads_white_noise_and_ignores_smooth_motion():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 1.0, 1e-3)[:, None]
    motion = 0.3 * np.sin(2 * np.pi * 0.7 * t) * np.ones(7)
    sigma = np.array([1, 2, 3, 4, 5, 6, 7]) * 1e-6
    estimate = position_noise(motion + rng.normal(0.0, 1.0, motion.shape) * sigma)
    np.testing.assert_allclose(estimate, sigma, rtol=0.15)
    assert position_noise(motion).max() < 1e-8  # the motion alone leaves almost nothing


def test_the_running_noise_is_position_noise_bit_for_bit_at_every_length():
    # The auto estimator asks for v's noise every 4 samples of its learning window; the running form
    # must give exactly the number the batch statistic gives, or the datasets' estimates would move.
    rng = np.random.default_rng(2)
    for trial in range(30):
        n = int(rng.integers(4, 300))
        scale = 10.0 ** rng.uniform(-9, 0)
        series = np.cumsum(rng.normal(size=(n, 7)), axis=0) * scale + rng.normal(size=(n, 7)) * scale
        running = RunningPositionNoise()
        for k in range(n):
            running.add(series[k])
            if k >= 3:
                assert np.array_equal(running.noise(), position_noise(series[: k + 1])), (trial, k)
    with pytest.raises(ValueError, match="at least 4"):
        running = RunningPositionNoise()
        running.add(series[0])
        running.noise()
    running = RunningPositionNoise()
    for row in np.vstack([series[:5], np.full((1, 7), np.nan), series[5:9]]):
        running.add(row)
    assert np.isnan(running.noise()).all()  # as np.median answers once a NaN is in


def test_a_noisier_encoder_gets_a_narrower_filter_within_its_budget(model):
    context = model.create_context()
    model.plant.SetPositions(context, Q)
    M = model.plant.CalcMassMatrix(context)
    bandwidths = [
        choose_kinematic_bandwidth(np.full(7, s), M, 1e-3, order=4, budget_nm=0.03, range_hz=(10.0, 100.0))
        for s in (5e-7, 2e-6, 1e-5)
    ]
    assert bandwidths[0] > bandwidths[1] > bandwidths[2] >= 10.0
    assert bandwidths[0] <= 100.0


def test_the_momentum_observers_noise_from_velocity_noise(model):
    context = model.create_context()
    model.plant.SetPositions(context, Q)
    M = model.plant.CalcMassMatrix(context)
    # A controller's 5e-4 rad/s at 500 Hz: far above the 0.03 N·m budget; 1e-6 rad/s: far below.
    assert momentum_noise(M, np.full(7, 5e-4), 2e-3, 500.0) > 0.2
    assert momentum_noise(M, np.full(7, 1e-6), 2e-3, 500.0) < 0.003


def static_press_stream(model, *, seconds=2.0, rate=500.0, q_noise=0.0, v_noise=None, tau_noise=0.0, seed=0):
    """The arm held at Q under a constant pad force, with sensor noise as asked; and the true τ_ext."""
    rng = np.random.default_rng(seed)
    tau_ext = drake_generalized_force(model, Q, "touchpad", [0.01, 0.0, 0.02], [0.0, 1.0, 3.0])
    context = model.create_context()
    model.plant.SetPositions(context, Q)
    tau = -model.plant.CalcGravityGeneralizedForces(context) - tau_ext
    t = np.arange(0.0, seconds, 1.0 / rate)
    log = {
        "t": t,
        "q": Q + rng.normal(0.0, q_noise, (t.size, 7)),
        "tau_measured": tau + rng.normal(0.0, tau_noise, (t.size, 7)),
    }
    if v_noise is not None:
        log["v"] = rng.normal(0.0, v_noise, (t.size, 7))
    return validate_robot_log(log), tau_ext


@pytest.mark.parametrize("v_noise", [0.0, 5e-4, None], ids=["exact v", "noisy v", "no v"])
def test_a_static_press_is_recovered_whatever_the_stream(model, v_noise):
    log, tau_ext = static_press_stream(model, v_noise=v_noise, q_noise=0.0 if v_noise == 0.0 else 2e-6)
    estimator = ContactEstimator(model)
    result = estimate_log(estimator, log)
    settled = log.t > 0.5
    np.testing.assert_allclose(result["tau_ext"][settled].mean(axis=0), tau_ext, atol=2e-3)
    assert estimator.observer.method_in_use == ("momentum" if v_noise == 0.0 else "split")


def test_noisy_joints_add_little_to_the_idle_noise(model):
    """The issue's bar: with noisy joints at most 2× the idle noise of exact ones. The budget
    (``dynamic_noise_nm`` 0.03 N·m beside ~0.035 N·m from the torque sensors) aims at ~1.3×."""
    exact, _ = static_press_stream(model, tau_noise=0.05, v_noise=0.0)
    noisy, _ = static_press_stream(model, tau_noise=0.05, q_noise=2e-6, v_noise=5e-4)
    fri, _ = static_press_stream(model, tau_noise=0.05, q_noise=2e-6)
    std = {}
    for name, log in (("exact", exact), ("noisy", noisy), ("fri", fri)):
        result = estimate_log(ContactEstimator(model), log)
        std[name] = result["tau_ext"][log.t > 0.5, :4].std(axis=0).max()
    assert std["noisy"] < 1.5 * std["exact"], std
    assert std["fri"] < 1.5 * std["exact"], std
    # The momentum observer on the same noisy stream: many times worse.
    classic = ContactEstimator(model, EstimatorConfig(observer=MomentumObserverConfig(method="momentum")))
    assert estimate_log(classic, noisy)["tau_ext"][noisy.t > 0.5, :4].std(axis=0).max() > 5 * std["exact"]


def test_a_long_gap_restarts_the_filters_at_rest(model):
    log, _ = static_press_stream(model, q_noise=2e-6)
    observer = SplitObserver(model, MomentumObserverConfig(method="split"))
    for k in range(200):
        observer.update(float(log.t[k]), log.q[k], None, log.tau_measured[k])
    # A 1 s gap in which the arm moved by 0.1 rad: the filter does not ring across it.
    q = log.q[200] + 0.1
    context = model.create_context()
    model.plant.SetPositions(context, q)
    estimate = observer.update(float(log.t[199]) + 1.0, q, None, -model.plant.CalcGravityGeneralizedForces(context))
    assert np.abs(estimate).max() < 1e-9


def test_a_commanded_motion_is_expected_before_the_kinematics_show_it(model):
    observer = SplitObserver(model, MomentumObserverConfig(method="split"))
    log, _ = static_press_stream(model, q_noise=2e-6)
    for k in range(300):
        observer.update(float(log.t[k]), log.q[k], None, log.tau_measured[k])
    assert observer.motion_weight == 0.0
    observer.set_motion_hint(True)
    observer.update(float(log.t[300]), log.q[300], None, log.tau_measured[300])
    assert observer.motion_weight == 1.0
    observer.set_motion_hint(False)
    for k in range(301, 700):  # 0.8 s still: held 0.3 s, then faded (time constant 0.05 s)
        observer.update(float(log.t[k]), log.q[k], None, log.tau_measured[k])
    assert observer.motion_weight == 0.0


@pytest.fixture(scope="module")
def motion_from_rest(q_home):
    """The arm held 1 s, then swinging every joint (as simulate_free_motion), link-side torques."""
    times = np.linspace(0.0, 3.0, 151)
    rates = 2.0 * np.pi / 3.0 * (1.0 + 0.15 * np.arange(7))
    swing = 0.25 * (1.0 - np.cos(np.outer(rates, np.clip(times - 1.0, 0.0, None))))
    desired = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, q_home[:, None] + swing, np.zeros(7), 0.25 * rates * np.sin(rates * 2.0)
    )
    return simulate_arm(3.0, desired=desired)


def test_a_motion_from_rest_on_a_noisy_stream_is_no_contact(model, motion_from_rest):
    """Without v the motion shows for ~10 ms before the kinematics reveal it; the pipeline drops the
    touch that starts there, so nothing is segmented and no contact would be reported."""
    config = stream_sensor(SensorConfig(), "no_v", 500.0)
    log = validate_robot_log(SensorModel(config, seed=3).apply(motion_from_rest))
    pipeline = OnlinePipeline(model)
    block, touches = pipeline.feed(log.batch())
    assert touches == []
    assert pipeline.estimator.motion_weight == 1.0  # still swinging at the end
    # Against the sensors' offsets seen while the arm held still (the baseline's job downstream):
    # once it moves, the matched path leaves noise, ripple and the slow drift only.
    tau_ext = block.tau_ext
    offset = tau_ext[(log.t > 0.5) & (log.t < 1.0)].mean(axis=0)
    assert np.abs(tau_ext[log.t > 1.1] - offset).max() < 0.25


def _ripple_stream(motion_from_rest, harmonics, seed=5):
    """``motion_from_rest`` at 500 Hz, noisy q and no v, with a ripple of several harmonics of the
    motor angle (not the simulator's single one) added to the torques, and its true value."""
    config = stream_sensor(SensorConfig(ripple_nm=[0.0] * 7), "no_v", 500.0)
    log = SensorModel(config, seed=seed).apply(motion_from_rest)
    rng = np.random.default_rng(seed)
    motor = log["q"] * np.array([160.0, 160.0, 160.0, 160.0, 100.0, 160.0, 160.0])
    ripple = sum(a * np.sin(k * motor + rng.uniform(0, 2 * np.pi, 7)) for k, a in harmonics)
    log["tau_measured"] = log["tau_measured"] + ripple
    return validate_robot_log(log), ripple


def _error_against_still(model, log, config):
    observer = SplitObserver(model, config)
    tau = observer.estimate(SampleBatch(log.t, log.q, None, log.tau_measured))[0]
    return tau - tau[(log.t > 0.5) & (log.t < 1.0)].mean(axis=0), observer


def test_a_gear_ripple_of_several_harmonics_is_fitted_while_the_arm_moves(model, motion_from_rest):
    """Harmonics 1–3 of the motor angle and a 6th the model does not have (the default fits 1–4):
    against the still arm's level, the fit takes out most of what the ripple leaves on the swing."""
    log, _ = _ripple_stream(motion_from_rest, [(1, 0.04), (2, 0.1), (3, 0.03), (6, 0.02)])
    late = log.t > 1.6  # the first motion teaches it; judged once it has seen some
    fitted, observer = _error_against_still(model, log, MomentumObserverConfig())
    plain, _ = _error_against_still(model, log, MomentumObserverConfig(ripple_harmonics=[]))
    rms_fitted = np.sqrt((fitted[late] ** 2).mean(axis=0)).max()
    rms_plain = np.sqrt((plain[late] ** 2).mean(axis=0)).max()
    assert rms_plain > 0.08
    assert rms_fitted < 0.5 * rms_plain
    amplitude = np.hypot(observer.ripple.coefficients[:, 1], observer.ripple.coefficients[:, 5])
    np.testing.assert_allclose(amplitude[:4], 0.1, atol=0.03)  # the 2nd harmonic on joints 1–4


def test_the_ripple_fit_leaves_a_still_arm_bit_for_bit_alone(model, stroke_log):
    """A still arm's stroke (a press's own dynamics may make β rise) gives the same numbers with
    and without the ripple model: the cached datasets segmented from still-arm writing stay valid."""
    config = stream_sensor(SensorConfig(), "no_v", 1000.0)
    log = validate_robot_log(SensorModel(config, seed=2).apply(stroke_log))
    with_fit = SplitObserver(model, MomentumObserverConfig())
    without = SplitObserver(model, MomentumObserverConfig(ripple_harmonics=[]))
    a = with_fit.estimate(SampleBatch(log.t, log.q, None, log.tau_measured))[0]
    b = without.estimate(SampleBatch(log.t, log.q, None, log.tau_measured))[0]
    assert np.array_equal(a, b)
