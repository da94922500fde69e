"""Core values ↔ protobuf messages: each pair round-trips; estimates carry what the core computed."""

import dataclasses
import json
import math

import numpy as np
import pytest

from digitact.service.api import converters
from digitact.service.estimation.estimator import ContactEstimate
from digitact.service.recognition import recognizer
from digitact_client import events
from digitact_client.commands import Command, CommandStatus
from digitact_client.errors import InvalidArgumentError
from digitact_client.events import (
    NO_CONTACT,
    PAD_CONTACT,
    UNKNOWN_CONTACT,
    DigitEvent,
    EstimatorReset,
    NumberEvent,
    PublishedEvent,
    RobotConnection,
    TouchEvent,
)
from digitact_client.generated import digitact_pb2 as pb

PAYLOADS = [
    ("digit", DigitEvent(1.0, 2.5, 7, 0.9, tuple(np.linspace(0, 0.9, 10)), False)),
    ("digit", DigitEvent(1.0, 2.5, 3, 0.99, (0.1,) * 10, True, "not a digit")),
    ("number", NumberEvent(1.0, 5.0, (4, 2), 0.8)),
    ("touch", TouchEvent(3.0, 3.1, "arm_double_tap", 4)),
    ("touch", TouchEvent(3.0, 3.0, "contact_start", UNKNOWN_CONTACT)),
    ("touch", TouchEvent(3.0, 3.05, "contact_place", PAD_CONTACT)),
    ("command_status", CommandStatus("c1", "paused", "stopped by c2")),
    ("robot", RobotConnection(False, "client went away")),
    ("estimator_reset", EstimatorReset(4.5, "the estimate is not finite", 2)),
]


@pytest.mark.parametrize(("kind", "payload"), PAYLOADS, ids=[type(p).__name__ for _, p in PAYLOADS])
def test_events_round_trip(kind, payload):
    event = PublishedEvent("arm-1", "abc", 12, kind, payload, 1.7e9 + 0.125)
    message = converters.event_to_proto(event, dropped_before=3)
    assert message.dropped_before == 3
    assert (message.published_at.seconds, message.published_at.nanos) == (1_700_000_000, 125_000_000)
    back = converters.event_from_proto(pb.Event.FromString(message.SerializeToString()))
    assert back == event


def test_every_place_has_its_own_enum_value_and_round_trips():
    """One ContactPlace per place, none of them UNSPECIFIED, each back to its link number."""
    links = [NO_CONTACT, UNKNOWN_CONTACT, *range(1, 8), PAD_CONTACT]
    values = [converters.place_to_proto(link) for link in links]
    assert len(set(values)) == len(links) and pb.CONTACT_PLACE_UNSPECIFIED not in values
    assert [converters.place_from_proto(v) for v in values] == links
    assert (
        converters.place_to_proto(4) == pb.CONTACT_PLACE_LINK_4 and converters.place_to_proto(8) == pb.CONTACT_PLACE_PAD
    )
    assert [events.place_name(link) for link in (NO_CONTACT, UNKNOWN_CONTACT, 3, PAD_CONTACT)] == [
        "none",
        "unknown",
        "link_3",
        "pad",
    ]
    with pytest.raises(ValueError, match="link 9 is no place"):
        converters.place_to_proto(9)
    with pytest.raises(InvalidArgumentError, match=r"touch\.place: CONTACT_PLACE_UNSPECIFIED"):
        converters.event_from_proto(pb.Event(touch=pb.TouchEvent(kind=pb.TOUCH_KIND_ARM_TAP)))


def test_subscribed_is_the_first_message_and_no_event():
    """subscribed_to_proto lists what the subscription gets (every kind for none asked) and carries
    no robot, session or sequence; event_from_proto refuses it as an event."""
    message = converters.subscribed_to_proto(["arm-1"], ["digit", "touch"])
    assert message.WhichOneof("kind") == "subscribed"
    assert list(message.subscribed.robot_ids) == ["arm-1"]
    assert converters.event_kinds_from_proto(message.subscribed.kinds) == ["digit", "touch"]
    assert (message.robot_id, message.session_id, message.sequence) == ("", "", 0)
    assert message.published_at.seconds > 1_700_000_000
    everything = converters.subscribed_to_proto([], [])
    assert converters.event_kinds_from_proto(everything.subscribed.kinds) == list(events.EVENT_KINDS)
    with pytest.raises(InvalidArgumentError, match="subscribed: the subscription's first message is no event"):
        converters.event_from_proto(message)


