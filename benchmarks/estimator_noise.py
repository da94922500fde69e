"""What joint noise does to the external-torque estimate, per estimator and kind of joint stream (issue 15).

Three Drake simulations of the arm (rotors included; the torques are what the
iiwa's link-side sensors read): a known stroke on the pad (1–4 N, friction,
moving point) while the arm holds the home pose under joint impedance; the
arm holding still with nothing touching it; and the arm holding still for 1 s,
then swinging every joint for 2 s (as ``simulate_free_motion``: up to 1 rad/s
and 4 rad/s², ±8 N·m of inertial torque) with nothing touching it. Each goes
through the sensor model with one of the three kinds of joint stream:

- exact: q (quantized to 1 µrad) and v as simulated;
- noisy v: q with 2 µrad white noise, v with 5e-4 rad/s (a controller's estimate);
- no v: q with 2 µrad white noise and no v (KUKA FRI).

and through each estimator: ``auto`` (the default: the momentum observer when v
proves clean, else split), ``split`` alone, and the classic momentum observer
at K = 500 s⁻¹ (the old default) and 50 s⁻¹.
Figures:

- stroke (1 kHz, exact torques): force and moment RMS errors against what
  Drake applied, per sample and after 20 ms averaging, over the touch; the
  estimate's delay behind the true Fz (the shift that best aligns them);
- idle (500 Hz, 0.05 N·m torque noise): the std of τ_ext on joints 1–4 (the
  largest) and of Fz;
- free motion (500 Hz, 0.05 N·m torque noise and the default transmission
  ripple): over the swing, the largest |τ_ext| and the largest per-joint RMS
  (against the mean of the still second before: the sensors' offsets are the
  baseline's job), the share of samples whose raw isolation (one sample, no
  baseline: Python's ``contact_link``) names a contact, the share the service
  reports as touched (the online chain's state, what ``WrenchEstimate.place``
  says), and the touches the online chain segments (any is a false contact). The same
  with the robot's own word that the motion runs (``set_motion_hint``, as the
  simulated robot's command status gives it); with the commanded position
  streamed beside the measured one (the swing's reference, ``q_commanded``),
  the hint read from it by the service's own rule (``motion_hint.HintedLog``);
  with model error (link
  masses +3 %, the pad 10 % heavier: what no estimator can remove; the chain's
  model-error envelope keeps it from reading as contact, ``model_error_envelope``,
  and the same without the envelope), without
  the transmission ripple (whose amplitude is our assumption), and with the ripple
  but without the estimator's online fit of it (``ripple_harmonics: []``).
  And hands on the arm while it swings with that model error (taps on links 4
  and 6, a 20 N push on link 3): how many are segmented, and what else is
  reported as touched. Last, the swing at random poses (the datasets' rule),
  each with a model error of its own (half drawn within the simulator's
  bounds, half at corners with random signs), with and without the envelope;
  and the lightest tap on links 2, 4 and 6 the chain finds on the swinging arm,
  with the exact model and off it, with the envelope and without (its price).

The noise budget's trade: the split estimator's ``dynamic_noise_nm`` sets H's bandwidth, so a wider
budget shows a swing's onset sooner (a smaller |τ_ext| peak) and passes more joint noise into the stroke's
moment and the idle estimate; the worst of three noise seeds at each budget of ``BUDGETS_NM``.

Also checked: the stroke on the still arm with a constant ``q_commanded`` gives
bit-identical estimates to the same stroke without it (``stroke_commanded_identical``).

Prints a table, then one JSON object on the last line.

    python benchmarks/estimator_noise.py [--seed 0] [--random-poses 8] [--model-error-scale 1]
"""

import argparse
import json
import time

import numpy as np

from digitact.clients.simulation.arm import hold_trajectory, simulate_arm
from digitact.clients.simulation.arm_touch import ArmTouch, tap
from digitact.clients.simulation.model_error import ModelErrorConfig, ModelPerturbation, draw_perturbation
from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.scenarios import (
    contact_window,
    home_pose,
    simulate_hold_then_swing,
    simulate_pad_stroke,
)
from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig, SensorModel, stream_sensor
from digitact.learning.datasets import pose_set
from digitact.service.core.motion_hint import HintedLog
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import ContactEstimator, EstimatorConfig, estimate_log
from digitact.service.estimation.isolation import NO_CONTACT
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.logs import validate_robot_log
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.recognition.online import OnlinePipeline, PipelineConfig

