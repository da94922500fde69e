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
    from digitact.service.api.generated import digitact_pb2 as pb
    from digitact.service.core.samples import validate_block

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
