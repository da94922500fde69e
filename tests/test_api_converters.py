"""Core values ↔ protobuf messages: each pair round-trips; estimates carry what the core computed."""

import dataclasses

import numpy as np
import pytest

from digitact.service.api import converters
from digitact.service.estimation.estimator import ContactEstimate
from digitact.service.recognition import recognizer
from digitact_client import events
from digitact_client.commands import Command, CommandStatus
from digitact_client.errors import InvalidArgumentError
from digitact_client.events import DigitEvent, NumberEvent, PublishedEvent, RobotConnection, TouchEvent
from digitact_client.generated import digitact_pb2 as pb

PAYLOADS = [
    ("digit", DigitEvent(1.0, 2.5, 7, 0.9, tuple(np.linspace(0, 0.9, 10)), False)),
    ("number", NumberEvent(1.0, 5.0, (4, 2), 0.8)),
    ("touch", TouchEvent(3.0, 3.1, "arm_double_tap", 4)),
    ("touch", TouchEvent(3.0, 3.0, "contact_start", -1)),
    ("command_status", CommandStatus("c1", "paused", "stopped by c2")),
    ("robot", RobotConnection(False, "client went away")),
]


@pytest.mark.parametrize(("kind", "payload"), PAYLOADS, ids=[type(p).__name__ for _, p in PAYLOADS])
def test_events_round_trip(kind, payload):
    event = PublishedEvent("arm-1", "abc", 12, kind, payload, 1.7e9)
    message = converters.event_to_proto(event, dropped_before=3)
    assert message.dropped_before == 3
    back = converters.event_from_proto(pb.Event.FromString(message.SerializeToString()))
    assert back == event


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


def test_wire_link_numbers_agree_with_the_robot_model():
    from digitact.service.models import NUM_JOINTS

    assert events.PAD_CONTACT == NUM_JOINTS + 1 and events.NO_CONTACT == -1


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
    with pytest.raises(InvalidArgumentError, match=r"kinds\[1\]: unknown value 77"):
        converters.event_kinds_from_proto([pb.EVENT_KIND_DIGIT, 77])
    assert converters.event_kinds_from_proto(converters.event_kinds_to_proto(["touch", "robot"])) == ["touch", "robot"]


@pytest.mark.parametrize(
    ("link", "state"), [(-1, pb.CONTACT_STATE_NONE), (8, pb.CONTACT_STATE_PAD), (4, pb.CONTACT_STATE_ARM)]
)
def test_estimates_carry_wrench_point_and_contact(link, state):
    wrench = np.array([0.1, -0.2, -3.0, 0.01, 0.02, -0.003])
    point = (0.01, -0.02) if link == 8 else (np.nan, np.nan)
    estimate = ContactEstimate(1.25, np.arange(7.0), wrench, 0.05, contact_point=point, contact_link=link)
    message = converters.estimate_to_proto(estimate)
    w = message.wrench
    np.testing.assert_allclose([w.fx, w.fy, w.fz, w.mx, w.my, w.mz], wrench)
    assert message.contact == state and message.link == (4 if link == 4 else 0)
    assert message.has_touch_point == (link == 8)
    if link == 8:
        assert (message.touch_x, message.touch_y) == point
    assert list(message.tau_ext) == list(range(7)) and message.t == 1.25 and message.residual == 0.05