SMOOTH_S = 0.02
ESTIMATORS = {
    "auto (default)": MomentumObserverConfig(),
    "split": MomentumObserverConfig(method="split"),
    "momentum K=500": MomentumObserverConfig(method="momentum", gain=500.0),
    "momentum K=50": MomentumObserverConfig(method="momentum", gain=50.0),
}
# Only what the figure is about: no offsets, drift, jitter or drops (their effects are the baseline's).
QUIET = SensorConfig(
    jitter_s=0.0,
    drop_probability=0.0,
    offset_pose_nm=0.0,
    offset_touch_nm=0.0,
    drift_nm=0.0,
    torque_quantum_nm=0.0,
    ripple_nm=[0.0] * 7,
    torque_noise_nm=0.0,
)


def _smooth(x: np.ndarray, samples: int) -> np.ndarray:
    kernel = np.ones(samples) / samples
    return np.stack([np.convolve(x[:, j], kernel, mode="same") for j in range(x.shape[1])], axis=1)


def _delay_ms(t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, window: np.ndarray) -> float:
    """The shift [ms] (0..40) that best aligns the estimated Fz with the true one over ``window``."""
    dt = float(np.median(np.diff(t)))
    k = np.flatnonzero(window)
    errors = [np.mean((estimate[k + s] - truth[k]) ** 2) for s in range(int(0.04 / dt))]
    return float(np.argmin(errors) * dt * 1e3)


TAP_PEAKS_N = (3.0, 5.0, 10.0, 20.0, 40.0)
"""The taps tried on the swinging arm, lightest first [N]."""
MOVING_HANDS = [*tap(4, 1.5), *tap(6, 2.0), ArmTouch(3, 2.5, 0.3, 20.0, "push")]
"""Hands on the arm while it swings (from 1 s): taps on links 4 and 6, a 20 N push on link 3."""


def stream(clean: dict, kind: str, rate_hz: float, seed: int, *, torque_noise_nm: float, ripple: bool) -> dict:
    """``clean`` through the sensor model for one kind of joint stream."""
    base = QUIET if not ripple else SensorConfig(**{**QUIET.__dict__, "ripple_nm": SensorConfig().ripple_nm})
    config = stream_sensor(base, kind, rate_hz)
    config.torque_noise_nm = torque_noise_nm
    return SensorModel(config, seed=seed).apply(clean)


def _hinted_parts(robot_log, pipeline: OnlinePipeline, hint: bool):
    """The log's batches; with ``hint``, cut at t = 1 s, where the robot's word of a motion comes
    (the estimator told just before the first sample of the motion)."""
    for batch in robot_log.batches():
        cut = int(np.searchsorted(batch.t, 1.0)) if hint else 0
        if 0 < cut < len(batch):
            yield batch[:cut]
            pipeline.estimator.set_motion_hint(True)
            yield batch[cut:]
        else:
            yield batch


def free_motion_figures(
    model,
    log: dict,
    observer: MomentumObserverConfig,
    *,
    hint: bool = False,
    commanded: bool = False,
    envelope: bool = True,
) -> dict:
    """τ_ext over the swing against the still second before, contact samples, segmented touches.
    ``hint``: set_motion_hint at the swing's known start; ``commanded``: the hint from the log's
    q_commanded, by the service's rule; ``envelope``: the pipeline's model-error envelope on or off."""
    config = PipelineConfig(model_error_envelope=envelope)
    config.estimator.observer = observer
    pipeline = OnlinePipeline(model, config)
    robot_log = validate_robot_log(log)
    if commanded:
        robot_log = HintedLog(robot_log, pipeline.estimator.set_motion_hint)
    tau, links, touching, touches = [], [], [], 0
    for batch in _hinted_parts(robot_log, pipeline, hint):
        block = pipeline.estimate(batch)
        in_contact = np.zeros(len(batch), bool)
        for k, _, touch in pipeline.advance(block, batch.q):
            in_contact[k] = pipeline.segmenter.in_contact  # what the service reports as the sample's contact
            touches += touch is not None
        tau.append(block.tau_ext)
        links += [block.estimate(k).contact_link for k in range(len(block))]
        touching.append(in_contact)
    tau, links, touching, t = np.concatenate(tau), np.array(links), np.concatenate(touching), robot_log.t
    moving = t >= 1.0
    offset = tau[(t > 0.5) & (t < 1.0)].mean(axis=0)
    return {
        "free_tau_max_nm": float(np.abs(tau[moving] - offset).max()),
        "free_tau_rms_nm": float(np.sqrt(((tau[moving] - offset) ** 2).mean(axis=0)).max()),
        "free_contact_pct": 100 * float(np.mean(links[moving] != NO_CONTACT)),
        "free_reported_contact_pct": 100 * float(np.mean(np.array(touching)[moving])),
        "free_touches": touches,
    }


