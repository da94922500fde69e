"""``digitact check-signals`` on simulated idle logs: the stream kinds, a wrong sign, drift, motion, bad files."""

import json
import re

import numpy as np
import pytest

from digitact.cli import main
from digitact.clients.simulation.arm import hold_trajectory, simulate_arm
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.service.estimation.signal_check import MAX_DETECTION_THRESHOLD_N
from digitact.service.logs import save_npz_atomic

RATE_HZ = 500.0
LOG_KEYS = ("t", "q", "v", "tau_measured")


@pytest.fixture(scope="module")
def streams(model) -> dict[str, dict[str, np.ndarray]]:
    """One 6 s idle simulation at the home pose, as each kind of stream would carry it."""
    clean = simulate_arm(6.0, desired=hold_trajectory(home_pose(model)))
    out = {}
    for seed, kind in enumerate(("exact", "noisy_v", "no_v")):
        streamed = SensorModel(stream_sensor(SensorConfig(), kind, RATE_HZ), seed=seed + 1).apply(clean)
        out[kind] = {key: streamed[key] for key in LOG_KEYS if key in streamed}
    return out


def write(tmp_path, log: dict, name: str = "idle.npz") -> str:
    path = tmp_path / name
    save_npz_atomic(path, log)
    return str(path)


def check(path: str, capsys, *args: str) -> tuple[int, str, str]:
    code = main(["check-signals", path, *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def report_of(path: str, capsys) -> tuple[int, dict]:
    code, out, _ = check(path, capsys, "--json")
    return code, json.loads(out)


def test_a_good_idle_log_passes_and_names_the_method_and_noise_floor(streams, tmp_path, capsys):
    code, out, err = check(write(tmp_path, streams["no_v"]), capsys)
    assert code == 0, out
    assert err == ""
    assert "estimator: split" in out
    seen_from = float(re.search(r"a press is seen from ([0-9.]+) N", out).group(1))
    assert 0.0 < seen_from <= MAX_DETECTION_THRESHOLD_N
    assert re.search(r"noise floor: Fz 0\.\d+ N", out)
    # The sensor model's own slow drift and offsets are normal: no warning about them.
    assert "offset drifts" not in out
    assert "sign of tau_measured" not in out
    assert "good enough" in out.splitlines()[-1] and "not" not in out.splitlines()[-1]


def test_exact_v_uses_the_momentum_observer(streams, tmp_path, capsys):
    code, report = report_of(write(tmp_path, streams["exact"]), capsys)
    assert code == 0
    assert report["method"] == "momentum"
    assert report["momentum_noise_nm"] <= report["momentum_budget_nm"]
    assert not any("velocity noise" in warning for warning in report["warnings"])
    code, out, _ = check(write(tmp_path, streams["exact"]), capsys)
    assert "estimator: momentum (v is clean" in out


def test_noisy_v_uses_split_and_says_to_drop_v(streams, tmp_path, capsys):
    code, out, _ = check(write(tmp_path, streams["noisy_v"]), capsys)
    assert code == 0  # a warning, not a failure: the estimator copes without v
    assert "estimator: split (v is too noisy for the momentum observer" in out
    assert "velocity noise dominates" in out
    assert re.search(r"through a \d+ Hz filter with \d+ ms lead", out)


def test_no_v_uses_split_without_a_velocity_warning(streams, tmp_path, capsys):
    code, report = report_of(write(tmp_path, streams["no_v"]), capsys)
    assert code == 0
    assert report["method"] == "split"
    assert report["has_v"] is False and report["v_noise_rad_s"] is None
    assert not any("velocity" in warning for warning in report["warnings"])


def test_negated_tau_measured_fails_with_the_sign_warning(streams, tmp_path, capsys):
    log = dict(streams["no_v"], tau_measured=-streams["no_v"]["tau_measured"])
    code, out, _ = check(write(tmp_path, log), capsys)
    assert code == 1
    assert "sign of tau_measured looks inverted" in out
    assert "negate it" in out


def test_a_drifting_offset_is_warned_about(streams, tmp_path, capsys):
    log = dict(streams["no_v"])
    t = log["t"]
    tau = log["tau_measured"].copy()
    tau[:, 1] += 0.5 / 60.0 * (t - t[0])  # 0.5 N·m/min on joint 2
    log["tau_measured"] = tau
    code, report = report_of(write(tmp_path, log), capsys)
    assert report["drift_nm_per_min"][1] == pytest.approx(-0.5, abs=0.1)  # τ_ext = −τ_measured − τ_g
    drift = [warning for warning in report["warnings"] if warning.startswith("offset drifts")]
    assert len(drift) == 1 and "on joint 2" in drift[0]
    assert code == 0  # the baseline follows it


def test_loud_torque_sensors_fail_on_the_noise_floor_without_a_false_drift(streams, tmp_path, capsys):
    log = dict(streams["no_v"])
    noise = np.random.default_rng(7).normal(0.0, 0.4, log["tau_measured"].shape)  # 8× the sensor model's
    log["tau_measured"] = log["tau_measured"] + noise
    code, report = report_of(write(tmp_path, log), capsys)
    assert code == 1
    assert report["detection_threshold_n"] > MAX_DETECTION_THRESHOLD_N
    assert any(warning.startswith("noise floor too high: a press is seen only from") for warning in report["warnings"])
    # Its slopes scatter past the drift threshold; that is noise, not drift.
    assert not any(warning.startswith("offset drifts") for warning in report["warnings"])


def test_a_moving_arm_fails(streams, tmp_path, capsys):
    log = dict(streams["no_v"])
    t = log["t"]
    q = log["q"].copy()
    q[:, 0] += 0.3 * (t - t[0]) / (t[-1] - t[0])  # joint 1 turns 0.3 rad: gravity stays as it was
    log["q"] = q
    code, out, _ = check(write(tmp_path, log), capsys)
    assert code == 1
    assert re.search(r"the arm moved during the recording \(q spans 0\.3 rad on joint 1\)", out)


@pytest.mark.parametrize("kind", ["noisy_v", "no_v"])
def test_the_learnt_position_noise_matches_the_sensor_model(streams, tmp_path, capsys, kind):
    expected = SensorConfig().position_noise_rad
    _, report = report_of(write(tmp_path, streams[kind]), capsys)
    assert np.allclose(report["q_noise_rad"], expected, rtol=0.3)
    # The observer learns it from its first 0.25 s only: each joint scatters more, their median not.
    assert np.median(report["position_noise_rad"]) == pytest.approx(expected, rel=0.3)


def test_json_has_the_figures(streams, tmp_path, capsys):
    code, report = report_of(write(tmp_path, streams["noisy_v"]), capsys)
    assert code == 0 and report["ok"] is True
    assert report["samples"] == len(streams["noisy_v"]["t"])
    assert report["rate_hz"] == pytest.approx(RATE_HZ, rel=0.01)
    assert report["duration_s"] == pytest.approx(6.0, abs=0.01)
    assert report["has_v"] is True and report["has_tau_ext"] is False
    for key in ("q_noise_rad", "v_noise_rad_s", "tau_measured_noise_nm", "offset_nm", "drift_nm_per_min"):
        assert len(report[key]) == 7, key
    # The torque sensors' white noise is the sensor model's 0.05 N·m.
    assert np.allclose(report["tau_measured_noise_nm"], SensorConfig().torque_noise_nm, rtol=0.2)
    assert np.allclose(report["v_noise_rad_s"], SensorConfig().velocity_noise_rad_s, rtol=0.2)
    assert report["method"] == "split" and report["momentum_noise_nm"] > report["momentum_budget_nm"]
    assert 0.0 < report["fz_detection_noise_n"] < report["fz_noise_n"]  # the window averages noise down
    assert report["detection_threshold_n"] == pytest.approx(
        max(report["k_sigma"] * report["fz_detection_noise_n"], report["fz_floor_n"])
    )
    assert all(scatter > 0 for scatter in report["touch_scatter_mm"])


def test_a_short_recording_is_warned_about(streams, tmp_path, capsys):
    log = streams["no_v"]
    short = {key: value[log["t"] - log["t"][0] < 3.0] for key, value in log.items()}
    _, report = report_of(write(tmp_path, short), capsys)
    assert any(warning.startswith("recording is short (3.0 s)") for warning in report["warnings"])


@pytest.mark.parametrize("problem", ["missing q", "not an npz", "too short"])
def test_a_bad_file_is_one_error_line(streams, tmp_path, capsys, problem):
    log = streams["no_v"]
    if problem == "missing q":
        path = write(tmp_path, {key: value for key, value in log.items() if key != "q"})
        words = "key 'q': missing"
    elif problem == "not an npz":
        path = str(tmp_path / "idle.npz")
        (tmp_path / "idle.npz").write_text("not a zip")
        words = "not an .npz (zip) file: it is text"
    else:
        path = write(tmp_path, {key: value[:200] for key, value in log.items()})  # 0.4 s
        words = "too short to check"
    code, out, err = check(path, capsys)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert err.startswith("digitact check-signals: error: ") and words in err
