"""The sensor model: rate, jitter, drops, noise, offsets, quantization, optional channels."""

import numpy as np
import pytest

from digitact.clients.simulation.sensors import SensorConfig, SensorModel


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