def test_samples_and_block_are_one_oneof():
    """Setting one form clears the other: a message cannot carry both; converters read either."""
    message = pb.RobotState(robot_id="a", samples=pb.SampleList(samples=[pb.RobotSample(t=0.0), pb.RobotSample(t=1.0)]))
    assert converters.sample_count(message) == 2 and converters.block_of(message) is None
    assert [s.t for s in converters.samples_of(message)] == [0.0, 1.0]
    message.block.t.extend([0.0, 1.0, 2.0])
    assert message.WhichOneof("data") == "block" and len(message.samples.samples) == 0
    assert converters.sample_count(message) == 3 and list(converters.samples_of(message)) == []
    assert converters.sample_count(pb.RobotState(robot_id="a")) == 0
    # Block senders kept field 5; the old per-sample field 2 is reserved.
    assert pb.RobotState.DESCRIPTOR.fields_by_name["block"].number == 5
    assert 2 not in pb.RobotState.DESCRIPTOR.fields_by_number


@dataclasses.dataclass(frozen=True)
class _Result:
    """A Classify result as the core will return it, with the reason of a rejection."""

    digit: int
    confidence: float
    probabilities: tuple
    rejected: bool
    reject_reason: str | None


def test_a_rejected_classification_says_why():
    unsure = converters.classification_to_proto(_Result(3, 0.4, (0.1,) * 10, True, "unsure"))
    assert unsure.rejected and unsure.reject_reason == pb.REJECT_REASON_UNSURE
    novel = converters.classification_to_proto(_Result(3, 0.99, (0.1,) * 10, True, "not a digit"))
    assert novel.reject_reason == pb.REJECT_REASON_NOT_A_DIGIT
    kept = converters.classification_to_proto(_Result(3, 0.9, (0.1,) * 10, False, None))
    assert not kept.rejected and kept.reject_reason == pb.REJECT_REASON_UNSPECIFIED


RECOGNIZER_PAYLOADS = [
    ("digit", recognizer.DigitEvent(1.0, 2.5, 3, 0.7, (0.1,) * 10, True), DigitEvent),
    ("number", recognizer.NumberEvent(1.0, 5.0, (1, 9), 0.6), NumberEvent),
    ("touch", recognizer.TouchEvent(3.0, 3.2, "arm_push", 5), TouchEvent),
]


@pytest.mark.parametrize(
    ("kind", "payload", "client_type"), RECOGNIZER_PAYLOADS, ids=[k for k, _, _ in RECOGNIZER_PAYLOADS]
)
def test_the_recognizers_events_reach_a_client_with_every_field(kind, payload, client_type):
    """The server publishes the recognizer's own event values; a client decodes them into its types,
    every field the client's type has carried across (server-side extras stay behind)."""
    message = converters.event_to_proto(PublishedEvent("arm-1", "abc", 1, kind, payload, 0.0))
    back = converters.event_from_proto(pb.Event.FromString(message.SerializeToString())).payload
    assert type(back) is client_type
    sent = payload.as_dict()
    assert back.as_dict() == {key: sent[key] for key in back.as_dict()}


@pytest.mark.parametrize("name", ["DigitEvent", "NumberEvent", "TouchEvent"])
def test_the_recognizers_event_types_have_every_field_of_the_clients(name):
    """event_to_proto reads the client type's fields off the recognizer's values: a field added to the
    client's type (and the wire) but not to the recognizer's fails here, not in a live server."""
    server = {f.name: f.type for f in dataclasses.fields(getattr(recognizer, name))}
    client = {f.name: f.type for f in dataclasses.fields(getattr(events, name))}
    assert {key: server.get(key) for key in client} == client


def test_python_link_numbers_agree_with_the_robot_model():
    from digitact.service.models import NUM_JOINTS

    assert events.PAD_CONTACT == NUM_JOINTS + 1 and events.NO_CONTACT == -1 and events.UNKNOWN_CONTACT == 0


