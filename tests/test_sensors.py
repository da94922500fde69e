"""The sensor model: rate, jitter, drops, noise, offsets, quantization, optional channels."""

import numpy as np
import pytest

from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig, SensorModel, stream_sensor


def clean_log(seconds=4.0):
    t = np.arange(0.0, seconds, 1e-3)
    q = np.tile(np.linspace(0.1, 0.7, 7), (t.size, 1)) + 0.01 * np.sin(t)[:, None]
    return {
        "t": t,
        "q": q,
        "v": np.gradient(q, t, axis=0),
        "tau_measured": np.zeros((t.size, 7)),
        "wrench_true": np.zeros((t.size, 6)),
    }


def test_rate_jitter_and_drops():
    out = SensorModel(SensorConfig(rate_hz=250.0, drop_probability=0.05), seed=1).apply(clean_log(8.0))
    steps = np.diff(out["t"])
    assert (steps > 0).all()
    assert np.median(steps) == pytest.approx(1 / 250, rel=0.05)
    assert steps.std() > 1e-4  # jitter
    assert 0.02 < 1 - out["t"].size / (8.0 * 250) < 0.09  # about 5 % dropped
    assert out["wrench_true"].shape == (out["t"].size, 6)  # truth rides along


def test_noise_offsets_and_quantization():
    config = SensorConfig(
        torque_noise_nm=0.05, offset_pose_nm=0.3, drift_nm=0.0, torque_quantum_nm=0.01, ripple_nm=[0.0] * 7
    )
    out = SensorModel(config, seed=2).apply(clean_log(), touches_s=np.array([[0.2, 0.4], [3.2, 3.6]]))
    tau = out["tau_measured"]
    np.testing.assert_allclose(np.round(tau / 0.01) * 0.01, tau, atol=1e-12)
    before, after = out["t"] < 1.05, out["t"] > 2.55  # the change settles over 1.1..2.5 s
    noise = tau[before] - tau[before].mean(axis=0)
    assert np.std(noise) == pytest.approx(0.05, rel=0.15)
    step = tau[after].mean(axis=0) - tau[before].mean(axis=0)
    assert 0 < np.abs(step).max() < 0.3  # the offset moved between touches
    assert np.abs(tau[before].mean(axis=0)).max() > 0.05  # a pose offset
    np.testing.assert_allclose(out["sensor_offset_true"][before].mean(axis=0), tau[before].mean(axis=0), atol=0.02)


def test_positions_only_and_the_vendor_channel():
    log = clean_log()
    out = SensorModel(SensorConfig(velocity="none", vendor_tau_ext=True), seed=3).apply(
        log, tau_ext_true=np.ones((log["t"].size, 7))
    )
    assert "v" not in out
    assert out["tau_ext"].shape == (out["t"].size, 7)
    assert abs(out["tau_ext"].mean() - 1.0) < 0.3
    with pytest.raises(ValueError, match="true external torque"):
        SensorModel(SensorConfig(vendor_tau_ext=True)).apply(log)


@pytest.mark.parametrize("rate", [50.0, 2000.0])
def test_rates_outside_100_to_1000_hz_are_refused(rate):
    with pytest.raises(ValueError, match="rate_hz"):
        SensorConfig(rate_hz=rate)


def test_same_seed_same_stream():
    a = SensorModel(seed=7).apply(clean_log())
    b = SensorModel(seed=7).apply(clean_log())
    np.testing.assert_array_equal(a["tau_measured"], b["tau_measured"])


def held_log(seconds=3.0, *, moving=False):
    """A clean 1 kHz log holding a pose (or turning joint 1 at 0.2 rad/s), zero torques."""
    t = np.arange(0.0, seconds, 1e-3)
    q = np.tile(np.linspace(0.1, 0.7, 7), (t.size, 1))
    v = np.zeros_like(q)
    if moving:
        q[:, 0] += 0.2 * t
        v[:, 0] = 0.2
    return {"t": t, "q": q, "v": v, "tau_measured": np.zeros((t.size, 7))}


