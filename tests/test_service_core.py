"""The service core without gRPC: sample checks, event fan-out, command relay, sessions, Classify."""

from types import SimpleNamespace

import numpy as np
import pytest

from digitact.service.core.commands import Command, CommandRouter
from digitact.service.core.config import ServiceConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.core.errors import (
    AlreadyExistsError,
    InvalidArgumentError,
    NotFoundError,
    ResourceExhaustedError,
)
from digitact.service.core.fanout import EventHub
from digitact.service.core.samples import validate_samples


def sample(t=0.0, q=None, v=(), tau_measured=None, tau_ext=()):
    return SimpleNamespace(
        t=t,
        q=list(np.zeros(7) if q is None else q),
        v=list(v),
        tau_measured=list(np.zeros(7) if tau_measured is None else tau_measured),
        tau_ext=list(tau_ext),
    )


def check(samples, last_t=None, **kwargs):
    options = {"need_tau_measured": True, "need_tau_ext": False, "max_samples": 100} | kwargs
    return validate_samples(samples, last_t, **options)


BAD_SAMPLES = [
    ("empty message", [], None, "samples: empty"),
    ("q too short", [sample(q=np.zeros(6))], None, "samples[0].q: expected 7 values, got 6"),
    ("q missing", [sample(q=[])], None, "samples[0].q: required"),
    ("v in some samples only", [sample(v=np.zeros(7)), sample(t=1.0)], None, "samples[1].v: expected 7 values, got 0"),
    ("v too long", [sample(v=np.zeros(8))], None, "samples[0].v: expected 7 values, got 8"),
    (
        "tau NaN",
        [sample(tau_measured=[0, 0, float("nan"), 0, 0, 0, 0])],
        None,
        "samples[0].tau_measured[2]: not a finite",
    ),
    ("q Inf", [sample(), sample(t=0.001, q=[float("inf")] * 7)], None, "samples[1].q[0]: not a finite"),
    ("t NaN", [sample(t=float("nan"))], None, "samples[0].t: not a finite"),
    ("time backwards", [sample(t=1.0), sample(t=0.5)], None, "samples[1].t: time went backwards"),
    ("time repeated", [sample(t=1.0)], 1.0, "samples[0].t: time went backwards or stood still"),
    (
        "too many",
        [sample(t=k * 1e-3) for k in range(101)],
        None,
        "samples: 101 samples in one message, the limit is 100",
    ),
    ("tau missing", [sample(tau_measured=[])], None, "samples[0].tau_measured: required"),
]


@pytest.mark.parametrize(("name", "samples", "last_t", "message"), BAD_SAMPLES, ids=[b[0] for b in BAD_SAMPLES])
def test_bad_samples_are_refused_naming_the_field(name, samples, last_t, message):
    with pytest.raises(InvalidArgumentError) as error:
        check(samples, last_t)
    assert str(error.value).startswith(message)


def test_good_samples_pass_with_optional_fields_absent():
    checked = check([sample(t=0.0), sample(t=0.001)])
    assert checked.v is None and checked.tau_ext is None and len(checked) == 2
    with_v = check([sample(t=0.0, v=np.zeros(7)), sample(t=0.001, v=np.ones(7))])
    np.testing.assert_array_equal(with_v.v[1], np.ones(7))
    rows = list(with_v.rows())
    assert rows[1][0] == 0.001 and rows[1][4] is None
    assert check([sample(tau_measured=[], tau_ext=np.zeros(7))], need_tau_measured=False, need_tau_ext=True)


def test_a_slow_subscriber_loses_its_oldest_events_and_is_told_how_many():
    hub = EventHub(queue_size=3, max_subscribers=4)
    slow = hub.subscribe()
    only_touches = hub.subscribe(kinds=["touch"])
    for k in range(1, 8):
        hub.publish("r", "s", k, "digit", k)
    got = [slow.get(0) for _ in range(3)]
    assert [(event.sequence, dropped) for event, dropped in got] == [(5, 4), (6, 0), (7, 0)]
    assert slow.get(0) is None and len(slow) == 0
    assert only_touches.get(0) is None  # filtered out, nothing queued
    assert hub.dropped_total == 4 and slow.dropped_total == 4
    hub.publish("r", "s", 8, "digit", 8)
    assert slow.get(0)[1] == 0  # the loss was reported once


def test_subscriptions_are_limited_and_filtered_by_robot():
    hub = EventHub(queue_size=8, max_subscribers=2)
    a = hub.subscribe(robot_ids=["a"])
    hub.subscribe()
    with pytest.raises(ResourceExhaustedError):
        hub.subscribe()
    hub.publish("b", "s", 1, "digit", None)
    hub.publish("a", "s", 1, "digit", None)
    assert a.get(0)[0].robot_id == "a" and a.get(0) is None
    hub.unsubscribe(a)
    assert hub.num_subscribers == 1


