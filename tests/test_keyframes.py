"""Keyframes (``MomentumObserverConfig.keyframe_rad``) against Drake's exact evaluation at every sample.

The estimators reuse M(q) and τ_g(q) (and the wrench fit its pad Jacobian) while the arm holds
still near the place they were evaluated. Judged on simulated streams with the sensors' noise
(2 µrad encoder noise, jittered clock, drops): while a finger writes on the held arm the pad wrench
stays within 0.5 % RMS of per-sample exact evaluation and most samples need no Drake call; while
the arm swings nearly every sample is exact and τ_ext stays within a few mN·m.
"""

import numpy as np
import pytest

from digitact.clients.simulation.scenarios import offset_pose, simulate_pad_stroke
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.service.estimation.estimator import ContactEstimator, EstimatorConfig, estimate_log
from digitact.service.estimation.keyframes import Keyframe
from digitact.service.estimation.observer import MomentumObserver, MomentumObserverConfig
from digitact.service.estimation.wrench import PadWrenchConfig
from digitact.service.logs import validate_robot_log
from digitact.service.samples import SampleBatch

BUDGET = 0.005
"""The wrench may differ from exact evaluation by this fraction of its RMS during touches."""


def sensed(clean: dict, kind: str, rate_hz: float, seed: int = 0) -> dict:
    """What a robot streaming ``kind`` (exact, noisy_v, no_v) at ``rate_hz`` makes of a clean log."""
    return SensorModel(stream_sensor(SensorConfig(), kind, rate_hz), seed=seed).apply(clean)


def exact_config() -> EstimatorConfig:
    """Drake at every sample: no keyframes, and the pad Jacobian refreshed at every sample too."""
    return EstimatorConfig(
        observer=MomentumObserverConfig(keyframe_rad=0.0), wrench=PadWrenchConfig(jacobian_refresh_rad=0.0)
    )


def run(model, log: dict, config: EstimatorConfig) -> tuple[dict, float]:
    """(estimate_log's arrays, the fraction of samples that reused a keyframe)."""
    estimator = ContactEstimator(model, config)
    stream = {k: log[k] for k in ("t", "q", "v", "tau_measured") if k in log}
    return estimate_log(estimator, validate_robot_log(stream)), estimator.keyframe_reuse


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1))))


def wrench_difference(log: dict, result: dict, reference: dict) -> tuple[float, float]:
    """(force, moment) RMS difference during touches, relative to the exact wrench's RMS there."""
    touch = np.abs(log["wrench_true"][:, 2]) > 0.5
    difference = result["wrench"][touch] - reference["wrench"][touch]
    exact = reference["wrench"][touch]
    return rms(difference[:, :3]) / rms(exact[:, :3]), rms(difference[:, 3:]) / rms(exact[:, 3:])


@pytest.fixture(scope="module")
def offset_stroke_log(model, stroke_profile) -> dict:
    return simulate_pad_stroke(offset_pose(model, [0.15, -0.2, 0.1]), stroke_profile)


@pytest.mark.parametrize(
    ("pose", "kind", "rate_hz"),
    [("home", "exact", 1000.0), ("home", "noisy_v", 500.0), ("home", "no_v", 1000.0), ("offset", "no_v", 200.0)],
    ids=["v 1kHz", "noisy v 500Hz", "no v 1kHz", "offset no v 200Hz"],
)
def test_a_stroke_on_the_held_arm_keeps_the_exact_wrench(model, stroke_log, offset_stroke_log, pose, kind, rate_hz):
    """The default bound: the momentum observer (exact v), the split estimator (noisy v, no v); the
    offset pose at 200 Hz is where the sweep found the largest difference (0.27 % in the moments)."""
    log = sensed(stroke_log if pose == "home" else offset_stroke_log, kind, rate_hz)
    reference, _ = run(model, log, exact_config())
    result, reuse = run(model, log, EstimatorConfig())
    force, moment = wrench_difference(log, result, reference)
    assert force < BUDGET and moment < BUDGET, (force, moment)
    assert reuse > (0.85 if rate_hz >= 500.0 else 0.7)  # most samples need no Drake call for the dynamics
    # The keyframes' own share, with the Jacobian refreshed as by default in both (0.1 % at 1 kHz,
    # 0.27 % at 200 Hz): the rest of the budget is the Jacobian's.
    refreshed, _ = run(model, log, EstimatorConfig(observer=MomentumObserverConfig(keyframe_rad=0.0)))
    force, moment = wrench_difference(log, result, refreshed)
    assert force < 0.6 * BUDGET and moment < 0.6 * BUDGET, (force, moment)


