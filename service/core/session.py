"""One robot's stream in the service: checked samples through its own recognizer, events out to the hub."""

import uuid

from digitact.service.core.commands import CommandStatus
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.fanout import EventHub
from digitact.service.core.motion_hint import CommandedMotion, MotionHintConfig
from digitact.service.core.samples import PhysicalRanges, validate_block, validate_samples
from digitact.service.estimation.estimator import ContactEstimate
from digitact.service.recognition.recognizer import DigitEvent, DigitRecognizer, NumberEvent, TouchEvent
from digitact_client.events import EstimatorReset, RobotConnection

__all__ = ["REPLY_MODES", "RobotConnection", "RobotSession"]

REPLY_MODES = ("each_sample", "last_sample", "none")


def _kind(event) -> str:
    if isinstance(event, DigitEvent):
        return "digit"
    if isinstance(event, NumberEvent):
        return "number"
    if isinstance(event, TouchEvent):
        return "touch"
    if isinstance(event, CommandStatus):
        return "command_status"
    if isinstance(event, EstimatorReset):
        return "estimator_reset"
    return "robot"


class RobotSession:
    """The state of one robot's stream: recognizer, clock, event numbering.

    Only the stream's own thread calls ``feed``; events go out through the hub
    as they become due.
    """

    def __init__(
        self,
        robot_id: str,
        recognizer: DigitRecognizer,
        hub: EventHub,
        *,
        max_samples_per_message: int,
        ranges: PhysicalRanges | None = None,
        motion_hint: MotionHintConfig | None = None,
    ) -> None:
        self.robot_id = robot_id
        self.session_id = uuid.uuid4().hex[:16]
        self.recognizer = recognizer
        self.hub = hub
        self.reply_mode = "each_sample"
        self.samples_in = 0
        self._max_samples = max_samples_per_message
        self._last_t: float | None = None
        self._sequence = 0
        self._running_commands: set[str] = set()
        # The robot's word that a commanded motion runs: from its running commands, or from a streamed
        # commanded position that changes (either one says moving: moving).
        self._commanded = CommandedMotion(motion_hint)
        self._commanded_moving = False
        self._hint = False
        passthrough = recognizer.config.pipeline.estimator.mode == "passthrough"
        self._need_tau_measured = not passthrough
        self._need_tau_ext = passthrough
        # What a real arm can report, from the model the estimator runs on: beyond, a value is refused.
        self._ranges = ranges or PhysicalRanges.from_model(recognizer.pipeline.estimator.model)
        self.publish(RobotConnection(True))

    def feed(self, raw_samples=(), *, block=None) -> list[ContactEstimate]:
        """Checks a message's samples — per-sample objects, or one columnar ``block`` — (all or nothing),
        runs them, publishes the events that came due.

        Returns the estimates the reply mode asks for. InvalidArgumentError names the bad field, a
        value a real arm cannot report included (``PhysicalRanges``).
        """
        if block is not None and len(raw_samples):
            raise InvalidArgumentError("block", "a message carries samples or a block, not both")
        options = {
            "need_tau_measured": self._need_tau_measured,
            "need_tau_ext": self._need_tau_ext,
            "max_samples": self._max_samples,
            "ranges": self._ranges,
        }
        if block is not None:
            batch = validate_block(block, self._last_t, **options)
        else:  # RobotState.samples is a SampleList: its samples are samples.samples[i]
            batch = validate_samples(raw_samples, self._last_t, field="samples.samples", **options)
        # The whole message moves if its commanded position changes anywhere in it: at most a message
        # early at a motion's start (harmless: the matched path is right on a still arm, only slower).
        commanded = self._commanded.message_moving(batch.q_commanded, batch.q)
        if commanded != self._commanded_moving:
            self._commanded_moving = commanded
            self._update_motion_hint()
        block, events = self.recognizer.feed(batch)
        # Resets first: the events after them were decided on the restarted estimator.
        for t, reason, count in self.recognizer.pipeline.take_resets():
            self.publish(EstimatorReset(t, reason, count))
        for event in events:
            self.publish(event)
        self._last_t = float(batch.t[-1])
        self.samples_in += len(batch)
        return self._replies(block)

    def _replies(self, block) -> list[ContactEstimate]:
        """The estimates the reply mode asks for, without any that is not finite (the estimator was
        reset at it, see ``estimator_resets``): a non-finite estimate is never sent. Their contact is the
        online chain's (none unless a touch is in progress, then the touch's place), not one sample's
        isolation, which has no baseline: a model a little off or a moving arm would read as contact."""
        if self.reply_mode == "each_sample":
            finite = block.finite()
            links = self.recognizer.contact_links()
            return [block.estimate(k, contact_link=int(links[k])) for k in range(len(block)) if finite[k]]
        if self.reply_mode == "last_sample":
            last = self.recognizer.last_estimate
            return [last.with_contact_link(self.recognizer.last_contact_link())] if last.is_finite() else []
        return []

    @property
    def touch_ending(self) -> bool:
        """Whether the stream's touch may be ending: its digit waits for the next samples (the replies'
        ``flush`` hint)."""
        return self.recognizer.pipeline.segmenter.ending

    @property
    def estimator_resets(self) -> int:
        """How often this stream's estimator went non-finite and was restarted."""
        return self.recognizer.pipeline.estimator_resets

    def report_command_status(self, statuses: list[CommandStatus]) -> None:
        """Publishes what the robot said of its commands, and tells the recognizer while a motion
        runs (the estimator then expects the arm's inertial torques before it sees the motion)."""
        for status in statuses:
            if status.state == "running":
                self._running_commands.add(status.command_id)
            elif status.state in ("done", "paused", "failed", "cancelled"):
                self._running_commands.discard(status.command_id)
            self.publish(status)
        self._update_motion_hint()

    def _update_motion_hint(self) -> None:
        """Tells the recognizer when the robot's word changes: moving while a command runs or the
        streamed commanded position changes. Its end starts the estimator's own hold and fade."""
        hint = bool(self._running_commands) or self._commanded_moving
        if hint != self._hint:
            self._hint = hint
            self.recognizer.set_motion_hint(hint)

    def close(self, reason: str = "") -> None:
        """Flushes what was waiting (a pending tap, an open number) and says the robot left."""
        for event in self.recognizer.finish():
            self.publish(event)
        self.publish(RobotConnection(False, reason))

    def publish(self, payload) -> None:
        self._sequence += 1
        self.hub.publish(self.robot_id, self.session_id, self._sequence, _kind(payload), payload)
