"""The compiled loops (service/compiled.py) give the numbers of the code they stand for bit for bit.

Quiet runs (service/recognition/quiet_run.py): the chain's samples in which nothing happens, taken at
once, give the numbers and events of the sample-by-sample path on the kinds of stream a real robot
sends, and the FIFOs the loop shares with that path (the baseline's, the detection window's) keep the
samples a plain deque would. The observers' lag (filters.lag_run) is their per-sample update."""

import subprocess
import sys
from collections import deque

import numpy as np
import pytest

from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service import filters
from digitact.service.estimation.observer import smoothing_factor
from digitact.service.filters import lag_run
from digitact.service.recognition import online, quiet_run
from digitact.service.recognition.baseline import REFILL_FRACTION, BaselineConfig, SlidingBaseline
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig
from digitact.service.recognition.segmentation import Segmenter, SegmenterConfig
from digitact.service.samples import SampleBatch


@pytest.fixture(scope="module")
def busy_log(q_home) -> dict:
    """Three digits, two arm touches and a free motion, simulated (fast physics)."""
    rng = np.random.default_rng(11)
    plan = plan_session(
        Writer.random("quiet-writer", rng),
        [(d, Variant()) for d in (4, 0, 7)],
        q_home,
        rng,
        config=SessionConfig(taps=2, motions=1),
    )
    return simulate_session(plan, fast=True)


@pytest.fixture(scope="module")
def digit_model():
    return load_default_model()


def run(model, digit_model, log: dict, cut: int) -> dict:
    """Everything the recognizer gives and keeps for ``log`` fed ``cut`` samples at a time."""
    recognizer = DigitRecognizer(model, digit_model, RecognizerConfig(report_contacts=True))
    t, q, v, tau = log["t"], log["q"], log.get("v"), log["tau_measured"]
    events, estimates, touching, links = [], [], [], []
    for start in range(0, t.size, cut):
        part = slice(start, start + cut)
        block, due = recognizer.feed(SampleBatch(t[part], q[part], None if v is None else v[part], tau[part]))
        events += [event.as_dict() for event in due]
        estimates.append(np.c_[block.raw, block.residual])
        touching.append(recognizer.touching.copy())
        links.append(recognizer.contact_links())
        assert recognizer.last_contact_link() == int(links[-1][-1])  # what a last_sample reply carries
    events += [event.as_dict() for event in recognizer.finish()]
    pipeline = recognizer.pipeline
    return {
        "events": events,
        "estimates": np.vstack(estimates),
        "touching": np.concatenate(touching),
        "links": np.concatenate(links),
        "baseline": pipeline.baseline.value.copy(),
        "thresholds": pipeline.segmenter.thresholds(),
        "joint_levels": pipeline.joint_levels(),
        "quiet_share": pipeline.quiet_samples / t.size,
    }