def moving_hands_figures(model, log: dict, hands: list) -> dict:
    """Hands on the swinging arm (``hands``, ArmTouch): how many the online chain segments as one touch
    that begins within the hand's span, and the share of the swing's other samples (0.1 s from any
    hand's force) it reports as touched."""
    t, touching, touches = _segmented(model, log, PipelineConfig())
    found = sum(any(hand.start_s <= s.t_start <= hand.start_s + hand.duration_s for s in touches) for hand in hands)
    near = np.zeros(len(t), bool)
    for hand in hands:
        near |= (t >= hand.start_s - 0.1) & (t <= hand.start_s + hand.duration_s + 0.1)
    elsewhere = (t >= 1.0) & ~near
    return {
        "hands_found": found,
        "hands": len(hands),
        "touches": len(touches),
        "reported_elsewhere_pct": 100 * float(np.mean(touching[elsewhere])),
    }


def random_model_error_figures(model, seed: int, count: int, scale: float = 1.0) -> dict:
    """The swing at ``count`` random poses (the datasets' rule), each with a model error of its own:
    the first half drawn within the simulator's bounds (ModelErrorConfig), the rest at corners with
    random signs (each link ±3 %, the pad ±10 %, its centre of mass ±5 mm per axis); ``scale`` times
    those bounds (a robot further off its model than the envelope is made for). Per kind of stream:
    the share of swing samples reported as touched with and without the model-error envelope."""
    nominal = ModelErrorConfig()
    bounds = ModelErrorConfig(
        scale * nominal.link_mass_fraction, scale * nominal.pad_mass_fraction, scale * nominal.pad_com_m
    )
    rng = np.random.default_rng(seed + 11)
    cases = []
    for i, (_, q) in enumerate(pose_set(model, f"random:{count}", rng)):
        if i < count // 2:
            perturbation = draw_perturbation(bounds, rng)
        else:
            signs = rng.choice([-1.0, 1.0], NUM_JOINTS + 4)
            perturbation = ModelPerturbation(
                tuple(1.0 + bounds.link_mass_fraction * signs[:NUM_JOINTS]),
                1.0 + bounds.pad_mass_fraction * signs[NUM_JOINTS],
                tuple(bounds.pad_com_m * signs[-3:]),
            )
        clean = simulate_hold_then_swing(q, perturbation=perturbation)
        for kind in ("exact", "no_v"):
            log = stream(clean, kind, 500.0, seed + i, torque_noise_nm=0.05, ripple=True)
            on = free_motion_figures(model, log, MomentumObserverConfig())["free_reported_contact_pct"]
            off = free_motion_figures(model, log, MomentumObserverConfig(), envelope=False)
            cases.append({"case": i, "kind": kind, "on_pct": on, "off_pct": off["free_reported_contact_pct"]})
    return {
        "cases": cases,
        "clean_on": sum(c["on_pct"] == 0.0 for c in cases),
        "clean_off": sum(c["off_pct"] == 0.0 for c in cases),
        "worst_on_pct": max(c["on_pct"] for c in cases),
        "worst_off_pct": max(c["off_pct"] for c in cases),
        "runs": len(cases),
    }


