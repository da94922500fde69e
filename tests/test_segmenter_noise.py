"""The noise floor is learnt before any touch: after a (re)start and after a cut touch, robustly to a
finger already pressing, so noise above the floors or a level shift cannot lock the stream in cut touches."""

import itertools
import logging

import numpy as np
import pytest

from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.estimation.estimator import EstimateBlock
from digitact.service.models import NUM_JOINTS
from digitact.service.recognition.online import FZ, OnlinePipeline, touches_in_log
from digitact.service.recognition.segmentation import Segmenter, SegmenterConfig

RATE = 1000.0
CONFIG = SegmenterConfig()
WINDOW = round(CONFIG.smoothing_window_s * RATE)
"""Samples in the detection window at RATE."""
SMOOTHED = np.sqrt(WINDOW)
"""How much the detection window cuts white noise (σ of a sample / σ of the window's mean)."""


def smoothed(x: np.ndarray) -> np.ndarray:
    """What the segmenter compares with its thresholds: the mean over its detection window."""
    return np.convolve(x, np.ones(WINDOW) / WINDOW)[: x.size]


def run_segmenter(t, fz, tau2=None, config=None):
    """(segments, the segmenter, the time its first learning period ended)."""
    segmenter = Segmenter(config)
    tau2 = np.zeros_like(t) if tau2 is None else tau2
    segments, learnt_at = [], None
    for k in range(t.size):
        segment = segmenter.step(t[k], fz[k], tau2[k])
        if segment is not None:
            segments.append(segment)
        if learnt_at is None and not segmenter.learning_noise:
            learnt_at = float(t[k])
    return segments, segmenter, learnt_at


def test_noise_ten_times_the_floors_from_the_first_sample_starts_no_touch():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 20.0, 1.0 / RATE)
    sigma_fz, sigma_tau2 = 10 * CONFIG.fz_floor_n, 10 * CONFIG.tau2_floor_nm
    fz, tau2 = rng.normal(0.0, sigma_fz, t.size), rng.normal(0.0, sigma_tau2, t.size)
    segmenter = Segmenter()
    assert segmenter.learning_noise
    learnt = int(CONFIG.noise_learning_s * RATE)  # the first sample past the learning period
    for k in range(t.size):
        assert segmenter.step(t[k], fz[k], tau2[k]) is None
        assert segmenter.learning_noise == (k < learnt)
        if k == learnt:  # k·σ of the smoothed signals as they were in the period (which may be ±20 % off σ)
            seen = [smoothed(fz)[WINDOW:learnt].std(), smoothed(tau2)[WINDOW:learnt].std()]
            np.testing.assert_allclose(segmenter.thresholds(), CONFIG.k_sigma * np.array(seen), rtol=0.15)
    assert not segmenter.in_contact
    # And, learning on while idle, k·σ of the noise.
    expected = CONFIG.k_sigma * np.array([sigma_fz, sigma_tau2]) / SMOOTHED
    np.testing.assert_allclose(segmenter.thresholds(), expected, rtol=0.15)


@pytest.mark.parametrize("release_s", [2.0, 0.25], ids=["held past the learning", "lifted mid-learning"])
def test_a_press_held_when_the_stream_starts_is_not_learnt_as_noise(release_s):
    # Noise whose k·σ is above the floors, so the thresholds show what was learnt.
    rng = np.random.default_rng(2)
    noise = 0.2
    t = np.arange(0.0, 8.0, 1.0 / RATE)
    fz = rng.normal(0.0, noise, t.size)
    fz[t <= release_s] -= 2.0  # pressing from before the first sample
    fz[(t >= 4.0) & (t <= 6.0)] -= 2.0  # a normal touch later
    segments, segmenter, learnt_at = run_segmenter(t, fz)
    assert learnt_at == pytest.approx(CONFIG.noise_learning_s, abs=2 / RATE)
    expected = CONFIG.k_sigma * noise / SMOOTHED
    assert segmenter.thresholds()[0] == pytest.approx(expected, rel=0.25)  # not the press's 2 N
    # A press still on when the learning ends is a touch from then on; one lifted before is not.
    truth = ([(CONFIG.noise_learning_s, 2.0)] if release_s > CONFIG.noise_learning_s else []) + [(4.0, 6.0)]
    assert len(segments) == len(truth) and not any(s.cut for s in segments)
    tolerance = CONFIG.smoothing_window_s + 1.0 / RATE + 1e-9  # the detection window, plus one sample
    for segment, (start, end) in zip(segments, truth, strict=True):
        assert abs(segment.t_start - start) <= tolerance and abs(segment.t_end - end) <= tolerance