def test_commands_reach_only_a_robot_that_subscribed_and_the_queue_is_bounded():
    router = CommandRouter(queue_size=2)
    with pytest.raises(NotFoundError):
        router.send(Command("arm", "c0", "stop"))
    inbox = router.open("arm")
    with pytest.raises(AlreadyExistsError):
        router.open("arm")
    router.send(Command("arm", "c1", "stop"))
    router.send(Command("arm", "c2", "resume"))
    with pytest.raises(ResourceExhaustedError):
        router.send(Command("arm", "c3", "stop"))
    assert [inbox.get(0).command_id, inbox.get(0).command_id] == ["c1", "c2"]
    router.close(inbox)
    assert inbox.get(0) is None
    router.open("arm")  # free again once closed


@pytest.fixture(scope="module")
def core(model):
    config = ServiceConfig()
    config.limits.max_robots = 2
    return DigiTactCore(config, robot_model=model)


def test_sessions_one_per_robot_and_limited(core, q_home):
    subscription = core.subscribe(robot_ids=["r1"])
    first = core.open_session("r1")
    with pytest.raises(AlreadyExistsError):
        core.open_session("r1")
    second = core.open_session("r2")
    with pytest.raises(ResourceExhaustedError):
        core.open_session("r3")
    with pytest.raises(InvalidArgumentError, match="robot_id"):
        core.open_session("no spaces allowed")
    estimates = first.feed([sample(t=k * 1e-3, q=q_home) for k in range(5)])
    assert len(estimates) == 5 and estimates[-1].t == pytest.approx(4e-3)
    with pytest.raises(InvalidArgumentError, match=r"samples\[0\].t"):
        first.feed([sample(t=0.002, q=q_home)])
    core.close_session(first, "test over")
    core.close_session(second)
    kinds = []
    while (item := subscription.get(0)) is not None:
        kinds.append((item[0].kind, item[0].payload))
    assert kinds[0][0] == "robot" and kinds[0][1].connected
    assert kinds[-1][0] == "robot" and not kinds[-1][1].connected and kinds[-1][1].reason == "test over"
    assert core.connected_robots() == []
    core.unsubscribe(subscription)


def test_classify_checks_its_input(core):
    channels = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    with pytest.raises(InvalidArgumentError, match="channels: the model needs Mz"):
        core.classify(channels[:5], np.zeros(50))
    with pytest.raises(InvalidArgumentError, match="values: 7 values do not make whole rows"):
        core.classify(channels, np.zeros(7))
    with pytest.raises(InvalidArgumentError, match="values: not all finite"):
        core.classify(channels, np.full(60, np.nan))
    with pytest.raises(InvalidArgumentError, match="t: times must be finite and strictly increasing"):
        core.classify(channels, np.zeros(60), t=[0, 1, 2, 3, 4, 5, 6, 7, 9, 8])
    result = core.classify([*channels, "extra"], np.random.default_rng(0).normal(size=70))
    assert 0 <= result.digit <= 9 and len(result.probabilities) == 10


def test_classify_says_why_it_rejects(core):
    from digitact.service.api.converters import classification_to_proto
    from digitact_client.generated import digitact_pb2 as pb

    channels = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    noise = core.classify(channels, np.random.default_rng(1).normal(scale=2.0, size=(200, 6)).ravel())
    assert noise.rejected and noise.reject_reason == "not a digit"
    assert classification_to_proto(noise).reject_reason == pb.REJECT_REASON_NOT_A_DIGIT


def test_move_commands_are_checked(core):
    inbox = core.open_command_inbox("mover")
    with pytest.raises(InvalidArgumentError, match="q: expected 7 values"):
        core.send_command(Command("mover", "m1", "move_to", (0.0,) * 6, 1.0))
    with pytest.raises(InvalidArgumentError, match="duration_s"):
        core.send_command(Command("mover", "m2", "move_to", (0.0,) * 7, 0.0))
    core.send_command(Command("mover", "m3", "move_to", (0.0,) * 7, 1.0))
    assert inbox.get(0).command_id == "m3"
    core.close_command_inbox(inbox)


