"""How well the pad wrench is recovered under model error and sensor noise (issue 2, 5c).

First the exact model in the paper's home pose and in a pose offset by
(+150, −200, +100) mm. Then the simulated arm carries a 1.0 kg payload on
its flange and holds the home pose while the same known stroke (1–4 N,
friction drag, moving point) acts on the pad; the estimator runs with the
exact model, or believing the
payload 10 % lighter or heavier, on clean torques or with 0.05 N·m white
noise per joint. Each case is judged three ways:

- raw: every sample from 50 ms after touch-down to lift-off;
- baseline: minus the mean wrench of the 0.2 s before touch-down (a
  stand-in for the sliding-window baseline correction of the recognition
  pipeline: model error at a fixed pose is a constant offset);
- baseline + 20 ms: additionally averaged over 20 ms, the span one of the
  100 resampled points of a 2 s digit covers.

A touch-point error of "inf" means the estimate saw no press (|Fz| ≤ 0.5 N)
where the true press exceeded 1 N.

Prints a table, then one JSON object on the last line.

    python benchmarks/estimator_accuracy.py
"""

import argparse
import dataclasses
import json

import numpy as np

from digitact.clients.simulation.arm import ArmSimulationConfig
from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.scenarios import contact_window, home_pose, offset_pose, simulate_pad_stroke
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import ContactEstimator, estimate_log
from digitact.service.logs import validate_robot_log
from digitact.service.models import PayloadConfig, RobotModel, RobotModelConfig

PAYLOAD = PayloadConfig(mass_kg=1.0, com_m=[0.0, 0.03, 0.07], inertia_diag_kg_m2=[2e-3, 2e-3, 1e-3])
NOISE_NM = 0.05
BASELINE_S = 0.2
SMOOTH_S = 0.02
OFFSET_M = (0.15, -0.2, 0.1)  # one of the paper's random-pose corners that our model reaches


def _smooth(x: np.ndarray, samples: int) -> np.ndarray:
    """Centred moving average along axis 0 (NaN-aware for touch points)."""
    kernel = np.ones(samples) / samples
    out = np.empty_like(x)
    for j in range(x.shape[1]):
        out[:, j] = np.convolve(x[:, j], kernel, mode="same")
    return out


def _touch_point(wrench: np.ndarray, threshold: float) -> np.ndarray:
    fz = wrench[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        point = np.stack([-wrench[:, 4] / fz, wrench[:, 3] / fz], axis=1)
    point[np.abs(fz) <= threshold] = np.nan
    return point


def judge(result: dict, log: dict, profile: StrokeForceProfile, rate_hz: float) -> dict[str, dict]:
    """Raw, baseline-corrected and smoothed accuracy of one estimate."""
    t = result["t"]
    window = contact_window(t, profile)
    before = (t >= profile.start_s - BASELINE_S) & (t < profile.start_s)
    wrench = result["wrench"]
    corrected = wrench - wrench[before].mean(axis=0)
    smoothed = _smooth(corrected, round(SMOOTH_S * rate_hz))
    truth_smoothed = _smooth(log["wrench_true"], round(SMOOTH_S * rate_hz))
    out = {}
    for name, estimate, truth in [
        ("raw", wrench, log["wrench_true"]),
        ("baseline", corrected, log["wrench_true"]),
        ("baseline+20ms", smoothed, truth_smoothed),
    ]:
        accuracy = wrench_accuracy(estimate, _touch_point(estimate, 0.5), truth, _touch_point(truth, 0.5), window)
        out[name] = accuracy.as_dict()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    args = parser.parse_args()
    true_config = RobotModelConfig(payload=PAYLOAD)
    true_model = RobotModel(true_config)
    q = home_pose(true_model)
    profile = StrokeForceProfile()
    # The simulated arm has its rotors; the estimator models the link side (what the sensors see).
    sim_config = ArmSimulationConfig(model=dataclasses.replace(true_config, reflected_inertia=True))
    log = simulate_pad_stroke(q, profile, config=sim_config)
    rng = np.random.default_rng(args.seed)
    noisy = dict(log, tau_measured=log["tau_measured"] + rng.normal(0.0, NOISE_NM, log["tau_measured"].shape))

    cases = {}
    # Case a of the issue: the exact model, no payload, in two poses.
    bare = RobotModel()
    for pose_name, pose in (("home", home_pose(bare)), ("offset", offset_pose(bare, OFFSET_M))):
        bare_log = simulate_pad_stroke(pose, profile)
        result = estimate_log(ContactEstimator(bare), validate_robot_log(bare_log))
        cases[f"{pose_name} pose, no payload, clean"] = {"raw": judge(result, bare_log, profile, 1000.0)["raw"]}
    for payload_error in (0.0, -0.10, +0.10):
        believed = dataclasses.replace(PAYLOAD, mass_kg=PAYLOAD.mass_kg * (1.0 + payload_error))
        model = RobotModel(RobotModelConfig(payload=believed))
        for noise_name, stream in (("clean", log), (f"noise {NOISE_NM} Nm", noisy)):
            result = estimate_log(ContactEstimator(model), validate_robot_log(stream))
            name = f"payload {payload_error * 100:+.0f} %, {noise_name}"
            cases[name] = judge(result, log, profile, sim_config.sample_rate_hz)

    print(f"{'case':32s} {'judged':14s} {'force %':>8s} {'moment %':>9s} {'point max mm':>13s} {'point rms mm':>13s}")
    for name, judged in cases.items():
        for how, a in judged.items():
            print(
                f"{name:32s} {how:14s} {a['force_relative'] * 100:8.2f} {a['moment_relative'] * 100:9.2f} "
                f"{a['touch_point_max_error_mm']:13.2f} {a['touch_point_rms_error_mm']:13.2f}"
            )
    # JSON has no infinity: a touch point missed where the truth pressed is reported as null.
    summary = {
        name: {
            how: {k: round(v, 4) if np.isfinite(v) else None for k, v in a.items() if k != "samples"}
            for how, a in judged.items()
        }
        for name, judged in cases.items()
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