def test_after_a_cut_the_next_touch_waits_a_full_learning_period():
    # No baseline here: a level that stays is cut again and again, but never sooner than a period apart.
    t = np.arange(0.0, 30.0, 1.0 / RATE)
    fz = np.random.default_rng(3).normal(0.0, 0.02, t.size)
    fz[t >= 2.0] -= 3.0
    segmenter = Segmenter()
    segments = []
    for k in range(t.size):
        segment = segmenter.step(t[k], fz[k], 0.0)
        if segment is not None:
            segments.append(segment)
            assert segment.cut and segmenter.learning_noise and not segmenter.in_contact
    assert len(segments) >= 3
    for before, after in itertools.pairwise(segments):
        assert after.t_start - before.t_end >= CONFIG.noise_learning_s


class Records(logging.Handler):
    """Keeps the messages of one logger (not through the root's handlers, which a test may have changed)."""

    def __init__(self, name: str) -> None:
        super().__init__(logging.DEBUG)
        self.messages: list[tuple[int, str]] = []
        self._logger = logging.getLogger(name)

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append((record.levelno, record.getMessage()))

    def __enter__(self) -> "Records":
        self._level = self._logger.level
        self._logger.addHandler(self)
        self._logger.setLevel(logging.INFO)
        return self

    def __exit__(self, *exc) -> None:
        self._logger.removeHandler(self)
        self._logger.setLevel(self._level)

    def count(self, text: str) -> int:
        return sum(text in message for _, message in self.messages)


def raw_stream(seconds: float, *, sigma_tau: float, sigma_fz: float, seed: int):
    """t (n,) and raw (n, 13) [τ_ext | pad wrench] of a robot at rest: offsets plus white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / RATE)
    raw = np.empty((t.size, 13))
    raw[:, :NUM_JOINTS] = rng.normal(0.0, sigma_tau, (t.size, NUM_JOINTS)) + rng.uniform(-2.0, 2.0, NUM_JOINTS)
    raw[:, NUM_JOINTS:] = rng.normal(0.0, sigma_fz, (t.size, 6)) + rng.uniform(-1.0, 1.0, 6)
    return t, raw


def estimated(pipeline: OnlinePipeline, t, raw) -> EstimateBlock:
    """``raw`` (n, 13) as the estimator would hand it on (no residual), for the pipeline's own stages."""
    return EstimateBlock(t, raw, np.zeros(len(t)), pipeline.estimator)


def advanced(pipeline: OnlinePipeline, t, raw, q, *, cut: int = 0):
    """(k, touch) after each sample, the samples fed ``cut`` at a time (0: all at once) at positions q (7,)."""
    size = cut or t.size
    for start in range(0, t.size, size):
        part = slice(start, start + size)
        for k, _, touch in pipeline.advance(estimated(pipeline, t[part], raw[part]), np.tile(q, (len(t[part]), 1))):
            yield start + k, touch


def feed(pipeline: OnlinePipeline, t, raw, q, *, cut: int = 0):
    """The touches the pipeline finds, the samples fed ``cut`` at a time (0: all at once)."""
    return [touch for _, touch in advanced(pipeline, t, raw, q, cut=cut) if touch is not None]