def test_a_columnar_block_gives_the_same_batch_as_per_sample_messages():
    from digitact.service.core.samples import validate_block
    from digitact_client.generated import digitact_pb2 as pb

    rng = np.random.default_rng(0)
    t, q, tau = np.arange(4) * 1e-3, rng.normal(size=(4, 7)), rng.normal(size=(4, 7))
    block = pb.SampleBlock(t=t.tolist(), q=q.ravel().tolist(), tau_measured=tau.ravel().tolist())
    options = {"need_tau_measured": True, "need_tau_ext": False, "max_samples": 10}
    from_block = validate_block(block, None, **options)
    from_samples = check([sample(t=t[k], q=q[k], tau_measured=tau[k]) for k in range(4)])
    for name in ("t", "q", "tau_measured"):
        np.testing.assert_array_equal(getattr(from_block, name), getattr(from_samples, name))
    assert from_block.v is None
    with pytest.raises(InvalidArgumentError, match=r"block.t: 4 samples in one message, the limit is 3"):
        validate_block(block, None, **(options | {"max_samples": 3}))
    with pytest.raises(InvalidArgumentError, match=r"block.t\[0\]: time went backwards"):
        validate_block(block, 0.5, **options)


# --- physical ranges: what no real arm reports is refused, naming the field, the value and the range ------


@pytest.fixture(scope="module")
def ranges(model):
    from digitact.service.core.samples import PhysicalRanges

    return PhysicalRanges.from_model(model)


def _joint(j, value, base=0.0):
    vector = [base] * 7
    vector[j] = value
    return vector


OUT_OF_RANGE = [
    ("q 1e154", [sample(q=_joint(1, 1e154))], "samples[0].q[1]: 1e+154 rad is outside [-2.29, 2.29] rad (joint limit"),
    ("q past limit + margin", [sample(), sample(t=0.001, q=_joint(6, -3.3))], "samples[1].q[6]: -3.3 rad is outside"),
    ("tau 1e300", [sample(tau_measured=_joint(2, 1e300))], "samples[0].tau_measured[2]: 1e+300 N·m is outside [-528,"),
    ("v 10x limit", [sample(v=_joint(0, 15.0))], "samples[0].v[0]: 15 rad/s is outside [-4.45, 4.45] rad/s (3 × the"),
    ("t far future", [sample(t=3e10)], "samples[0].t: 3e+10 s is outside (-1e+10, 1e+10) s"),
    ("t denormal step", [sample(t=0.0), sample(t=5e-324)], "samples[1].t: a step of 4.94e-324 s after 0.0 is below"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "samples", "message"), OUT_OF_RANGE, ids=[b[0] for b in OUT_OF_RANGE])
def test_values_no_arm_reports_are_refused_with_their_range(name, samples, message, ranges):
    with pytest.raises(InvalidArgumentError) as error:
        check(samples, ranges=ranges)
    assert str(error.value).startswith(message), str(error.value)


def test_values_at_the_edge_of_the_ranges_pass(ranges):
    # Just inside: joint limit + 0.19 rad, 2.9 × the velocity and effort limits, a 1 MHz step at Unix time.
    q = ranges.q_upper - 0.01
    v = ranges.v_limit * 0.96
    tau = -ranges.tau_limit * 0.96
    t0 = 1.7e9
    batch = check(
        [sample(t=t0, q=q, v=v, tau_measured=tau), sample(t=t0 + 1e-6, q=q, v=v, tau_measured=tau)], ranges=ranges
    )
    assert len(batch) == 2


def test_a_block_out_of_range_names_its_flat_index(ranges):
    from digitact.service.core.samples import validate_block
    from digitact_client.generated import digitact_pb2 as pb

    q = np.zeros((2, 7))
    q[1, 3] = 1e154
    block = pb.SampleBlock(t=[0.0, 0.001], q=q.ravel().tolist(), tau_measured=[0.0] * 14)
    options = {"need_tau_measured": True, "need_tau_ext": False, "max_samples": 10, "ranges": ranges}
    with pytest.raises(InvalidArgumentError, match=r"^block.q\[10\]: 1e\+154 rad is outside \[-2.29, 2.29\] rad"):
        validate_block(block, None, **options)


def test_classify_refuses_values_beyond_a_channel_s_physical_range(core):
    channels = ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    values = np.zeros((50, 6))
    values[3, 2] = 3.4e38  # float32's largest: the network would answer NaN
    with pytest.raises(InvalidArgumentError, match=r"^values\[20\]: 3.4e\+38 N \(sample 3, Fz\) is outside \[-1e\+04"):
        core.classify(channels, values.ravel())
    values[3, 2], values[7, 5] = 0.0, -2e3
    with pytest.raises(InvalidArgumentError, match=r"^values\[47\]: -2000 N·m \(sample 7, Mz\)"):
        core.classify(channels, values.ravel())
    values[7, 5] = 0.0
    result = core.classify([*channels, "extra"], np.column_stack([values, np.full(50, 1e30)]).ravel())
    assert np.isfinite(result.confidence)  # a channel the model does not read is not checked


