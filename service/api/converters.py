"""Core values to and from their protobuf messages, in pairs (tests round-trip them)."""

from digitact.service.api.generated import digitact_pb2 as pb
from digitact.service.core.commands import Command, CommandStatus
from digitact.service.core.core import Classification
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.fanout import PublishedEvent
from digitact.service.core.session import RobotConnection
from digitact.service.estimation.estimator import ContactEstimate
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT
from digitact.service.recognition.recognizer import DigitEvent, NumberEvent, TouchEvent

__all__ = [
    "command_from_proto",
    "command_status_from_proto",
    "command_status_to_proto",
    "command_to_proto",
    "estimate_to_proto",
    "event_kinds_from_proto",
    "event_to_proto",
    "reply_mode_from_proto",
]

REPLY_MODES = {
    pb.ESTIMATE_REPLY_EACH_SAMPLE: "each_sample",
    pb.ESTIMATE_REPLY_LAST_SAMPLE: "last_sample",
    pb.ESTIMATE_REPLY_NONE: "none",
}
EVENT_KINDS = {
    pb.EVENT_KIND_DIGIT: "digit",
    pb.EVENT_KIND_NUMBER: "number",
    pb.EVENT_KIND_TOUCH: "touch",
    pb.EVENT_KIND_COMMAND_STATUS: "command_status",
    pb.EVENT_KIND_ROBOT: "robot",
}
EVENT_KIND_VALUES = {name: value for value, name in EVENT_KINDS.items()}
TOUCH_KINDS = {
    "contact_start": pb.TOUCH_KIND_CONTACT_START,
    "contact_end": pb.TOUCH_KIND_CONTACT_END,
    "pad_tap": pb.TOUCH_KIND_PAD_TAP,
    "arm_tap": pb.TOUCH_KIND_ARM_TAP,
    "arm_double_tap": pb.TOUCH_KIND_ARM_DOUBLE_TAP,
    "arm_push": pb.TOUCH_KIND_ARM_PUSH,
}
TOUCH_KIND_NAMES = {value: key for key, value in TOUCH_KINDS.items()}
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


def reply_mode_from_proto(value: int) -> str:
    return _enum(REPLY_MODES, value, "reply")


def event_kinds_from_proto(values) -> list[str]:
    return [_enum(EVENT_KINDS, value, f"kinds[{i}]") for i, value in enumerate(values)]


def event_kinds_to_proto(kinds) -> list[int]:
    return [EVENT_KIND_VALUES[kind] for kind in kinds]


def block_of(message: pb.RobotState) -> pb.SampleBlock | None:
    """The message's columnar block, or None when it carries per-sample messages."""
    return message.block if message.HasField("block") else None


def sample_count(message: pb.RobotState) -> int:
    return len(message.block.t) if message.HasField("block") else len(message.samples)


def estimate_to_proto(estimate: ContactEstimate) -> pb.WrenchEstimate:
    w = estimate.wrench
    x, y = estimate.contact_point
    link = estimate.contact_link
    message = pb.WrenchEstimate(
        t=estimate.t,
        wrench=pb.Wrench(fx=w[0], fy=w[1], fz=w[2], mx=w[3], my=w[4], mz=w[5]),
        residual=estimate.residual,
        tau_ext=estimate.tau_ext.tolist(),
    )
    if x == x:  # not NaN: the normal force is above the touch threshold
        message.has_touch_point = True
        message.touch_x, message.touch_y = x, y
    if link == NO_CONTACT:
        message.contact = pb.CONTACT_STATE_NONE
    elif link == PAD_CONTACT:
        message.contact = pb.CONTACT_STATE_PAD
    else:
        message.contact = pb.CONTACT_STATE_ARM
        message.link = link
    return message


def command_from_proto(message: pb.RobotCommand) -> Command:
    return Command(
        robot_id=message.robot_id,
        command_id=message.command_id,
        kind=_enum(COMMAND_KINDS, message.kind, "kind"),
        q=tuple(message.q),
        duration_s=message.duration_s,
        label=message.label,
    )


def command_to_proto(command: Command) -> pb.RobotCommand:
    return pb.RobotCommand(
        robot_id=command.robot_id,
        command_id=command.command_id,
        kind=COMMAND_KIND_VALUES[command.kind],
        q=list(command.q),
        duration_s=command.duration_s,
        label=command.label,
    )


def command_status_from_proto(message: pb.CommandStatus, field: str = "command_status") -> CommandStatus:
    return CommandStatus(message.command_id, _enum(COMMAND_STATES, message.state, f"{field}.state"), message.detail)


def command_status_to_proto(status: CommandStatus) -> pb.CommandStatus:
    return pb.CommandStatus(
        command_id=status.command_id, state=COMMAND_STATE_VALUES[status.state], detail=status.detail
    )


def classification_to_proto(result: Classification) -> pb.Classification:
    return pb.Classification(
        digit=result.digit,
        confidence=result.confidence,
        probabilities=list(result.probabilities),
        rejected=result.rejected,
    )


def event_to_proto(event: PublishedEvent, dropped_before: int = 0) -> pb.Event:
    message = pb.Event(
        robot_id=event.robot_id,
        session_id=event.session_id,
        sequence=event.sequence,
        dropped_before=dropped_before,
        published_at=event.published_at,
    )
    payload = event.payload
    if isinstance(payload, DigitEvent):
        message.digit.CopyFrom(
            pb.DigitEvent(
                digit=payload.digit,
                confidence=payload.confidence,
                probabilities=list(payload.probabilities),
                t_start=payload.t_start,
                t_end=payload.t_end,
                rejected=payload.rejected,
            )
        )
    elif isinstance(payload, NumberEvent):
        message.number.CopyFrom(
            pb.NumberEvent(
                value=payload.value,
                digits=list(payload.digits),
                confidence=payload.confidence,
                t_start=payload.t_start,
                t_end=payload.t_end,
            )
        )
    elif isinstance(payload, TouchEvent):
        message.touch.CopyFrom(
            pb.TouchEvent(
                kind=TOUCH_KINDS[payload.kind], link=payload.link, t_start=payload.t_start, t_end=payload.t_end
            )
        )
    elif isinstance(payload, CommandStatus):
        message.command_status.CopyFrom(command_status_to_proto(payload))
    elif isinstance(payload, RobotConnection):
        message.robot.CopyFrom(pb.RobotEvent(connected=payload.connected, reason=payload.reason))
    else:
        raise TypeError(f"no message for {type(payload).__name__}")
    return message


def event_from_proto(message: pb.Event) -> PublishedEvent:
    """The inverse of event_to_proto (for clients and tests); dropped_before is on the message."""
    which = message.WhichOneof("kind")
    if which == "digit":
        d = message.digit
        payload = DigitEvent(d.t_start, d.t_end, d.digit, d.confidence, tuple(d.probabilities), d.rejected)
    elif which == "number":
        n = message.number
        payload = NumberEvent(n.t_start, n.t_end, tuple(n.digits), n.confidence)
    elif which == "touch":
        t = message.touch
        payload = TouchEvent(t.t_start, t.t_end, TOUCH_KIND_NAMES.get(t.kind, "unknown"), t.link)
    elif which == "command_status":
        payload = command_status_from_proto(message.command_status)
    elif which == "robot":
        payload = RobotConnection(message.robot.connected, message.robot.reason)
    else:
        raise InvalidArgumentError("kind", "event carries no payload")
    # The oneof's field names are the event kinds (fanout.EVENT_KINDS).
    kind = which
    return PublishedEvent(message.robot_id, message.session_id, message.sequence, kind, payload, message.published_at)