def test_a_bound_ten_times_wider_breaks_the_budget(model, stroke_log):
    """The error grows with the bound (~1 % per mrad): the test above could fail."""
    log = sensed(stroke_log, "noisy_v", 500.0)
    reference, _ = run(model, log, exact_config())
    wide = EstimatorConfig(observer=MomentumObserverConfig(keyframe_rad=1e-3))
    result, reuse = run(model, log, wide)
    force, _ = wrench_difference(log, result, reference)
    assert force > BUDGET
    assert reuse > 0.95


@pytest.mark.parametrize("kind", ["exact", "no_v"], ids=["v", "no v"])
@pytest.mark.parametrize("bound", [1e-4, 5e-4], ids=["default", "wide"])
def test_a_swinging_arm_is_evaluated_exactly(model, free_motion_log, kind, bound):
    """Nearly every sample of a swing is exact; where one is not (the start, at rest), τ_ext differs by
    a few mN·m at most. Even a wide bound does not reuse while the arm moves: a jittered clock puts
    samples ~0.1 ms apart, q barely moves between them, yet C(q, v) v (left out when reusing) is
    ~1 N·m there, which the stillness condition keeps out."""
    log = sensed(free_motion_log, kind, 1000.0)
    reference, _ = run(model, log, exact_config())
    result, reuse = run(model, log, EstimatorConfig(observer=MomentumObserverConfig(keyframe_rad=bound)))
    assert np.abs(result["tau_ext"] - reference["tau_ext"]).max() < 0.005
    assert reuse < 0.03


def test_encoder_noise_alone_does_not_move_the_keyframe():
    """A held arm's 2 µrad encoder noise (1 µrad resolution): the default bound reuses nearly every
    sample; a bound of 5 µrad, below the noise's spread, almost never does."""
    rng = np.random.default_rng(0)
    q = np.round((0.3 + rng.normal(0.0, 2e-6, (5000, 7))) / 1e-6) * 1e-6
    fractions = {}
    for bound in (MomentumObserverConfig.keyframe_rad, 5e-6):
        key = Keyframe(bound)
        for x in q:
            if not key.near(x):
                key.move_to(x)
        fractions[bound] = key.reuse_fraction
    assert fractions[MomentumObserverConfig.keyframe_rad] > 0.999
    assert fractions[5e-6] < 0.3


@pytest.mark.parametrize(
    ("kind", "method"),
    [("exact", "auto"), ("noisy_v", "auto"), ("no_v", "auto"), ("no_v", "momentum")],
    ids=["momentum, v", "split, noisy v", "split, no v", "momentum, no v"],
)
def test_keyframes_are_the_same_however_the_stream_is_cut(model, stroke_log, free_motion_log, kind, method):
    """Fed one sample per message or in blocks, the estimator takes the same keyframes: the same numbers."""
    config = EstimatorConfig(observer=MomentumObserverConfig(method=method))
    for clean in (stroke_log, free_motion_log):
        log = sensed(clean, kind, 500.0, seed=3)
        whole = SampleBatch(log["t"], log["q"], log.get("v"), log["tau_measured"])
        results = {}
        for cut in (1, 10, 37):
            estimator = ContactEstimator(model, config)
            parts = []
            for start in range(0, len(whole), cut):
                block = estimator.estimate(whole[start : start + cut])
                parts.append(np.c_[block.raw, block.residual])
            results[cut] = (np.vstack(parts), estimator.keyframe_reuse)
        for cut in (10, 37):
            np.testing.assert_array_equal(results[cut][0], results[1][0], err_msg=f"messages of {cut}")
            assert results[cut][1] == results[1][1]
        if clean is stroke_log:
            assert results[1][1] > 0.5  # the keyframes were really used


def test_a_zero_bound_evaluates_every_sample(model, stroke_log):
    log = sensed(stroke_log, "exact", 500.0)
    _, reuse = run(model, log, EstimatorConfig(observer=MomentumObserverConfig(keyframe_rad=0.0)))
    assert reuse == 0.0
    with pytest.raises(ValueError, match="keyframe_rad"):
        MomentumObserverConfig(keyframe_rad=-1e-4)