def test_a_session_refuses_an_absurd_sample_and_goes_on_with_good_ones(core, q_home):
    session = core.open_session("absurd")
    try:
        with pytest.raises(InvalidArgumentError, match=r"samples\[0\].q\[0\]: 1e\+154 rad"):
            session.feed([sample(t=0.0, q=_joint(0, 1e154, 0.0))])
        tau = -core.robot_model.plant.CalcGravityGeneralizedForces(core.robot_model.create_context())
        estimates = session.feed([sample(t=k * 1e-3, q=q_home, tau_measured=tau) for k in range(30)])
        assert len(estimates) == 30 and all(e.is_finite() for e in estimates)
    finally:
        core.close_session(session)


# --- a non-finite estimate is never sent: the estimator restarts ------------------------------------------


@pytest.mark.parametrize("field", ["tau_ext", "wrench", "residual"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_an_estimate_is_finite_only_when_every_number_is(field, bad):
    from digitact.service.estimation.estimator import ContactEstimate

    def estimate(**values):
        numbers = {"tau_ext": np.full(7, 0.5), "wrench": np.full(6, -2.0), "residual": 0.1} | values
        return ContactEstimate(1.0, **numbers, contact_point=(0.0, 0.0), contact_link=-1)

    assert estimate().is_finite()
    # Finite numbers whose sum would overflow (beyond any arm's) are finite too.
    with np.errstate(over="ignore"):
        assert estimate(tau_ext=np.full(7, 1e308), wrench=np.full(6, 1e308)).is_finite()
    value = getattr(estimate(), field)
    if isinstance(value, np.ndarray):
        value = value.copy()
        value[3] = bad
    else:
        value = bad
    assert not estimate(**{field: value}).is_finite()


def _poison_once(observer, from_row: int = 0):
    """Makes the observer's step give NaN once, at the ``from_row``-th sample from now (as a state gone
    bad would); the samples after it are its own again."""
    real = observer.update
    countdown = [from_row]

    def poisoned(*args):
        out = real(*args)
        countdown[0] -= 1
        return np.full_like(out, np.nan) if countdown[0] == -1 else out

    observer.update = poisoned


def test_a_non_finite_estimate_is_never_sent_and_the_estimator_restarts(core, q_home, caplog):
    tau = -core.robot_model.plant.CalcGravityGeneralizedForces(core.robot_model.create_context())
    session = core.open_session("poisoned")
    published = core.subscribe(["poisoned"], ["estimator_reset"])
    observer = session.recognizer.pipeline.estimator.observer
    resets = []
    real_reset = observer.reset
    observer.reset = lambda: (resets.append(1), real_reset())[1]
    t = iter(k * 1e-3 for k in range(1000))
    try:
        session.feed([sample(t=next(t), q=q_home, tau_measured=tau) for _ in range(50)])
        _poison_once(observer, from_row=3)
        with caplog.at_level("WARNING"):
            estimates = session.feed([sample(t=next(t), q=q_home, tau_measured=tau) for _ in range(10)])
        # The NaN one is left out; the six after it come from a fresh start (as if it had been a gap).
        assert len(estimates) == 9 and all(e.is_finite() for e in estimates)
        assert [round(e.t, 6) for e in estimates] == [
            0.05,
            0.051,
            0.052,
            *(round(0.054 + k * 1e-3, 6) for k in range(6)),
        ]
        assert session.estimator_resets == 1 and resets
        assert any("not finite" in r.getMessage() for r in caplog.records)
        _poison_once(observer)  # a message of one sample
        assert session.feed([sample(t=next(t), q=q_home, tau_measured=tau)]) == []
        assert session.estimator_resets == 2
        session.reply_mode = "last_sample"
        _poison_once(observer, from_row=9)
        assert session.feed([sample(t=next(t), q=q_home, tau_measured=tau) for _ in range(10)]) == []
        session.reply_mode = "each_sample"
        estimates = session.feed([sample(t=next(t), q=q_home, tau_measured=tau) for _ in range(100)])
        assert len(estimates) == 100 and all(e.is_finite() for e in estimates)  # it goes on
        assert session.estimator_resets == 3
        # Each reset is an event, with when it happened (the first non-finite sample) and why.
        resets = [item[0].payload for item in iter(lambda: published.get(0.1), None)]
        assert [(r.count, round(r.t, 6)) for r in resets] == [(1, 0.053), (2, 0.06), (3, 0.07)]
        assert all("not finite" in r.reason for r in resets)
    finally:
        core.unsubscribe(published)
        core.close_session(session)