def test_an_event_of_an_unknown_kind_is_refused():
    with pytest.raises(TypeError, match="no message for event kind 'gesture'"):
        converters.event_to_proto(PublishedEvent("arm-1", "abc", 1, "gesture", object(), 0.0))


def test_commands_round_trip_and_unknown_enums_are_refused():
    command = Command("arm-1", "c9", "move_to", (0.1,) * 7, 2.5, "fetch the lemon")
    assert converters.command_from_proto(converters.command_to_proto(command)) == command
    with pytest.raises(InvalidArgumentError, match="kind: unknown value 42"):
        converters.command_from_proto(pb.RobotCommand(robot_id="a", kind=42))
    with pytest.raises(InvalidArgumentError, match="reply: unknown value 9"):
        converters.reply_mode_from_proto(9)
    for mode in ("each_sample", "last_sample", "none"):
        assert converters.reply_mode_from_proto(converters.reply_mode_to_proto(mode)) == mode
    assert converters.reply_mode_from_proto(pb.ESTIMATE_REPLY_UNSPECIFIED) == "each_sample"  # left out
    with pytest.raises(InvalidArgumentError, match=r"kinds\[1\]: unknown value 77"):
        converters.event_kinds_from_proto([pb.EVENT_KIND_DIGIT, 77])
    assert converters.event_kinds_from_proto(converters.event_kinds_to_proto(["touch", "robot"])) == ["touch", "robot"]


@pytest.mark.parametrize(
    ("link", "place"),
    [
        (-1, pb.CONTACT_PLACE_NONE),
        (0, pb.CONTACT_PLACE_UNKNOWN),
        (8, pb.CONTACT_PLACE_PAD),
        (4, pb.CONTACT_PLACE_LINK_4),
    ],
)
def test_estimates_carry_wrench_point_and_contact(link, place):
    wrench = np.array([0.1, -0.2, -3.0, 0.01, 0.02, -0.003])
    point = (0.01, -0.02) if link == 8 else (np.nan, np.nan)
    estimate = ContactEstimate(1.25, np.arange(7.0), wrench, 0.05, contact_point=point, contact_link=link)
    message = converters.estimate_to_proto(estimate)
    w = message.wrench
    np.testing.assert_allclose([w.fx, w.fy, w.fz, w.mx, w.my, w.mz], wrench)
    assert message.place == place
    assert message.has_touch_point == (link == 8)
    if link == 8:
        assert (message.touch_x, message.touch_y) == point
    assert list(message.tau_ext) == list(range(7)) and message.t == 1.25 and message.residual == 0.05


def test_info_is_typed_messages_with_every_limit():
    """GetInfo's model training and configuration are messages: every limit of the configuration
    has its field (and no field lacks a limit), the event rules are typed, the rest a Struct."""
    from digitact.service.core.config import LimitsConfig, ServiceConfig

    config = ServiceConfig()
    summary = {"cases": 10, "train_cases": 7, "offline_test_accuracy": math.nan, "accuracy_by_set": {"v": 0.5}}
    info = {
        "version": "1.0.0",
        "model": {
            "classes": ["0", "1"],
            "channels": ["tau1"],
            "architecture": "bilstm",
            "reject_threshold": 0.6,
            "summary": summary,
            "source": "here",
        },
        "robot_model": {"directives": "d", "joint_names": ["j1"], "pad_frame": "pad"},
        "config_json": config.as_json(),
        "connected_robots": ["a"],
    }
    message = pb.ServiceInfo.FromString(converters.info_to_proto(info).SerializeToString())
    limits = {f.name for f in dataclasses.fields(LimitsConfig)}
    assert {f.name for f in pb.LimitsInfo.DESCRIPTOR.fields} == limits
    assert message.config.limits.max_robots == config.limits.max_robots
    assert message.config.recognizer.report_contacts == config.recognizer.report_contacts
    assert message.config.recognizer.place_settle_s == config.recognizer.place_settle_s > 0
    assert message.config.details["limits"]["max_robots"] == config.limits.max_robots
    training = message.model.training
    assert (training.cases, training.train_cases, dict(training.accuracy_by_set)) == (10, 7, {"v": 0.5})
    assert math.isnan(training.offline_test_accuracy) and math.isnan(training.final_loss)  # NaN: not given
    assert json.loads(json.dumps(dict(training.details.items()), default=str))["cases"] == 10