def _shortcut_against_one_by_one(model, whole, monkeypatch, owner, name: str, method: str) -> float:
    """Feeds ``whole`` one sample per message and in blocks of 10 and 37, counting the samples the
    shortcut ``owner.name`` takes in blocks of 10; asserts the same estimates, motion weights and keyframe
    counts bit for bit (the observer running ``method``) and returns the share of samples it took."""
    taken: list[int] = []
    original = getattr(owner, name)

    def counting(self, *args):
        taken.append(original(self, *args))
        return taken[-1]

    monkeypatch.setattr(owner, name, counting)
    results, counts, in_blocks = {}, {}, 0
    for cut in (1, 10, 37):
        estimator = ContactEstimator(model, EstimatorConfig())
        blocks = [estimator.estimate(whole[start : start + cut]) for start in range(0, len(whole), cut)]
        results[cut] = np.vstack([np.c_[b.raw, b.residual, b.motion] for b in blocks])
        counts[cut] = estimator.keyframe_counts
        assert estimator.observer.method_in_use == method
        if cut == 10:
            in_blocks = sum(taken)
    for cut in (10, 37):
        np.testing.assert_array_equal(results[cut], results[1], err_msg=f"messages of {cut}")
        assert counts[cut] == counts[1]
    return in_blocks / len(whole)


def test_held_samples_are_computed_at_once_with_update_s_numbers(model, stroke_log, monkeypatch):
    """The leading samples of a clean-v stream's block that hold near their keyframe go through
    ``MomentumObserver.hold_block`` (one pass for them, not ``update`` per sample): the same τ̂_ext,
    wrench and motion weights as one sample per message, bit for bit, and the same keyframe counts."""
    log = sensed(stroke_log, "exact", 1000.0, seed=4)
    whole = SampleBatch(log["t"], log["q"], log["v"], log["tau_measured"])
    share = _shortcut_against_one_by_one(model, whole, monkeypatch, MomentumObserver, "hold_block", "momentum")
    # Most of a stroke's samples (measured: 66 %, the stream's first noise-learning stretch included,
    # which runs the split estimator); a block of one never asks.
    assert share > 0.5


@pytest.mark.parametrize("kind", ["noisy_v", "no_v"])
def test_held_samples_of_the_split_estimator_are_computed_at_once(model, stroke_log, monkeypatch, kind):
    """The split estimator's leading samples of a block that hold still near the keyframe (β = 0) go
    through ``SplitObserver._held_split_samples``: the same τ̂_ext, wrench and motion weights as one
    sample per message, bit for bit, with the same keyframe counts; most of a stroke's samples take it
    (measured: 65 %; the first stretch learns the stream's noise)."""
    from digitact.service.estimation.split_observer import SplitObserver

    log = sensed(stroke_log, kind, 1000.0, seed=5)
    whole = SampleBatch(log["t"], log["q"], log.get("v"), log["tau_measured"])
    assert _shortcut_against_one_by_one(model, whole, monkeypatch, SplitObserver, "_held_split_samples", "split") > 0.5


@pytest.mark.parametrize("way", ["compiled", "plain", "numpy"])
@pytest.mark.parametrize("with_v", [True, False])
def test_near_prefix_is_near_row_after_row(way, with_v, monkeypatch):
    """``near_prefix`` (the rows clearly near at once, compiled) answers as ``near`` called row by row,
    also for rows within rounding of either bound, NaN and infinite rows."""
    from digitact.service.estimation import keyframes

    forms = {"plain": keyframes.clearly_near_rows.py_func, "numpy": keyframes._clearly_near_rows_numpy}
    if way in forms:
        monkeypatch.setattr(keyframes, "clearly_near_rows", forms[way])
    rng = np.random.default_rng(5)
    bound, speed = 1e-4, 0.02
    for _ in range(400):
        key = Keyframe(bound, speed)
        key.move_to(rng.normal(size=7))
        n = int(rng.integers(1, 12))
        direction = rng.normal(size=(n, 7))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        # Mostly inside, some within 1e-9 of the bound (inside or out: near itself decides), beyond it, NaN.
        radius = np.where(rng.random(n) < 0.85, rng.uniform(0, 0.9, n), rng.choice([1 - 1e-11, 1.0, 1 + 1e-11, 1.5], n))
        q = key.q + direction * (bound * radius)[:, None]
        v = rng.normal(size=(n, 7)) * 1e-3
        v[rng.random(n) < 0.05] *= speed / 1e-3 / np.linalg.norm(v[0])
        if rng.random() < 0.1:
            (q if rng.random() < 0.5 else v)[rng.integers(n), rng.integers(7)] = rng.choice([np.nan, np.inf])
        expected = 0
        while expected < n and Keyframe.near(key, q[expected], v[expected] if with_v else None):
            expected += 1
        assert key.near_prefix(q, v if with_v else None) == expected
