"""Values to and from their protobuf messages, in pairs, for both sides of the wire.

The server encodes events and decodes requests with these; the client does the reverse with the
same tables, so a new enum value or field is added in one place. Enums the other side sent that
this side does not know raise ``InvalidArgumentError`` naming the field (the server answers
INVALID_ARGUMENT with it).
"""

import math
import time
from collections.abc import Iterable

from google.protobuf.timestamp_pb2 import Timestamp

from digitact_client.commands import Command, CommandStatus
from digitact_client.errors import InvalidArgumentError
from digitact_client.events import (
    EVENT_KINDS as EVENT_KIND_NAMES,
)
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

__all__ = [
    "COMMAND_KINDS",
    "COMMAND_STATES",
    "CONTACT_PLACES",
    "EVENT_KINDS",
    "REJECT_REASONS",
    "REPLY_MODES",
    "TOUCH_KINDS",
    "command_from_proto",
    "command_status_from_proto",
    "command_status_to_proto",
    "command_to_proto",
    "event_from_proto",
    "event_kinds_from_proto",
    "event_kinds_to_proto",
    "event_to_proto",
    "place_from_proto",
    "place_to_proto",
    "published_at_from_proto",
    "reject_reason_from_proto",
    "reject_reason_to_proto",
    "reply_mode_from_proto",
    "reply_mode_to_proto",
    "subscribed_to_proto",
    "timestamp_of",
]

REPLY_MODES = {
    # Left out (0): one estimate per sample, as asked for explicitly.
    pb.ESTIMATE_REPLY_UNSPECIFIED: "each_sample",
    pb.ESTIMATE_REPLY_EACH_SAMPLE: "each_sample",
    pb.ESTIMATE_REPLY_LAST_SAMPLE: "last_sample",
    pb.ESTIMATE_REPLY_NONE: "none",
}
REPLY_MODE_VALUES = {
    "each_sample": pb.ESTIMATE_REPLY_EACH_SAMPLE,
    "last_sample": pb.ESTIMATE_REPLY_LAST_SAMPLE,
    "none": pb.ESTIMATE_REPLY_NONE,
}
EVENT_KINDS = {
    pb.EVENT_KIND_DIGIT: "digit",
    pb.EVENT_KIND_NUMBER: "number",
    pb.EVENT_KIND_TOUCH: "touch",
    pb.EVENT_KIND_COMMAND_STATUS: "command_status",
    pb.EVENT_KIND_ROBOT: "robot",
    pb.EVENT_KIND_ESTIMATOR_RESET: "estimator_reset",
}
EVENT_KIND_VALUES = {name: value for value, name in EVENT_KINDS.items()}
TOUCH_KINDS = {
    "contact_start": pb.TOUCH_KIND_CONTACT_START,
    "contact_end": pb.TOUCH_KIND_CONTACT_END,
    "contact_place": pb.TOUCH_KIND_CONTACT_PLACE,
    "pad_tap": pb.TOUCH_KIND_PAD_TAP,
    "arm_tap": pb.TOUCH_KIND_ARM_TAP,
    "arm_double_tap": pb.TOUCH_KIND_ARM_DOUBLE_TAP,
    "arm_push": pb.TOUCH_KIND_ARM_PUSH,
}
TOUCH_KIND_NAMES = {value: key for key, value in TOUCH_KINDS.items()}
CONTACT_PLACES = {
    NO_CONTACT: pb.CONTACT_PLACE_NONE,
    UNKNOWN_CONTACT: pb.CONTACT_PLACE_UNKNOWN,
    PAD_CONTACT: pb.CONTACT_PLACE_PAD,
    **{link: pb.ContactPlace.Value(f"CONTACT_PLACE_LINK_{link}") for link in range(1, 8)},
}
"""Python link numbers (``events``: -1 none, 0 unknown, 1..7 arm links, 8 the pad) to ContactPlace."""
CONTACT_PLACE_LINKS = {value: link for link, value in CONTACT_PLACES.items()}
REJECT_REASONS = {
    None: pb.REJECT_REASON_UNSPECIFIED,
    "unsure": pb.REJECT_REASON_UNSURE,
    "not a digit": pb.REJECT_REASON_NOT_A_DIGIT,
}
REJECT_REASON_NAMES = {value: name for name, value in REJECT_REASONS.items()}
COMMAND_KINDS = {
    pb.COMMAND_KIND_MOVE_TO: "move_to",
    pb.COMMAND_KIND_STOP: "stop",
    pb.COMMAND_KIND_RESUME: "resume",
    pb.COMMAND_KIND_CANCEL: "cancel",
}
COMMAND_KIND_VALUES = {value: key for key, value in COMMAND_KINDS.items()}
COMMAND_STATES = {
    pb.COMMAND_STATE_ACCEPTED: "accepted",
    pb.COMMAND_STATE_RUNNING: "running",
    pb.COMMAND_STATE_PAUSED: "paused",
    pb.COMMAND_STATE_DONE: "done",
    pb.COMMAND_STATE_FAILED: "failed",
    pb.COMMAND_STATE_CANCELLED: "cancelled",
}
COMMAND_STATE_VALUES = {value: key for key, value in COMMAND_STATES.items()}