def test_a_pipeline_on_noisy_joints_learns_their_noise_and_starts_no_touch(model, q_home):
    # The field failure: ~1.5 N·m on every joint and 3 N of Fz, from the first sample.
    sigma_tau, sigma_fz = 1.5, 3.0
    t, raw = raw_stream(20.0, sigma_tau=sigma_tau, sigma_fz=sigma_fz, seed=4)
    pipeline = OnlinePipeline(model)
    with Records("digitact.service.recognition.online") as records:
        assert feed(pipeline, t, raw, q_home) == []
    assert pipeline.cut_touches == 0 and not pipeline.segmenter.learning_noise
    k = CONFIG.k_sigma
    expected = k * np.array([sigma_fz, sigma_tau]) / SMOOTHED
    np.testing.assert_allclose(pipeline.segmenter.thresholds(), expected, rtol=0.15)
    np.testing.assert_allclose(pipeline.joint_levels(), k * sigma_tau, rtol=0.15)
    assert records.count("learning the noise floor") == 1 and records.count("noise floor learnt") == 1


def test_a_pipeline_started_under_a_held_press_learns_the_noise_not_the_press(model, q_home):
    t, raw = raw_stream(16.0, sigma_tau=0.01, sigma_fz=0.05, seed=8)
    for start, end in ((0.0, 2.0), (12.0, 14.0)):  # pressing from before the first sample; a touch later
        pressed = (t >= start) & (t <= end)
        raw[pressed, FZ] -= 2.0 + 0.2 * np.sin(2 * np.pi * 1.5 * t[pressed])
        raw[pressed, :NUM_JOINTS] += np.linspace(0.3, -0.3, NUM_JOINTS)
    pipeline = OnlinePipeline(model)
    touches, learnt = [], None
    for k, touch in advanced(pipeline, t, raw, q_home):
        touches += [touch] if touch is not None else []
        if learnt is None and t[k] > 1.5:  # learnt (0.55 s to 1.05 s), the press still on
            learnt = pipeline.segmenter.thresholds()
    # Not the 2 N press (k·σ of that would be ~12 N); its wobble within a tenth of a second is noise to anyone.
    assert learnt[0] < 1.0 and learnt[1] == CONFIG.tau2_floor_nm
    # The first baseline holds the press, so its lift-off is a level shift: one cut touch, then all is well.
    found = [(round(x.segment.t_start, 1), round(x.segment.t_end, 1), x.segment.cut) for x in touches]
    assert found == [(2.0, 2.0 + CONFIG.max_duration_s, True), (12.0, 14.0, False)]


def test_the_joint_levels_hold_through_a_touch(model, q_home):
    # Joint noise whose k·σ is well above the joints' contact thresholds; two pad touches.
    sigma_tau = 0.15
    t, raw = raw_stream(10.0, sigma_tau=sigma_tau, sigma_fz=0.05, seed=7)
    for start, end in ((2.0, 4.0), (6.0, 8.0)):
        pressed = (t >= start) & (t <= end)
        raw[pressed, FZ] -= 2.0
        raw[pressed, :NUM_JOINTS] += np.linspace(0.5, -0.5, NUM_JOINTS)
    pipeline = OnlinePipeline(model)
    touches, levels = [], {}
    for k, touch in advanced(pipeline, t, raw, q_home):
        touches += [touch] if touch is not None else []
        if k in (1990, 4050, 5990, 8050):  # just before and just after each touch
            levels[k] = pipeline.joint_levels()
    found = [(round(x.segment.t_start, 1), round(x.segment.t_end, 1), x.segment.cut) for x in touches]
    assert found == [(2.0, 4.0, False), (6.0, 8.0, False)]
    # The first idle sample after a touch is not weighted by the touch's length (its τ² as the noise).
    np.testing.assert_allclose(levels[4050], levels[1990], rtol=0.05)
    np.testing.assert_allclose(levels[8050], levels[5990], rtol=0.05)
    np.testing.assert_allclose(levels[8050], CONFIG.k_sigma * sigma_tau, rtol=0.15)