QUIET = dict(jitter_s=0.0, drop_probability=0.0, offset_pose_nm=0.0, offset_touch_nm=0.0, drift_nm=0.0)


@pytest.mark.parametrize("kind", STREAM_KINDS)
def test_each_kind_of_joint_stream(kind):
    config = stream_sensor(SensorConfig(**QUIET, position_quantum_rad=0.0), kind, 500.0)
    out = SensorModel(config, seed=4).apply(held_log())
    assert np.median(np.diff(out["t"])) == pytest.approx(2e-3)
    q_noise = (out["q"] - held_log()["q"][0]).std()
    if kind == "exact":
        assert q_noise == 0.0 and np.array_equal(out["v"], np.zeros_like(out["v"]))
    else:
        assert q_noise == pytest.approx(2e-6, rel=0.1)
    if kind == "noisy_v":
        assert out["v"].std() == pytest.approx(5e-4, rel=0.1)
    assert ("v" in out) == (kind != "no_v")


def test_transmission_ripple_follows_the_motor_angle():
    config = SensorConfig(**QUIET, torque_noise_nm=0.0, torque_quantum_nm=0.0)
    still = SensorModel(config, seed=5).apply(held_log())
    assert np.ptp(still["tau_measured"], axis=0).max() < 1e-12  # a still joint: a constant
    moving = SensorModel(config, seed=5).apply(held_log(moving=True))
    ripple = moving["sensor_ripple_true"][:, 0]
    np.testing.assert_allclose(moving["tau_measured"][:, 0], ripple, atol=1e-12)
    assert np.abs(ripple).max() == pytest.approx(config.ripple_nm[0], rel=0.02)
    # Two cycles per motor turn: 160 · 2 · 0.2 rad/s / 2π ≈ 10.2 Hz on joint 1.
    spectrum = np.abs(np.fft.rfft(ripple - ripple.mean()))
    peak_hz = np.fft.rfftfreq(ripple.size, np.median(np.diff(moving["t"])))[spectrum.argmax()]
    assert peak_hz == pytest.approx(2 * 160 * 0.2 / (2 * np.pi), rel=0.05)
    assert np.ptp(moving["tau_measured"][:, 1:], axis=0).max() < 1e-12  # the other joints stand still


def test_the_vendor_channel_is_low_passed_as_lbr_stack_publishes_it():
    log = held_log()
    steps = np.where(log["t"] >= 1.0, 1.0, 0.0)[:, None] * np.ones(7)
    filtered = SensorModel(SensorConfig(**QUIET, vendor_tau_ext=True), seed=6).apply(log, tau_ext_true=steps)
    raw = SensorModel(SensorConfig(**QUIET, vendor_tau_ext=True, vendor_tau_ext_cutoff_hz=None), seed=6).apply(
        log, tau_ext_true=steps
    )
    # 10 Hz first order: 63 % of a step after 1/(2π·10) s ≈ 16 ms; unfiltered, all of it at once.
    k = np.searchsorted(filtered["t"], 1.0 + 1 / (2 * np.pi * 10.0))
    bias = filtered["tau_ext"][filtered["t"] < 1.0].mean(axis=0)
    assert (filtered["tau_ext"][k] - bias).mean() == pytest.approx(0.63, abs=0.06)
    assert (raw["tau_ext"][k] - raw["tau_ext"][raw["t"] < 1.0].mean(axis=0)).mean() == pytest.approx(1.0, abs=0.06)


def test_bad_sensor_settings_name_the_field():
    with pytest.raises(ValueError, match="velocity"):
        SensorConfig(velocity="sometimes")
    with pytest.raises(ValueError, match="ripple_nm"):
        SensorConfig(ripple_nm=[0.1, 0.1])
    with pytest.raises(ValueError, match="stream kind"):
        stream_sensor(SensorConfig(), "fri")
