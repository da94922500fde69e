"""One path through the chain: every stage takes a SampleBatch and walks its samples in order, so a
stream gives the same numbers and events however it is cut into messages; and what that path
estimates is checked against what Drake applied."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.estimation.estimator import ContactEstimator, EstimatorConfig
from digitact.service.estimation.observer import MomentumObserver
from digitact.service.filters import first_order_run
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.online import PipelineConfig
from digitact.service.recognition.recognizer import DigitEvent, DigitRecognizer, RecognizerConfig
from digitact.service.samples import SampleBatch

CUTS = (1, 10, 37, None)
"""Samples per message: one by one, the service's usual blocks, an odd size, and the whole log at once."""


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


def run(model, log, *, cut: int | None, use_v: bool = True, jitter: bool = False, passthrough: bool = False):
    """(events, (n, 14) [raw | residual] estimates) with the samples fed ``cut`` at a time (None: all)."""
    config = RecognizerConfig(report_contacts=True)
    if passthrough:
        config.pipeline = PipelineConfig(estimator=EstimatorConfig(mode="passthrough"))
    recognizer = DigitRecognizer(model, load_default_model(), config)
    t = log["t"] + (np.random.default_rng(1).uniform(0.0, 3e-4, log["t"].size) if jitter else 0.0)
    whole = SampleBatch(
        t,
        log["q"],
        log["v"] if use_v else None,
        None if passthrough else log["tau_measured"],
        log["tau_ext_true"] if passthrough else None,
    )
    size = cut or len(whole)
    events, estimates = [], []
    for start in range(0, len(whole), size):
        block, due = recognizer.feed(whole[start : start + size])
        events += due
        estimates.append(np.c_[block.raw, block.residual])
    return events, np.vstack(estimates)


@pytest.mark.parametrize(
    "options",
    [{}, {"jitter": True}, {"use_v": False}, {"passthrough": True}],
    ids=["uniform", "jittered clock", "no velocities", "passthrough"],
)
def test_how_a_stream_is_cut_into_messages_changes_nothing(model, busy_session, options):
    """Bit for bit: the stages run each sample once, in order, whatever the batch around it."""
    reference_events, reference = run(model, busy_session, cut=CUTS[0], **options)
    kinds = [getattr(event, "kind", "digit") for event in reference_events]
    assert kinds.count("digit") == 3 and "contact_start" in kinds  # the session has something to get right
    for cut in CUTS[1:]:
        events, estimates = run(model, busy_session, cut=cut, **options)
        assert events == reference_events, f"messages of {cut}"
        np.testing.assert_array_equal(estimates, reference, err_msg=f"messages of {cut}")


def test_a_digit_classified_ahead_is_the_one_classified_at_its_end(model, busy_session):
    """Fed a sample at a time, each digit is classified while its touch is ending (before the message
    that ends it); the events are those of the whole log in one batch, which never classifies ahead."""
    whole = SampleBatch(busy_session["t"], busy_session["q"], busy_session["v"], busy_session["tau_measured"])
    digits = {}
    with ThreadPoolExecutor(1) as thread:  # as the service does it: in a thread of its own
        for cut, executor in ((1, None), (1, thread), (len(whole), None)):
            recognizer = DigitRecognizer(model, load_default_model(), ahead_executor=executor)
            feeds = (recognizer.feed(whole[start : start + cut])[1] for start in range(0, len(whole), cut))
            events = [event for due in feeds for event in due]
            digits[cut, executor] = ([e for e in events if isinstance(e, DigitEvent)], recognizer.classified_ahead)
        (here, ahead), (threaded, ahead_in_thread) = digits[1, None], digits[1, thread]
    in_one_batch, none_ahead = digits[len(whole), None]
    assert len(here) == 3 and here == in_one_batch == threaded  # the same digits, probabilities and all
    assert ahead >= 3 and ahead_in_thread >= 3 and none_ahead == 0


def test_the_pad_wrench_follows_what_drake_applied(model, busy_session):
    """While the finger presses the pad, the chain's wrench (its estimate, as every stage passes it on)
    follows the force Drake's contact applied: each digit's mean |Fz| within 2 % (measured: 0.2 %),
    and the samples' normal force within 0.2 N RMS of the truth (measured: 0.04–0.09 N) once the
    observer's lag has passed."""
    events, estimates = run(model, busy_session, cut=10)
    truth = busy_session["wrench_true"]
    pressing = np.abs(truth[:, 2]) > 1.0
    starts = np.flatnonzero(np.diff(pressing.astype(int)) == 1) + 1
    ends = np.flatnonzero(np.diff(pressing.astype(int)) == -1) + 1
    assert len(starts) == len(ends) == 3  # the three digits
    fz = estimates[:, 9]
    for start, end in zip(starts, ends, strict=True):
        inside = slice(start + 50, end)  # 50 ms in: past the observer's first-order lag (K = 500 s⁻¹ et al.)
        np.testing.assert_allclose(np.abs(fz[inside]).mean(), np.abs(truth[inside, 2]).mean(), rtol=0.02)
        assert np.sqrt(np.mean((fz[inside] - truth[inside, 2]) ** 2)) < 0.2
    assert [event.digit for event in events if not hasattr(event, "kind")] == [3, 8, 1]


def test_a_stream_that_stops_sending_velocities_restarts_the_observer(model, q_home):
    observer = MomentumObserver(model)
    zero, tau = np.zeros((5, 7)), np.tile(np.arange(7.0), (5, 1))
    t = np.arange(5) * 1e-3
    q = np.tile(q_home, (5, 1))
    observer.estimate(SampleBatch(t, q, zero, tau))
    restarted, _ = observer.estimate(SampleBatch.one(0.006, q_home, None, tau[0]))
    assert np.abs(restarted).max() == 0.0  # no stale history
    with pytest.raises(ValueError, match=r"t must increase: 0\.006 after 0\.006"):
        observer.estimate(SampleBatch.one(0.006, q_home, None, tau[0]))
    observer.estimate(SampleBatch(t + 0.01, q, zero, tau))
    with pytest.raises(ValueError, match=r"t must increase: 0\.01[34]\d* after 0\.01[34]"):
        observer.estimate(SampleBatch(t[-2:] + 0.01, q[:2], zero[:2], tau[:2]))


def test_a_batch_is_sliced_into_views_and_one_sample_is_a_batch_of_one(q_home):
    t = np.arange(4) * 1e-3
    q = np.tile(q_home, (4, 1))
    batch = SampleBatch(t, q, None, np.zeros((4, 7)))
    part = batch[1:3]
    assert len(part) == 2 and part.v is None and np.shares_memory(part.q, q)
    one = SampleBatch.one(0.5, q_home, tau_measured=np.zeros(7))
    assert one.t.shape == (1,) and one.q.shape == (1, 7) and one.v is None
    with pytest.raises(TypeError, match="indexed by a slice"):
        batch[0]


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


def test_a_batch_that_stays_bad_restarts_the_observer_at_every_sample(model, q_home):
    """Finite torques whose fit overflows at every sample: each estimate is non-finite, each one restarts
    the observer and is marked, however long the batch (one level of calls, not one per bad sample)."""
    n = 2000  # past Python's recursion limit
    estimator = ContactEstimator(model)
    with np.errstate(over="ignore"):
        block = estimator.estimate(
            SampleBatch(np.arange(n) * 1e-3, np.tile(q_home, (n, 1)), None, np.full((n, 7), 1e300))
        )
    assert block.resets == list(range(n))
    assert not block.finite().any()