@pytest.mark.parametrize(
    "noise_after, press", [(0.05, -2.0), (2.0, -12.0)], ids=["same noise", "noise rising with the shift"]
)
@pytest.mark.parametrize("cut", [1, 37], ids=["per sample", "blocks"])
def test_a_level_shift_is_cut_once_then_relearnt(model, q_home, noise_after, press, cut):
    t, raw = raw_stream(25.0, sigma_tau=0.01, sigma_fz=0.05, seed=5)
    shifted = t >= 3.0  # a payload picked up: Fz and the joints move, and stay
    raw[shifted, FZ] += -3.0 + np.random.default_rng(6).normal(0.0, noise_after, shifted.sum())
    raw[shifted, :NUM_JOINTS] += np.linspace(0.2, 0.8, NUM_JOINTS)
    raw[(t >= 15.0) & (t <= 17.0), FZ] += press  # then a touch on the pad
    pipeline = OnlinePipeline(model)
    with Records("digitact.service.recognition.online") as records:
        touches = feed(pipeline, t, raw, q_home, cut=cut)
    cut = [touch.segment for touch in touches if touch.segment.cut]
    assert len(cut) == 1 and pipeline.cut_touches == 1
    assert cut[0].t_start == pytest.approx(3.0, abs=0.02)
    assert cut[0].duration == pytest.approx(CONFIG.max_duration_s, abs=0.01)
    after = [(round(touch.segment.t_start, 1), round(touch.segment.t_end, 1)) for touch in touches[1:]]
    assert after == [(15.0, 17.0)]  # and nothing else
    assert records.count("learning the noise floor") == 2  # once per learning period: at the start, after the cut
    assert records.count("noise floor learnt") == 2
    assert [level for level, message in records.messages if "cut" in message] == [logging.WARNING]


@pytest.mark.parametrize("noise_nm", [0.05, 0.3, 1.0])
def test_sessions_with_noisy_joint_readings_have_no_cut_touches(model, q_home, noise_nm):
    log, labels = fast_session_log(q_home, [1, 2, 3, 4], seed=3, noise_nm=noise_nm)
    touches = touches_in_log(model, log)
    assert not any(touch.segment.cut for touch in touches)  # at 1 N·m, the field's cut after cut
    if noise_nm <= 0.05:  # thresholds near the floors: every digit is segmented where it was drawn
        assert len(touches) == len(labels["label_digit"])
        np.testing.assert_allclose([x.segment.t_start for x in touches], labels["label_t_start"], atol=0.05)
        np.testing.assert_allclose([x.segment.t_end for x in touches], labels["label_t_end"], atol=0.05)


@pytest.mark.parametrize("cut", [1, 20], ids=["per sample", "blocks"])
def test_a_slow_touch_down_is_not_learnt_as_noise(model, q_home, cut):
    """A press that lingers below the start threshold before it rises (a light, slow writer at
    100 Hz): learnt as noise, it raised the thresholds under itself until the digit was never found."""
    rate = 100.0
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 12.0, 1.0 / rate)
    raw = np.zeros((t.size, 13))
    raw[:, :NUM_JOINTS] = rng.normal(0.0, 0.02, (t.size, NUM_JOINTS))
    raw[:, NUM_JOINTS:] = rng.normal(0.0, 0.05, (t.size, 6))
    # 0.25 N from 5 s (above the release level, below the start) for 0.25 s, up to 1.0 N by 5.6 s, off at 8 s.
    press = np.interp(t, [5.0, 5.05, 5.3, 5.6, 8.0, 8.05], [0.0, 0.25, 0.25, 1.0, 1.0, 0.0], left=0.0, right=0.0)
    raw[:, FZ] -= press
    pipeline = OnlinePipeline(model)
    before = None
    touches = []
    for k, touch in advanced(pipeline, t, raw, q_home, cut=cut):
        if before is None and t[k] >= 4.9:  # the thresholds at 4.9 s, before the press
            before = pipeline.segmenter.thresholds()[0]
        touches += [touch] if touch is not None else []
    assert len(touches) == 1 and not touches[0].segment.cut
    assert 5.0 <= touches[0].segment.t_start <= 5.6 and touches[0].segment.t_end == pytest.approx(8.0, abs=0.1)
    assert before < 0.5 and pipeline.segmenter.thresholds()[0] < 1.2 * before  # the press was not learnt
