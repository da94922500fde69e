"""Server-only values to protobuf messages (estimates, classifications, sample blocks), plus the shared ones.

Everything both sides of the wire convert (commands, statuses, events, enum tables) lives in the
client distribution (``digitact_client.converters``) and is re-exported here for the servicer.
"""

import json
from typing import Any, Protocol

from digitact.service.core.core import Classification
from digitact.service.estimation.estimator import ContactEstimate
from digitact_client.converters import (
    COMMAND_KINDS,
    COMMAND_STATES,
    EVENT_KINDS,
    REPLY_MODES,
    TOUCH_KINDS,
    command_from_proto,
    command_status_from_proto,
    command_status_to_proto,
    command_to_proto,
    event_from_proto,
    event_kinds_from_proto,
    event_kinds_to_proto,
    event_to_proto,
    reply_mode_from_proto,
    reply_mode_to_proto,
)
from digitact_client.events import NO_CONTACT, PAD_CONTACT
from digitact_client.generated import digitact_pb2 as pb

__all__ = [
    "COMMAND_KINDS",
    "COMMAND_STATES",
    "EVENT_KINDS",
    "REPLY_MODES",
    "TOUCH_KINDS",
    "block_of",
    "classification_to_proto",
    "command_from_proto",
    "command_status_from_proto",
    "command_status_to_proto",
    "command_to_proto",
    "estimate_to_proto",
    "event_from_proto",
    "event_kinds_from_proto",
    "event_kinds_to_proto",
    "event_to_proto",
    "feed_message",
    "info_to_proto",
    "reply_mode_from_proto",
    "reply_mode_to_proto",
    "sample_count",
]


def block_of(message: pb.RobotState) -> pb.SampleBlock | None:
    """The message's columnar block, or None when it carries per-sample messages."""
    return message.block if message.HasField("block") else None


def sample_count(message: pb.RobotState) -> int:
    """How many samples the message carries, in either form."""
    return len(message.block.t) if message.HasField("block") else len(message.samples)


def estimate_to_proto(estimate: ContactEstimate) -> pb.WrenchEstimate:
    """One estimate as a WrenchEstimate: the wrench, the touch point when there is one, the contact."""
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


def classification_to_proto(result: Classification) -> pb.Classification:
    """A Classify reply."""
    return pb.Classification(
        digit=result.digit,
        confidence=result.confidence,
        probabilities=list(result.probabilities),
        rejected=result.rejected,
    )


class _Feedable(Protocol):
    def feed(self, samples, block=None) -> list[ContactEstimate]: ...


def feed_message(session: _Feedable, message: pb.RobotState) -> list[pb.WrenchEstimate]:
    """Feeds one RobotState's samples (either form) to ``session``; its replies as messages."""
    return [estimate_to_proto(e) for e in session.feed(message.samples, block=block_of(message))]


def info_to_proto(info: dict[str, Any]) -> pb.ServiceInfo:
    """``DigiTactCore.info()`` as a GetInfo reply."""
    model, robot = info["model"], info["robot_model"]
    return pb.ServiceInfo(
        version=info["version"],
        model=pb.ModelInfo(
            classes=model["classes"],
            channels=model["channels"],
            architecture=model["architecture"],
            reject_threshold=model["reject_threshold"],
            training_json=json.dumps(model["summary"], default=str),
            source=model["source"],
        ),
        robot_model=pb.RobotModelInfo(
            directives=robot["directives"], joint_names=robot["joint_names"], pad_frame=robot["pad_frame"]
        ),
        config_json=info["config_json"],
        connected_robots=info["connected_robots"],
    )