def _enum(table: dict, value: int, field: str) -> str:
    """The name ``table`` gives enum ``value``; InvalidArgumentError naming ``field`` otherwise (0, the
    unset value protobuf sends for a field left out, as a missing one)."""
    try:
        return table[value]
    except KeyError:
        names = ", ".join(f"{name} ({number})" for number, name in sorted(table.items()))
        if value == 0:
            raise InvalidArgumentError(field, f"required, one of {names}") from None
        raise InvalidArgumentError(field, f"unknown value {value} (one of {names})") from None


def place_to_proto(link: int) -> int:
    """The ContactPlace of Python link number ``link`` (see ``events``); ValueError for no place."""
    try:
        return CONTACT_PLACES[link]
    except KeyError:
        raise ValueError(f"link {link} is no place (-1 none, 0 unknown, 1..7 an arm link, 8 the pad)") from None


def place_from_proto(value: int, field: str = "place") -> int:
    """The Python link number of ContactPlace ``value``; InvalidArgumentError naming ``field`` for
    UNSPECIFIED or a value this client does not know."""
    try:
        return CONTACT_PLACE_LINKS[value]
    except KeyError:
        if value == pb.CONTACT_PLACE_UNSPECIFIED:
            raise InvalidArgumentError(field, "CONTACT_PLACE_UNSPECIFIED, a place is required") from None
        raise InvalidArgumentError(field, f"unknown ContactPlace value {value}") from None


def reject_reason_to_proto(reason: str | None) -> int:
    """The RejectReason of ``reason`` (None: not rejected, ``"unsure"``, ``"not a digit"``)."""
    try:
        return REJECT_REASONS[reason]
    except KeyError:
        raise ValueError(f"unknown reject reason {reason!r} (one of {sorted(map(str, REJECT_REASONS))})") from None


def reject_reason_from_proto(value: int) -> str | None:
    """The inverse of ``reject_reason_to_proto``; a value this client does not know reads as its enum
    number, so a newer server's reason is not lost."""
    return REJECT_REASON_NAMES.get(value, f"reason {value}")


def timestamp_of(seconds: float) -> Timestamp:
    """Wall-clock time ``seconds`` [s since the Unix epoch] as a Timestamp (to the nanosecond)."""
    whole = math.floor(seconds)
    return Timestamp(seconds=whole, nanos=min(round((seconds - whole) * 1e9), 999_999_999))


def published_at_from_proto(stamp: Timestamp) -> float:
    """A Timestamp as seconds since the Unix epoch."""
    return stamp.seconds + stamp.nanos * 1e-9


def reply_mode_from_proto(value: int) -> str:
    """The reply mode's name (``each_sample``, ``last_sample``, ``none``)."""
    return _enum(REPLY_MODES, value, "reply")


def reply_mode_to_proto(mode: str) -> int:
    """The enum value of reply mode ``mode``."""
    return REPLY_MODE_VALUES[mode]


def event_kinds_from_proto(values: Iterable[int]) -> list[str]:
    """The event kinds' names, each checked (the field named by its index)."""
    return [_enum(EVENT_KINDS, value, f"kinds[{i}]") for i, value in enumerate(values)]


def event_kinds_to_proto(kinds: Iterable[str]) -> list[int]:
    """The enum values of event kinds ``kinds`` (names from ``events.EVENT_KINDS``)."""
    return [EVENT_KIND_VALUES[kind] for kind in kinds]


def command_from_proto(message: pb.RobotCommand) -> Command:
    """The command a RobotCommand carries (its kind checked)."""
    return Command(
        robot_id=message.robot_id,
        command_id=message.command_id,
        kind=_enum(COMMAND_KINDS, message.kind, "kind"),
        q=tuple(message.q),
        duration_s=message.duration_s,
        label=message.label,
    )


def command_to_proto(command: Command) -> pb.RobotCommand:
    """``command`` as a RobotCommand message."""
    return pb.RobotCommand(
        robot_id=command.robot_id,
        command_id=command.command_id,
        kind=COMMAND_KIND_VALUES[command.kind],
        q=list(command.q),
        duration_s=command.duration_s,
        label=command.label,
    )


def command_status_from_proto(message: pb.CommandStatus, field: str = "command_status") -> CommandStatus:
    """The status a CommandStatus message carries (its state checked, errors naming ``field``)."""
    return CommandStatus(message.command_id, _enum(COMMAND_STATES, message.state, f"{field}.state"), message.detail)