def moving_tap_figures(model, seed: int) -> dict:
    """The lightest tap (80 ms half-sine, of TAP_PEAKS_N) on links 2, 4 and 6 that the online chain
    segments while the arm swings (the tap at 2 s), with the exact model and with the model off (the
    corner), with the model-error envelope and without: what the envelope costs and what it buys."""
    q = home_pose(model)
    corner = ModelPerturbation((1.03,) * 7, 1.10, (0.005, 0.005, 0.005))
    lightest: dict[str, float | None] = {}
    for link in (2, 4, 6):
        for model_name, perturbation in (("exact model", None), ("model off", corner)):
            found = {"envelope": None, "no envelope": None}
            for peak in TAP_PEAKS_N:
                kwargs = {} if perturbation is None else {"perturbation": perturbation}
                clean = simulate_hold_then_swing(q, arm_touches=tap(link, 2.0, peak_n=peak), **kwargs)
                log = stream(clean, "no_v", 500.0, seed, torque_noise_nm=0.05, ripple=True)
                for name, envelope in (("envelope", True), ("no envelope", False)):
                    if found[name] is None:
                        _, _, touches = _segmented(model, log, PipelineConfig(model_error_envelope=envelope))
                        if any(2.0 <= touch.t_start <= 2.08 for touch in touches):  # begins within the tap
                            found[name] = peak
            for name, peak in found.items():
                lightest[f"link {link}, {model_name}, {name}"] = peak
    return lightest


def _segmented(model, log: dict, config: PipelineConfig) -> tuple[np.ndarray, np.ndarray, list]:
    """``log`` through the online chain: (t, whether each sample was reported as touched, the segments
    of the touches that ended)."""
    pipeline = OnlinePipeline(model, config)
    robot_log = validate_robot_log(log)
    touching, segments = [], []
    for batch in robot_log.batches():
        block = pipeline.estimate(batch)
        for _, _, touch in pipeline.advance(block, batch.q):
            touching.append(pipeline.segmenter.in_contact)
            if touch is not None:
                segments.append(touch.segment)
    return robot_log.t, np.array(touching), segments


def stroke_and_idle_figures(model, clean: dict, profile, kind: str, observer, seed: int) -> dict:
    """The stroke's wrench errors (1 kHz, exact torques) and the idle noise (500 Hz, 0.05 N·m torque
    noise) through one estimator and kind of joint stream."""
    log = stream(clean["stroke"], kind, 1000.0, seed, torque_noise_nm=0.0, ripple=False)
    estimate = estimate_log(ContactEstimator(model, EstimatorConfig(observer=observer)), validate_robot_log(log))
    window = contact_window(log["t"], profile)
    n = round(SMOOTH_S * 1000.0)
    raw = wrench_accuracy(estimate["wrench"], estimate["contact_point"], log["wrench_true"],
                          log["contact_point_true"], window)  # fmt: skip
    smooth = wrench_accuracy(_smooth(estimate["wrench"], n), estimate["contact_point"],
                             _smooth(log["wrench_true"], n), log["contact_point_true"], window)  # fmt: skip
    row = {
        "stroke_force_pct": 100 * raw.force_relative,
        "stroke_moment_pct": 100 * raw.moment_relative,
        "stroke_force_20ms_pct": 100 * smooth.force_relative,
        "stroke_moment_20ms_pct": 100 * smooth.moment_relative,
        "stroke_fz_delay_ms": _delay_ms(log["t"], estimate["wrench"][:, 2], log["wrench_true"][:, 2], window),
    }
    log = stream(clean["idle"], kind, 500.0, seed, torque_noise_nm=0.05, ripple=False)
    estimate = estimate_log(ContactEstimator(model, EstimatorConfig(observer=observer)), validate_robot_log(log))
    settled = log["t"] > 1.0
    return row | {
        "idle_tau_std_nm": float(estimate["tau_ext"][settled, :4].std(axis=0).max()),
        "idle_fz_std_n": float(estimate["wrench"][settled, 2].std()),
    }


BUDGETS_NM = (0.03, 0.05, 0.06)
"""The split estimator's ``dynamic_noise_nm`` tried in the budget trade (0.03 the default)."""


