"""A message's samples run as one block (arrays through the observer and the wrench fit) and give
exactly what running them one by one gives: the same estimates and the same events, in order."""

import numpy as np
import pytest

from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.estimation.estimator import EstimatorConfig
from digitact.service.filters import first_order_run
from digitact.service.recognition.baseline import SlidingBaseline
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.online import PipelineConfig
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig
from digitact.service.recognition.segmentation import Segmenter


@pytest.fixture(scope="module")
def busy_session(model, q_home) -> dict:
    """Three digits, an arm tap or double tap or push, and a free motion, with sensor noise."""
    rng = np.random.default_rng(5)
    writer = Writer.random("block-writer", rng)
    plan = plan_session(
        writer, [(d, Variant()) for d in (3, 8, 1)], q_home, rng, config=SessionConfig(taps=2, motions=1)
    )
    log = simulate_session(plan, fast=True)
    log["tau_measured"] = log["tau_measured"] + rng.normal(0.0, 0.02, log["tau_measured"].shape)
    return log


def run(model, log, *, block: int, use_v: bool = True, jitter: bool = False, passthrough: bool = False):
    """(events, (n, 13) estimates) with the samples fed ``block`` at a time (0: one by one through step)."""
    config = RecognizerConfig(report_contacts=True)
    if passthrough:
        config.pipeline = PipelineConfig(estimator=EstimatorConfig(mode="passthrough"))
    recognizer = DigitRecognizer(model, load_default_model(), config)
    t = log["t"] + (np.random.default_rng(1).uniform(0.0, 3e-4, log["t"].size) if jitter else 0.0)
    q, v = log["q"], log["v"] if use_v else None
    tau, tau_ext = (None, log["tau_ext_true"]) if passthrough else (log["tau_measured"], None)
    events, estimates = [], []
    if block == 0:
        for k in range(t.size):
            events += recognizer.step(
                t[k], q[k], None if v is None else v[k], None if tau is None else tau[k],
                None if tau_ext is None else tau_ext[k],
            )  # fmt: skip
            estimate = recognizer.last_estimate
            estimates.append(np.r_[estimate.tau_ext, estimate.wrench, estimate.residual])
        return events, np.array(estimates)
    for start in range(0, t.size, block):
        part = slice(start, start + block)
        result, due = recognizer.step_block(
            t[part], q[part], None if v is None else v[part], None if tau is None else tau[part],
            None if tau_ext is None else tau_ext[part],
        )  # fmt: skip
        events += due
        estimates.append(np.c_[result.raw, result.residual])
    return events, np.vstack(estimates)


@pytest.mark.parametrize(
    "options",
    [{}, {"jitter": True}, {"use_v": False}, {"passthrough": True}],
    ids=["uniform", "jittered clock", "no velocities", "passthrough"],
)
def test_blocks_give_what_single_samples_give(model, busy_session, options):
    reference_events, reference = run(model, busy_session, block=0, **options)
    kinds = [getattr(event, "kind", "digit") for event in reference_events]
    assert kinds.count("digit") == 3 and "contact_start" in kinds  # the session has something to get right
    for block in (3, 10, 37):
        events, estimates = run(model, busy_session, block=block, **options)
        assert events == reference_events, f"block of {block}"
        np.testing.assert_allclose(estimates, reference, rtol=0, atol=1e-9, err_msg=f"block of {block}")


def test_a_stream_that_stops_sending_velocities_restarts_the_observer(model, q_home):
    from digitact.service.estimation.observer import MomentumObserver

    observer = MomentumObserver(model)
    zero, tau = np.zeros((5, 7)), np.tile(np.arange(7.0), (5, 1))
    t = np.arange(5) * 1e-3
    observer.step_block(t, np.tile(q_home, (5, 1)), zero, tau)
    assert np.abs(observer.step(0.006, q_home, None, tau[0])).max() == 0.0  # restarted, no stale history
    with pytest.raises(ValueError, match=r"t must increase: 0\.006 after 0\.006"):
        observer.step_block(np.array([0.006]), q_home[None], None, tau[:1])
    observer.step_block(t + 0.01, np.tile(q_home, (5, 1)), zero, tau)
    with pytest.raises(ValueError, match=r"t must increase: 0\.01[34]\d* after 0\.01[34]"):
        observer.step_block(t[-2:] + 0.01, np.tile(q_home, (2, 1)), zero[:2], tau[:2])


@pytest.mark.parametrize("n, jitter", [(10, 0.0), (200, 0.0), (10, 1e-4)], ids=["small", "long", "uneven"])
def test_first_order_run_is_the_loop(n, jitter):
    rng = np.random.default_rng(n)
    start, values = rng.normal(size=3), rng.normal(size=(n, 3))
    weights = 0.3 + jitter * rng.random(n)
    expected, y = [], start
    for k in range(n):
        y = y + weights[k] * (values[k] - y)
        expected.append(y)
    np.testing.assert_allclose(first_order_run(start, values, weights), expected, rtol=1e-12, atol=1e-12)


def test_baseline_and_segmenter_previews_commit_what_steps_would_do():
    """Random blocks, each committed up to a random point, then one sample stepped: the same
    corrected values, segments and thresholds as stepping every sample."""
    rng = np.random.default_rng(0)
    n = 6000
    t = np.cumsum(rng.uniform(0.0008, 0.0012, n))
    x = rng.normal(0.0, 0.05, (n, 13))
    x[3000:3600, 9] -= 2.0  # a press on Fz: the segmenter must start and end a touch
    stepped, blocked = SlidingBaseline(13), SlidingBaseline(13)
    seg_stepped, seg_blocked = Segmenter(), Segmenter()

    def step(baseline, segmenter, k):
        corrected = baseline.step(t[k], x[k], frozen=segmenter.in_contact)
        segment = segmenter.step(t[k], corrected[9], corrected[1]) if baseline.ready else None
        return corrected, segment

    reference = [step(stepped, seg_stepped, k) for k in range(n)]
    out, k, previewed = [], 0, 0
    while k < n:
        size = int(rng.integers(1, 25))
        preview = None if seg_blocked.in_contact else blocked.preview_unfrozen(t[k : k + size], x[k : k + size])
        idle = None
        if preview is not None:
            idle = seg_blocked.preview_idle(
                t[k : k + size], preview.corrected[:, 9], preview.corrected[:, 1], np.zeros(len(preview.t))
            )
        if idle is not None:
            m = int(rng.integers(0, idle.starts + 1))
            blocked.commit(preview, m)
            seg_blocked.commit_idle(idle, m)
            out += [(row, None) for row in preview.corrected[:m]]
            k, previewed = k + m, previewed + m
        if k < n:
            out.append(step(blocked, seg_blocked, k))
            k += 1
    assert previewed > n // 3  # the block path was really taken
    np.testing.assert_allclose([c for c, _ in out], [c for c, _ in reference], rtol=0, atol=1e-12)
    assert [s for _, s in out] == [s for _, s in reference]
    assert [s for _, s in reference if s is not None]  # the press was segmented
    assert seg_blocked.thresholds() == pytest.approx(seg_stepped.thresholds(), rel=1e-12)
