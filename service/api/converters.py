"""Server-only values to protobuf messages (estimates, classifications, sample blocks), plus the shared ones.

Everything both sides of the wire convert (commands, statuses, events, enum tables) lives in the
client distribution (``digitact_client.converters``) and is re-exported here for the servicer.
"""

import json
import math
from typing import Any, Protocol

from google.protobuf.struct_pb2 import Struct

from digitact.service.core.core import Classification
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.estimation.estimator import ContactEstimate
from digitact_client.converters import (
    COMMAND_KINDS,
    COMMAND_STATES,
    CONTACT_PLACES,
    EVENT_KINDS,
    REJECT_REASONS,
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
    place_from_proto,
    place_to_proto,
    reject_reason_to_proto,
    reply_mode_from_proto,
    reply_mode_to_proto,
    subscribed_to_proto,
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
    "place_from_proto",
    "place_to_proto",
    "reply_mode_from_proto",
    "reply_mode_to_proto",
    "sample_count",
    "samples_of",
    "subscribed_to_proto",
]


def block_of(message: pb.RobotState) -> pb.SampleBlock | None:
    """The message's columnar block, or None when it carries per-sample messages (or no samples)."""
    return message.block if message.WhichOneof("data") == "block" else None


def samples_of(message: pb.RobotState):
    """The message's per-sample RobotSample list (empty when it carries a block, or no samples)."""
    return message.samples.samples if message.WhichOneof("data") == "samples" else ()


def sample_count(message: pb.RobotState) -> int:
    """How many samples the message carries, in either form (0 when ``data`` is unset)."""
    which = message.WhichOneof("data")
    if which == "block":
        return len(message.block.t)
    return len(message.samples.samples) if which == "samples" else 0


def estimate_to_proto(estimate: ContactEstimate) -> pb.WrenchEstimate:
    """One estimate as a WrenchEstimate: the wrench, the touch point when there is one, the contact."""
    w = estimate.wrench
    x, y = estimate.contact_point
    message = pb.WrenchEstimate(
        t=estimate.t,
        wrench=pb.Wrench(fx=w[0], fy=w[1], fz=w[2], mx=w[3], my=w[4], mz=w[5]),
        residual=estimate.residual,
        tau_ext=estimate.tau_ext.tolist(),
        place=place_to_proto(estimate.contact_link),
    )
    if x == x:  # not NaN: the normal force is above the touch threshold
        message.has_touch_point = True
        message.touch_x, message.touch_y = x, y
    return message


def classification_to_proto(result: Classification) -> pb.Classification:
    """A Classify reply. The reason of a rejection is the result's ``reject_reason`` (``"unsure"``,
    ``"not a digit"``) when it has one; a rejected result without one reads UNSPECIFIED."""
    return pb.Classification(
        digit=result.digit,
        confidence=result.confidence,
        probabilities=list(result.probabilities),
        rejected=result.rejected,
        reject_reason=reject_reason_to_proto(result.reject_reason if result.rejected else None),
    )


class _Feedable(Protocol):
    touch_ending: bool

    def feed(self, samples, block=None) -> list[ContactEstimate]: ...


def feed_message(session: _Feedable, message: pb.RobotState) -> list[pb.WrenchEstimate]:
    """Feeds one RobotState's samples (either form of its ``data``) to ``session``; its replies as messages.
    InvalidArgumentError when ``data`` is unset (a message with only command_status is not fed)."""
    if message.WhichOneof("data") is None:
        raise InvalidArgumentError("data", "unset: a message carries samples or a block (or only command_status)")
    replies = [estimate_to_proto(e) for e in session.feed(samples_of(message), block=block_of(message))]
    if replies and session.touch_ending:
        replies[-1].flush = True
    return replies


def _struct(value: dict) -> Struct:
    """A JSON-like dict as a Struct (values that JSON cannot hold, NaN or a path, as text)."""
    struct = Struct()
    struct.update(json.loads(json.dumps(value, default=str, allow_nan=True), parse_constant=str))
    return struct


def _count(summary: dict, key: str) -> int:
    value = summary.get(key, 0)
    return int(value) if isinstance(value, int | float) and math.isfinite(value) else 0


def _number(summary: dict, key: str) -> float:
    value = summary.get(key, math.nan)
    return float(value) if isinstance(value, int | float) else math.nan


def training_to_proto(summary: dict) -> pb.TrainingSummary:
    """A model's training summary (``DigitModel.summary``) as a TrainingSummary: the scores typed,
    everything as ``details``. A key the summary lacks (an older model file) reads 0 or NaN."""
    by_set = summary.get("accuracy_by_set") or {}
    return pb.TrainingSummary(
        cases=_count(summary, "cases"),
        train_cases=_count(summary, "train_cases"),
        augmented_train_cases=_count(summary, "augmented_train_cases"),
        test_cases=_count(summary, "test_cases"),
        train_accuracy=_number(summary, "train_accuracy"),
        offline_test_accuracy=_number(summary, "offline_test_accuracy"),
        final_loss=_number(summary, "final_loss"),
        training_seconds=_number(summary, "training_seconds"),
        accuracy_by_set={str(name): float(value) for name, value in by_set.items()},
        details=_struct(summary),
    )


def config_to_proto(config: dict) -> pb.ConfigInfo:
    """The service configuration (``ServiceConfig`` as a dict) as a ConfigInfo."""
    limits, recognizer = config["limits"], config["recognizer"]
    return pb.ConfigInfo(
        limits=pb.LimitsInfo(**{field.name: int(limits[field.name]) for field in pb.LimitsInfo.DESCRIPTOR.fields}),
        recognizer=pb.RecognizerInfo(
            number_gap_s=recognizer["number_gap_s"],
            double_tap_window_s=recognizer["double_tap_window_s"],
            push_min_s=recognizer["push_min_s"],
            tap_min_s=recognizer["tap_min_s"],
            report_contacts=recognizer["report_contacts"],
            place_settle_s=recognizer.get("place_settle_s", 0.0),
            fixed_window_s=recognizer["fixed_window_s"] or 0.0,
        ),
        details=_struct(config),
    )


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
            training=training_to_proto(model["summary"]),
            source=model["source"],
        ),
        robot_model=pb.RobotModelInfo(
            directives=robot["directives"], joint_names=robot["joint_names"], pad_frame=robot["pad_frame"]
        ),
        config=config_to_proto(json.loads(info["config_json"])),
        connected_robots=info["connected_robots"],
    )