def budget_trade(model, clean: dict, profile, seeds: range) -> list[dict]:
    """Per noise budget of the dynamic part (BUDGETS_NM), the worst over ``seeds`` of the sensor noise:
    stroke force and moment after 20 ms, idle τ_ext noise against exact joints', the swing's largest
    |τ_ext|. Noisy joints without v (with a noisy v the split estimator's figures are the same: it
    does not use v). A wider H shows the swing's onset sooner and passes more noise."""
    # The exact joints' idle noise, the ratio's reference, does not depend on the budget.
    exact = {
        seed: stroke_and_idle_figures(model, clean, profile, "exact", MomentumObserverConfig(), seed)["idle_tau_std_nm"]
        for seed in seeds
    }
    rows = []
    for budget in BUDGETS_NM:
        observer = MomentumObserverConfig(dynamic_noise_nm=budget)
        worst: dict[str, float] = {"budget_nm": budget}
        for seed in seeds:
            noisy = stroke_and_idle_figures(model, clean, profile, "no_v", observer, seed)
            log = stream(clean["free"], "no_v", 500.0, seed, torque_noise_nm=0.05, ripple=True)
            free = free_motion_figures(model, log, observer)
            cell = {
                "force_20ms_pct": noisy["stroke_force_20ms_pct"],
                "moment_20ms_pct": noisy["stroke_moment_20ms_pct"],
                "idle_ratio": noisy["idle_tau_std_nm"] / exact[seed],
                "free_tau_max_nm": free["free_tau_max_nm"],
            }
            worst = worst | {k: max(v, worst.get(k, -np.inf)) for k, v in cell.items()}
        rows.append(worst)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    parser.add_argument(
        "--random-poses", type=int, default=8, help="random poses with a model error each, for the swing"
    )
    parser.add_argument(
        "--model-error-scale", type=float, default=1.0, help="those model errors' bounds times this (default 1)"
    )
    args = parser.parse_args()
    started = time.perf_counter()
    model = RobotModel()
    q = home_pose(model)
    profile = StrokeForceProfile()
    clean = {
        "stroke": simulate_pad_stroke(q, profile),
        "idle": simulate_arm(4.0, desired=hold_trajectory(q)),
        "free": simulate_hold_then_swing(q),
        # Model error: every link 3 % heavier, the pad 10 % heavier with its COM 5 mm off (worst corners).
        "free, model error": simulate_hold_then_swing(
            q, perturbation=ModelPerturbation((1.03,) * 7, 1.10, (0.005, 0.005, 0.005))
        ),
        # The same, with hands on the swinging arm: a tap on link 4, one on link 6, a 20 N push on link 3.
        "free, model error, hands": simulate_hold_then_swing(
            q,
            perturbation=ModelPerturbation((1.03,) * 7, 1.10, (0.005, 0.005, 0.005)),
            arm_touches=MOVING_HANDS,
        ),
    }
    results: dict[str, dict] = {}
    free: dict[str, dict] = {}
    hands: dict[str, dict] = {}
    for estimator_name, observer in ESTIMATORS.items():
        for kind in STREAM_KINDS:
            row = stroke_and_idle_figures(model, clean, profile, kind, observer, args.seed)
            # Free motion at 500 Hz: torque noise and the transmission ripple.
            log = stream(clean["free"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=True)
            row |= free_motion_figures(model, log, observer)
            results[f"{estimator_name} | {kind}"] = row
    for kind in ("noisy_v", "no_v"):
        log = stream(clean["free"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=True)
        free[f"auto, motion hint | {kind}"] = free_motion_figures(model, log, MomentumObserverConfig(), hint=True)
        free[f"auto, commanded position streamed | {kind}"] = free_motion_figures(
            model, log, MomentumObserverConfig(), commanded=True
        )
        log = stream(clean["free, model error"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=True)
        free[f"auto, model error | {kind}"] = free_motion_figures(model, log, MomentumObserverConfig())
        free[f"auto, model error, envelope off | {kind}"] = free_motion_figures(
            model, log, MomentumObserverConfig(), envelope=False
        )
        log = stream(clean["free, model error, hands"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=True)
        hands[kind] = moving_hands_figures(model, log, MOVING_HANDS)
        log = stream(clean["free"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=False)
        free[f"auto, no ripple | {kind}"] = free_motion_figures(model, log, MomentumObserverConfig())
        log = stream(clean["free"], kind, 500.0, args.seed, torque_noise_nm=0.05, ripple=True)
        no_fit = MomentumObserverConfig(ripple_harmonics=[])
        free[f"auto, fit off | {kind}"] = free_motion_figures(model, log, no_fit)

    trade = budget_trade(model, clean, profile, range(args.seed, args.seed + 3))
    random_error = random_model_error_figures(model, args.seed, args.random_poses, args.model_error_scale)
    lightest_taps = moving_tap_figures(model, args.seed)

    # Writing is unaffected: a still arm's constant commanded position changes nothing, bit for bit.
    identical = {}
    for kind in STREAM_KINDS:
        log = stream(clean["stroke"], kind, 1000.0, args.seed, torque_noise_nm=0.0, ripple=False)
        held = {**log, "q_commanded": np.tile(q, (len(log["t"]), 1))}
        without = estimate_log(ContactEstimator(model), validate_robot_log(log))
        estimator = ContactEstimator(model)
        with_commanded = estimate_log(estimator, HintedLog(validate_robot_log(held), estimator.set_motion_hint))
        identical[kind] = all(np.array_equal(without[key], with_commanded[key], equal_nan=True) for key in without)

    header = (
        f"{'estimator | stream':44s} {'force %':>8s} {'moment %':>9s} {'F 20ms %':>9s} {'M 20ms %':>9s} "
        f"{'delay ms':>9s} {'idle τ':>8s} {'idle Fz':>8s} {'free max':>9s} {'free rms':>9s} {'raw cont %':>10s} "
        f"{'reported %':>10s} {'touches':>8s}"
    )
    print(header)
    for name, r in results.items():
        print(
            f"{name:44s} {r['stroke_force_pct']:8.2f} {r['stroke_moment_pct']:9.2f} {r['stroke_force_20ms_pct']:9.2f} "
            f"{r['stroke_moment_20ms_pct']:9.2f} {r['stroke_fz_delay_ms']:9.1f} {r['idle_tau_std_nm']:8.4f} "
            f"{r['idle_fz_std_n']:8.4f} {r['free_tau_max_nm']:9.3f} {r['free_tau_rms_nm']:9.3f} "
            f"{r['free_contact_pct']:10.1f} {r['free_reported_contact_pct']:10.1f} {r['free_touches']:8d}"
        )
    for name, r in free.items():
        print(
            f"{name:44s} {'':8s} {'':9s} {'':9s} {'':9s} {'':9s} {'':8s} {'':8s} {r['free_tau_max_nm']:9.3f} "
            f"{r['free_tau_rms_nm']:9.3f} {r['free_contact_pct']:10.1f} {r['free_reported_contact_pct']:10.1f} "
            f"{r['free_touches']:8d}"
        )
    results |= free
    for kind, r in hands.items():
        print(
            f"model error, hands on the swinging arm | {kind}: {r['hands_found']} of {r['hands']} found "
            f"({r['touches']} touches), contact reported on {r['reported_elsewhere_pct']:.1f} % of the swing's "
            "other samples"
        )
    for c in random_error["cases"]:
        print(
            f"random pose {c['case']}, its own model error | {c['kind']}: contact reported on "
            f"{c['on_pct']:.1f} % of the swing (envelope off: {c['off_pct']:.1f} %)"
        )
    print(
        f"random poses and model errors: no contact reported in {random_error['clean_on']} of "
        f"{random_error['runs']} swings (envelope off: {random_error['clean_off']}); worst "
        f"{random_error['worst_on_pct']:.1f} % (off: {random_error['worst_off_pct']:.1f} %)"
    )
    for name, peak in lightest_taps.items():
        print(f"lightest tap found on the swinging arm, {name}: {'none' if peak is None else f'{peak:g} N'}")
    print("the dynamic part's noise budget (no v; worst of 3 noise seeds): F 20ms %, M 20ms %, idle ratio, swing max")
    for r in trade:
        print(
            f"  dynamic_noise_nm {r['budget_nm']:.2f}: {r['force_20ms_pct']:.2f} / {r['moment_20ms_pct']:.2f} % "
            f"(target 3 / 5), {r['idle_ratio']:.2f}× (target 2×), {r['free_tau_max_nm']:.3f} N·m (target 0.5)"
        )
    print(f"stroke with a constant q_commanded bit-identical to one without: {identical}")
    print(f"({time.perf_counter() - started:.0f} s)")
    figures = {name: {k: round(v, 4) for k, v in r.items()} for name, r in results.items()}
    figures |= {f"model error, hands on the swinging arm | {kind}": r for kind, r in hands.items()}
    figures["random poses and model errors"] = {k: v for k, v in random_error.items() if k != "cases"}
    figures["lightest tap on the swinging arm [N]"] = lightest_taps
    figures["noise budget trade"] = [{k: round(v, 4) for k, v in r.items()} for r in trade]
    print(json.dumps(figures | {"stroke_commanded_identical": identical}))


if __name__ == "__main__":
    main()