def assert_same(a: dict, b: dict) -> None:
    assert a["events"] == b["events"]
    for name in ("estimates", "touching", "links", "baseline", "joint_levels"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a["thresholds"] == b["thresholds"]


@pytest.mark.parametrize(
    ("kind", "rate_hz", "cut"), [("exact", 1000.0, 10), ("noisy_v", 1000.0, 37), ("no_v", 500.0, 10)]
)
def test_quiet_runs_change_no_number_and_no_event(model, digit_model, busy_log, kind, rate_hz, cut, monkeypatch):
    log = SensorModel(stream_sensor(SensorConfig(), kind, rate_hz), seed=3).apply(busy_log)
    with_runs = run(model, digit_model, log, cut)
    monkeypatch.setattr(online, "QUIET_RUN_MIN", 10**9)  # every sample by the general path
    without = run(model, digit_model, log, cut)
    assert without["quiet_share"] == 0.0
    # Most samples are quiet (held still, idle or in a touch that goes on), or the test proves nothing.
    assert with_runs["quiet_share"] > 0.6
    assert sum(1 for event in with_runs["events"] if "digit" in event) == 3
    assert_same(with_runs, without)


@pytest.mark.skipif(not quiet_run.COMPILED, reason="numba is not installed: only the plain loop runs")
def test_the_compiled_loop_is_the_plain_loop(model, digit_model, busy_log, monkeypatch):
    log = SensorModel(stream_sensor(SensorConfig(), "noisy_v", 1000.0), seed=4).apply(busy_log)
    compiled = run(model, digit_model, log, 10)
    monkeypatch.setattr(quiet_run, "advance_quiet", quiet_run.advance_quiet.py_func)
    plain = run(model, digit_model, log, 10)
    assert compiled["quiet_share"] > 0.6
    assert_same(compiled, plain)


class DequeBaseline:
    """The baseline as a deque of (t, x): the reference the arrays must match."""

    def __init__(self, channels: int, config: BaselineConfig) -> None:
        self.config, self.channels = config, channels
        self.reset()

    def reset(self) -> None:
        self.pending, self.window = deque(), deque()
        self.sum, self.value, self.ready = np.zeros(self.channels), np.zeros(self.channels), False

    def restart(self) -> None:
        self.pending, self.window, self.sum = deque(), deque(), np.zeros(self.channels)

    def step(self, t: float, x: np.ndarray, frozen: bool) -> np.ndarray:
        if frozen:
            self.pending.clear()
            return x - self.value
        self.pending.append((t, x))
        while self.pending and self.pending[0][0] <= t - self.config.guard_s:
            sample = self.pending.popleft()
            self.window.append(sample)
            self.sum += sample[1]
        while self.window and self.window[0][0] < t - self.config.guard_s - self.config.window_s:
            self.sum -= self.window.popleft()[1]
        if self.window and self.window[-1][0] - self.window[0][0] >= REFILL_FRACTION * self.config.window_s:
            self.value, self.ready = self.sum / len(self.window), True
        return x - self.value


def test_the_baseline_fifo_keeps_what_a_deque_keeps_through_growth_freezes_and_restarts():
    rng = np.random.default_rng(2)
    config = BaselineConfig(window_s=0.05, guard_s=0.01)
    ours, reference = SlidingBaseline(3, config), DequeBaseline(3, config)
    # 20 kHz: the window and guard hold 1200 samples, so the arrays grow past their first 2048 rows
    # while samples pass through; frozen stretches, restarts and a reset in between.
    t = np.cumsum(rng.uniform(2e-5, 8e-5, 30000))
    frozen = (np.sin(t * 40.0) > 0.7).tolist()
    for k, (time, x) in enumerate(zip(t.tolist(), rng.normal(size=(t.size, 3)), strict=True)):
        if k in (9000, 21000):
            ours.restart()
            reference.restart()
        if k == 15000:
            ours.reset()
            reference.reset()
        np.testing.assert_array_equal(ours.step(time, x, frozen=frozen[k]), reference.step(time, x, frozen[k]))
        assert ours.ready == reference.ready
    assert len(ours._times) > 2048
    other = ours.filled_like(np.array([1.0, 2.0]))
    np.testing.assert_array_equal(other.value, [1.0, 2.0])
    np.testing.assert_array_equal(other.step(t[-1] + 1e-4, np.array([1.0, 2.0]), frozen=False), [0.0, 0.0])


def test_the_detection_window_grows_and_averages_what_it_holds():
    config = SegmenterConfig(smoothing_window_s=0.01, noise_learning_s=0.0)
    segmenter = Segmenter(config)
    rng = np.random.default_rng(3)
    t = np.arange(5000) * 5e-6  # 200 kHz: 2000 samples in the 10 ms window, past its first 256 rows
    fz = rng.normal(0.0, 0.01, t.size)
    for k in range(t.size):
        means = segmenter._smooth(float(t[k]), float(fz[k]), 0.0, 0.0)
        held = fz[(t > t[k] - config.smoothing_window_s) & (t <= t[k])]
        assert means[0] == pytest.approx(held.mean(), abs=1e-12)
    assert len(segmenter._window) > 256


@pytest.mark.parametrize("way", ["compiled", "plain", "numpy"])
def test_lag_run_is_the_per_sample_update_bit_for_bit(way):
    rng = np.random.default_rng(5)
    start, values = rng.normal(size=7), rng.normal(size=(200, 7)) * 10.0 ** rng.integers(-6, 3, (200, 1))
    steps = rng.uniform(1e-4, 1e-2, 200)
    expected, y = np.empty_like(values), start
    for k in range(len(steps)):
        y = y + smoothing_factor(500.0, float(steps[k])) * (values[k] - y)
        expected[k] = y
    out = np.empty_like(values)
    {"compiled": lag_run, "plain": lag_run.py_func, "numpy": filters._lag_run_numpy}[way](
        start, values, steps, 500.0, out
    )
    np.testing.assert_array_equal(out, expected)


def test_with_the_compiled_loops_off_numba_is_never_imported():
    code = (
        "import sys; from digitact.service.recognition import quiet_run, recognizer; "
        "print(quiet_run.COMPILED, 'numba' in sys.modules)"
    )
    env = {"DIGITACT_COMPILED": "0", "PATH": "/usr/bin:/bin"}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["False", "False"]
