"""Digits, numbers and touch events from one robot's stream: the online chain plus a digit model.

Sample by sample, ``DigitRecognizer.feed`` runs the online chain (estimate →
baseline → segmentation); when a pad touch long enough to be a digit ends
(lift-off, after the segmenter's short hold), it is resampled to 100 samples
and classified, and a ``DigitEvent`` comes out at once. Digits that follow
each other with pauses shorter than ``number_gap_s`` also come out together
as a ``NumberEvent`` once that pause has passed. Touches on the arm become
``TouchEvent``s: a tap, a double tap (two taps within
``double_tap_window_s``), or a push (longer than ``push_min_s``); a single
tap waits out the double-tap window before it is reported.

Every contact's place settles once, ``place_settle_s`` after it began: the
isolation of its mean signal so far (the first samples of a stroke, light and
on the way down, read as an arm link). With ``report_contacts`` each contact
comes out as ``contact_start`` (place unknown), ``contact_place`` (the
settled place) and ``contact_end`` (the whole touch's place).

The paper's fixed-window mode is available too (``fixed_window_s``): the
series is the window after touch-down, its tail after lift-off dropped.
"""

import logging
import math
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field

import numpy as np

from digitact.service.estimation.estimator import ContactEstimate, EstimateBlock
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT
from digitact.service.models import RobotModel
from digitact.service.recognition.model import DigitModel, Prediction
from digitact.service.recognition.online import CHANNEL_NAMES, OnlinePipeline, PipelineConfig, Touch
from digitact.service.recognition.resampling import SEGMENT_LENGTH, resample_segment
from digitact.service.recognition.segmentation import Segment
from digitact.service.samples import SampleBatch
from digitact_client.events import UNKNOWN_CONTACT, DigitEvent, NumberEvent, TouchEvent

__all__ = ["DigitEvent", "DigitRecognizer", "NumberEvent", "RecognizerConfig", "TouchEvent", "recognize_log"]


@dataclass
class RecognizerConfig:
    """Event rules on top of the online chain."""

    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    number_gap_s: float = 1.0
    """Digits with pauses shorter than this form a number [s]."""
    double_tap_window_s: float = 0.6
    """Two arm taps starting within this are a double tap [s]."""
    push_min_s: float = 0.5
    """An arm contact longer than this is a push, not a tap [s]."""
    tap_min_s: float = 0.025
    """Arm contacts shorter than this are noise, not taps [s] (a tap lasts 50–150 ms)."""
    fixed_window_s: float | None = None
    """The paper's fixed-window mode: the series is this long from touch-down [s] (None: until lift-off)."""
    report_contacts: bool = False
    """Also report every contact's start, place and end as ``contact_start`` / ``contact_place`` /
    ``contact_end`` touch events: what a safety layer stops on, before the touch is known to be a tap,
    a push or a digit. The start goes out once the touch is confirmed (``PipelineConfig.motion_onset_s``
    after it began, at once if the arm was already moving), so that the torques of the arm starting to
    move are never reported; its place is ``UNKNOWN_CONTACT``, and ``contact_place`` follows."""
    place_settle_s: float = 0.06
    """A contact's place is decided this long after it began, on its mean signal so far (retried as
    often while the torques cannot tell; at the end at the latest) [s]. Shorter is sooner and wrong
    more often: ``tools/contact_place_accuracy.py`` measures it against the simulator's truth."""

    def __post_init__(self) -> None:
        if not self.place_settle_s > 0:
            raise ValueError(f"place_settle_s must be > 0 s, got {self.place_settle_s!r}")


Event = DigitEvent | NumberEvent | TouchEvent

logger = logging.getLogger(__name__)