def command_status_to_proto(status: CommandStatus) -> pb.CommandStatus:
    """``status`` as a CommandStatus message."""
    return pb.CommandStatus(
        command_id=status.command_id, state=COMMAND_STATE_VALUES[status.state], detail=status.detail
    )


def event_to_proto(event: PublishedEvent, dropped_before: int = 0, event_id: str = "") -> pb.Event:
    """``event`` as an Event message; its ``kind`` says which payload it carries. ``event_id``: its id
    in the servers' shared event log (a subscription of that backend hands it out with the event).

    The payload is read by its fields, not its class: any value with a DigitEvent's fields encodes as
    a digit (the server's recognizer makes its own)."""
    message = pb.Event(
        robot_id=event.robot_id,
        session_id=event.session_id,
        sequence=event.sequence,
        dropped_before=dropped_before,
        published_at=timestamp_of(event.published_at),
        event_id=event_id,
    )
    payload, kind = event.payload, event.kind
    if kind == "digit":
        message.digit.CopyFrom(
            pb.DigitEvent(
                digit=payload.digit,
                confidence=payload.confidence,
                probabilities=list(payload.probabilities),
                t_start=payload.t_start,
                t_end=payload.t_end,
                rejected=payload.rejected,
                reject_reason=reject_reason_to_proto(getattr(payload, "reject_reason", None)),
            )
        )
    elif kind == "number":
        message.number.CopyFrom(
            pb.NumberEvent(
                value=payload.value,
                digits=list(payload.digits),
                confidence=payload.confidence,
                t_start=payload.t_start,
                t_end=payload.t_end,
            )
        )
    elif kind == "touch":
        message.touch.CopyFrom(
            pb.TouchEvent(
                kind=TOUCH_KINDS[payload.kind],
                place=place_to_proto(payload.link),
                t_start=payload.t_start,
                t_end=payload.t_end,
            )
        )
    elif kind == "command_status":
        message.command_status.CopyFrom(command_status_to_proto(payload))
    elif kind == "robot":
        message.robot.CopyFrom(pb.RobotEvent(connected=payload.connected, reason=payload.reason))
    elif kind == "estimator_reset":
        message.estimator_reset.CopyFrom(pb.EstimatorReset(t=payload.t, reason=payload.reason, count=payload.count))
    else:
        raise TypeError(f"no message for event kind {kind!r} ({type(payload).__name__})")
    return message


def subscribed_to_proto(robot_ids: Iterable[str], kinds: Iterable[str]) -> pb.Event:
    """The first message of a SubscribeEvents stream: the subscription is live, following
    ``robot_ids`` (empty: every robot) for ``kinds`` (names from ``events.EVENT_KINDS``; empty: every
    kind, listed as such). Published now; no robot, session or sequence (it is no robot's event)."""
    kinds = list(kinds) or list(EVENT_KIND_NAMES)
    return pb.Event(
        published_at=timestamp_of(time.time()),
        subscribed=pb.Subscribed(robot_ids=list(robot_ids), kinds=event_kinds_to_proto(kinds)),
    )


def event_from_proto(message: pb.Event) -> PublishedEvent:
    """The inverse of event_to_proto; dropped_before is on the message. A ``subscribed`` message is
    no event: InvalidArgumentError (``DigiTactClient.events`` reads it before)."""
    which = message.WhichOneof("kind")
    if which == "digit":
        d = message.digit
        payload = DigitEvent(
            d.t_start,
            d.t_end,
            d.digit,
            d.confidence,
            tuple(d.probabilities),
            d.rejected,
            reject_reason_from_proto(d.reject_reason),
        )
    elif which == "number":
        n = message.number
        payload = NumberEvent(n.t_start, n.t_end, tuple(n.digits), n.confidence)
    elif which == "touch":
        t = message.touch
        payload = TouchEvent(
            t.t_start, t.t_end, TOUCH_KIND_NAMES.get(t.kind, "unknown"), place_from_proto(t.place, "touch.place")
        )
    elif which == "command_status":
        payload = command_status_from_proto(message.command_status)
    elif which == "robot":
        payload = RobotConnection(message.robot.connected, message.robot.reason)
    elif which == "estimator_reset":
        r = message.estimator_reset
        payload = EstimatorReset(r.t, r.reason, r.count)
    elif which == "subscribed":
        raise InvalidArgumentError("subscribed", "the subscription's first message is no event")
    else:
        raise InvalidArgumentError("kind", "event carries no payload")
    # The oneof's field names are the event kinds (events.EVENT_KINDS).
    return PublishedEvent(
        message.robot_id,
        message.session_id,
        message.sequence,
        which,
        payload,
        published_at_from_proto(message.published_at),
    )
