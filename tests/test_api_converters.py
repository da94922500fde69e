"""Core values ↔ protobuf messages: each pair round-trips; estimates carry what the core computed."""

import numpy as np
import pytest

from digitact.service.api import converters
from digitact.service.api.generated import digitact_pb2 as pb
from digitact.service.core.commands import Command, CommandStatus
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.fanout import PublishedEvent
from digitact.service.core.session import RobotConnection
from digitact.service.estimation.estimator import ContactEstimate
from digitact.service.recognition.recognizer import DigitEvent, NumberEvent, TouchEvent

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


def test_commands_round_trip_and_unknown_enums_are_refused():
    command = Command("arm-1", "c9", "move_to", (0.1,) * 7, 2.5, "fetch the lemon")
    assert converters.command_from_proto(converters.command_to_proto(command)) == command
    with pytest.raises(InvalidArgumentError, match="kind: unknown value 42"):
        converters.command_from_proto(pb.RobotCommand(robot_id="a", kind=42))
    with pytest.raises(InvalidArgumentError, match="reply: unknown value 9"):
        converters.reply_mode_from_proto(9)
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