class DigitRecognizer:
    """One robot's stream in, events out; offline over a log or live in the service, the same way."""

    def __init__(
        self,
        model: RobotModel,
        digit_model: DigitModel,
        config: RecognizerConfig | None = None,
        *,
        ahead_executor: Executor | None = None,
    ) -> None:
        """``ahead_executor``: where digits are classified ahead, while their touch is ending (a thread, so
        the stream's next messages are fed meanwhile: a service's); None: in the calling thread."""
        self.config = config or RecognizerConfig()
        self.pipeline = OnlinePipeline(model, self.config.pipeline)
        self.digit_model = digit_model
        self._ahead_executor = ahead_executor
        self.reset()

    def reset(self) -> None:
        """Forgets the stream."""
        self.pipeline.reset()
        self._number: list[DigitEvent] = []
        self._pending_tap: Touch | None = None
        self._contact_open = False  # a contact_start went out for the touch in progress
        self._place: int | None = None  # the touch in progress' settled place (None: not settled yet)
        self._next_place_try = 0.0  # when to try to settle it [s]
        self._last_block: EstimateBlock | None = None
        # A digit classified ahead, while its touch was ending: (its segment, the prediction or its future).
        self._ahead: tuple[Segment, Prediction | Future] | None = None
        self.classified_ahead = 0
        """Digits classified ahead since the reset (``feed``), used or not."""
        self.touching = np.zeros(0, bool)
        """(n,) after the last ``feed``: whether a touch was in progress after each sample."""
        self.last_touch_link = NO_CONTACT
        """Where the last touch that ended was (isolation.NO_CONTACT / PAD_CONTACT / an arm link)."""

    def set_motion_hint(self, moving: bool) -> None:
        """The robot says a commanded motion is running (or no longer is): the estimator treats the
        arm as moving from now, before its kinematics show it (``ContactEstimator.set_motion_hint``)."""
        self.pipeline.estimator.set_motion_hint(moving)

    def contact_links(self) -> np.ndarray:
        """(n,) where the chain says the last call's samples were touched: NO_CONTACT while no touch is in
        progress (whatever a single sample's isolation says: the raw state has no baseline), else the
        touch's place as the events say it: UNKNOWN_CONTACT until it settled, then the settled place (or
        the place of the touch that just ended)."""
        touching = self.touching
        links = np.full(len(touching), NO_CONTACT)
        if touching.any():
            links[touching] = self._touched_link()
        return links

    def _touched_link(self) -> int:
        """The place the events give the touched samples of the last call (``contact_links``)."""
        if self.pipeline.segmenter.in_contact:
            return UNKNOWN_CONTACT if self._place is None else int(self._place)
        return int(_known(self.last_touch_link))

    @property
    def settled_place(self) -> int | None:
        """The touch in progress' settled place (an arm link, PAD_CONTACT); None before it settled."""
        return self._place

    def feed(self, batch: SampleBatch) -> tuple[EstimateBlock, list[Event]]:
        """Feeds n consecutive samples (one is a batch of one): their estimates, and the events that
        became due, in order (``last_estimate`` is the last sample's)."""
        pipeline = self.pipeline
        segmenter = pipeline.segmenter
        block = pipeline.estimate(batch)
        touching = np.zeros(len(block), bool)
        events: list[Event] = []
        was_touching = segmenter.in_contact
        for start, stop, t, touch in pipeline.advance_runs(block, batch.q, self._due_in_touch):
            # A run of several samples is quiet (no touch in it): an event can only come due at its end.
            in_contact = touching[start:stop] = segmenter.in_contact
            if (
                touch is not None
                or in_contact != was_touching
                or pipeline.confirmed_now
                or self._waiting()
                or self._place_due(t)
            ):
                events += self._events(t, was_touching, touch)
            was_touching = in_contact
        if segmenter.ending:
            # The touch ends, unless the signal comes back, with the samples it has now: its digit is
            # classified ahead from here, so that the call that sees the end only publishes it. Here, in
            # the call whose samples began the ending, not in the next: with blocks of 10 that next call
            # comes up to 9 ms into the 10 ms merge gap (5 ms at the median, measured), and the end's
            # call then waited for the prediction. The same prediction either way.
            self._classify_pending()
        self._last_block = block
        self.touching = touching
        return block, events

    def _classify_pending(self) -> None:
        ahead = self._ahead
        if ahead is not None and ahead[0] == self.pipeline.segmenter.pending_segment():
            return  # already classified: the signal stayed down over several calls
        pending = self.pipeline.pending_digit_series()
        if pending is None:
            return
        segment, t, x = pending  # copies of the touch's samples: safe to read from another thread
        prediction: Prediction | Future | None = None
        if self._ahead_executor is not None:
            try:
                prediction = self._ahead_executor.submit(self._predict, segment, t, x)
            except RuntimeError:  # it has shut down (the service is stopping): classified here instead
                pass
        if prediction is None:
            prediction = self._predict(segment, t, x)
        self._ahead = (segment, prediction)
        self.classified_ahead += 1

    def last_contact_link(self) -> int:
        """``contact_links()[-1]`` without the array: the chain's word on the last call's last sample."""
        touching = self.touching
        return self._touched_link() if len(touching) and touching[-1] else NO_CONTACT

    @property
    def last_estimate(self) -> ContactEstimate | None:
        """The last sample's estimate (None before any)."""
        block = self._last_block
        return None if block is None else block.estimate(len(block) - 1)

    def _waiting(self) -> bool:
        """Whether an event may come due without a touch ending (a tap or a number waiting)."""
        return self._pending_tap is not None or bool(self._number)

    def _due_in_touch(self) -> float:
        """When the touch in progress is due here next (its place to be settled) [s]; inf if never."""
        return self._next_place_try if self._place is None else math.inf

    def _place_due(self, t: float) -> bool:
        """Whether the touch in progress' place is to be settled at ``t``."""
        return self._place is None and t >= self._next_place_try and self.pipeline.segmenter.in_contact

    def _events(self, t: float, was_touching: bool, touch: Touch | None) -> list[Event]:
        """The events due after a sample at ``t`` that ended ``touch`` (or None)."""
        events: list[Event] = []
        pipeline = self.pipeline
        report = self.config.report_contacts
        if pipeline.segmenter.in_contact and not was_touching:
            self._place = None
            self._next_place_try = pipeline.touch_start_t + self.config.place_settle_s
        if report and pipeline.confirmed_now:
            # Once confirmed (a motion onset can no longer explain it): from its start until now. Where is
            # not known yet: the first samples of a stroke, light and on the way down, read as the arm.
            events.append(TouchEvent(pipeline.touch_start_t, t, "contact_start", UNKNOWN_CONTACT))
            self._contact_open = True
        if self._place_due(t) and pipeline.touch_confirmed:
            link = pipeline.current_touch_link()
            if link == NO_CONTACT:  # the torques cannot tell yet: again one settling time later
                self._next_place_try = t + self.config.place_settle_s
            else:
                self._place = link
                if report and self._contact_open:
                    events.append(TouchEvent(pipeline.touch_start_t, t, "contact_place", link))
        if report and touch is not None:
            segment = touch.segment
            place = _known(touch.contact_link)
            if not self._contact_open:  # over before it was confirmed (a very short tap)
                events.append(TouchEvent(segment.t_start, segment.t_start, "contact_start", UNKNOWN_CONTACT))
            if self._place is None or not self._contact_open:  # over before it settled: its place now
                events.append(TouchEvent(segment.t_start, segment.t_end, "contact_place", place))
            events.append(TouchEvent(segment.t_start, segment.t_end, "contact_end", place))
            self._contact_open = False
        if touch is not None:
            self._place = None
            self.last_touch_link = touch.contact_link
            events += self._on_touch(touch)
        events += self._expire(t, touching=self.pipeline.segmenter.in_contact)
        return events

    def finish(self) -> list[Event]:
        """Events still waiting at the end of a stream (a pending tap, an open number)."""
        return self._expire(float("inf"))

    # ------------------------------------------------------------------------------------------

    def _on_touch(self, touch: Touch) -> list[Event]:
        segment = touch.segment
        if touch.is_digit:
            return [self._classify(touch)]
        if touch.contact_link == PAD_CONTACT:
            return [TouchEvent(segment.t_start, segment.t_end, "pad_tap", PAD_CONTACT)]
        if touch.contact_link == NO_CONTACT or segment.duration < self.config.tap_min_s:
            return []
        if segment.duration >= self.config.push_min_s:
            return [TouchEvent(segment.t_start, segment.t_end, "arm_push", touch.contact_link)]
        first = self._pending_tap
        if first is not None and segment.t_start - first.segment.t_start <= self.config.double_tap_window_s:
            self._pending_tap = None
            return [TouchEvent(first.segment.t_start, segment.t_end, "arm_double_tap", touch.contact_link)]
        events = self._flush_tap()
        self._pending_tap = touch
        return events

    def _predict(self, segment: Segment, t: np.ndarray, x: np.ndarray) -> Prediction:
        """The digit model's prediction for a digit touch's samples ``t`` (m,), ``x`` (m, 13)."""
        if self.config.fixed_window_s is not None:
            # The paper's mode: a fixed window from touch-down, the padded tail after lift-off dropped.
            keep = t <= min(t[0] + self.config.fixed_window_s, segment.t_end)
            t, x = t[keep], x[keep]
        series = resample_segment(t, x, SEGMENT_LENGTH)[None]
        return self.digit_model.classify(series, CHANNEL_NAMES)

    def _classify(self, touch: Touch) -> DigitEvent:
        ahead, self._ahead = self._ahead, None
        prediction = None
        if ahead is not None and ahead[0] == touch.segment:
            # Classified while the touch was ending, on these same samples (perhaps still in its thread).
            prediction = ahead[1]
            if isinstance(prediction, Future):
                try:
                    prediction = prediction.result()
                except Exception:  # a failure there must not lose the digit: classify it here instead
                    logger.exception("classifying a digit ahead failed; classifying it at its end")
                    prediction = None
        if prediction is None:
            prediction = self._predict(touch.segment, touch.t, touch.channels)
        event = DigitEvent(
            t_start=touch.segment.t_start,
            t_end=touch.segment.t_end,
            digit=int(prediction.digits[0]),
            confidence=float(prediction.confidence[0]),
            probabilities=tuple(float(p) for p in prediction.probabilities[0]),
            rejected=bool(prediction.rejected[0]),
            reject_reason=prediction.reject_reason(0),
        )
        if not event.rejected:
            self._number.append(event)
        return event

    def _flush_tap(self) -> list[Event]:
        tap, self._pending_tap = self._pending_tap, None
        if tap is None:
            return []
        return [TouchEvent(tap.segment.t_start, tap.segment.t_end, "arm_tap", tap.contact_link)]

    def _expire(self, t: float, *, touching: bool = False) -> list[Event]:
        """Events whose waiting time is over at ``t``. While a touch is in progress, it may be the
        next digit of a number (or the second tap), so nothing of that kind expires then."""
        events: list[Event] = []
        tap = self._pending_tap
        if tap is not None and not touching and t - tap.segment.t_start > self.config.double_tap_window_s:
            events += self._flush_tap()
        if self._number and not touching and t - self._number[-1].t_end > self.config.number_gap_s:
            digits, self._number = self._number, []
            if len(digits) > 1:
                events.append(
                    NumberEvent(
                        t_start=digits[0].t_start,
                        t_end=digits[-1].t_end,
                        digits=tuple(d.digit for d in digits),
                        confidence=min(d.confidence for d in digits),
                    )
                )
        return events


def _known(link: int) -> int:
    """A touch's place for its events: NO_CONTACT (the isolation could not tell) as UNKNOWN_CONTACT."""
    return UNKNOWN_CONTACT if link == NO_CONTACT else link


def recognize_log(recognizer: DigitRecognizer, log) -> dict[str, list[dict]]:
    """Every event in a RobotLog (or a ``HintedLog``), as ``{"digits": [...], "numbers": [...],
    "touches": [...]}``."""
    recognizer.reset()
    events: list[Event] = [event for batch in log.batches() for event in recognizer.feed(batch)[1]]
    events += recognizer.finish()
    return {
        "digits": [e.as_dict() for e in events if isinstance(e, DigitEvent)],
        "numbers": [e.as_dict() for e in events if isinstance(e, NumberEvent)],
        "touches": [e.as_dict() for e in events if isinstance(e, TouchEvent)],
    }
