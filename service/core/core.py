"""The service without its transport: models, robot sessions by id, event hub, command relay, Classify.

``DigiTactCore`` is what the gRPC servicer calls; tests and other transports can call it directly.
"""

import re
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch

from digitact import __version__
from digitact.service import compiled
from digitact.service.core.commands import Command, CommandInbox, CommandRouter
from digitact.service.core.config import EVENT_BACKENDS, EventsConfig, LimitsConfig, ServiceConfig
from digitact.service.core.errors import AlreadyExistsError, InvalidArgumentError, ResourceExhaustedError
from digitact.service.core.fanout import EventHub, Subscription
from digitact.service.core.motion_hint import CommandedMotion
from digitact.service.core.redis_events import RedisEventHub, parse_event_id
from digitact.service.core.samples import PhysicalRanges, check_channels
from digitact.service.core.session import REPLY_MODES, RobotSession
from digitact.service.models import JOINT_NAMES, PAD_SURFACE_FRAME, RobotModel
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel
from digitact.service.recognition.online import CHANNEL_NAMES
from digitact.service.recognition.recognizer import DigitRecognizer
from digitact.service.recognition.resampling import SEGMENT_LENGTH, resample_segment

__all__ = ["Classification", "DigiTactCore"]

ROBOT_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}$")


@dataclass(frozen=True)
class Classification:
    digit: int
    confidence: float
    probabilities: tuple[float, ...]
    rejected: bool
    reject_reason: str | None = None
    """Why it is rejected ("not a digit" before "unsure"), None if it is not."""


def _event_hub(config: EventsConfig, limits: LimitsConfig):
    """The hub of the configured backend (``events.backend``); ValueError naming the field otherwise."""
    if config.backend == "embedded":
        return EventHub(queue_size=limits.event_queue_size, max_subscribers=limits.max_subscribers)
    if config.backend == "redis":
        return RedisEventHub(config, queue_size=limits.event_queue_size, max_subscribers=limits.max_subscribers)
    raise ValueError(f"events.backend: {config.backend!r} is none of {', '.join(EVENT_BACKENDS)}")


def check_robot_id(robot_id: str, field: str = "robot_id") -> str:
    """The id if it is usable (1–64 of letters, digits, ``_.:-``); InvalidArgumentError otherwise."""
    if not robot_id:
        raise InvalidArgumentError(field, "required (name the robot)")
    if not ROBOT_ID_PATTERN.match(robot_id):
        raise InvalidArgumentError(field, f"{robot_id[:80]!r} is not 1-64 letters, digits or _.:- (first not _.:-)")
    return robot_id


class DigiTactCore:
    """Owns the robot model and digit model, the sessions by robot id, the hub and the command router."""

    def __init__(
        self,
        config: ServiceConfig | None = None,
        *,
        robot_model: RobotModel | None = None,
        digit_model: DigitModel | None = None,
    ) -> None:
        self.config = config or ServiceConfig()
        if self.config.classifier_threads > 0:
            torch.set_num_threads(self.config.classifier_threads)
        self.model_source = self.config.model_dir or str(default_model_dir())
        self.digit_model = digit_model or DigitModel.load(self.model_source)
        self.robot_model = robot_model or RobotModel(self.config.robot_model)
        self.ranges = PhysicalRanges.from_model(self.robot_model)
        CommandedMotion(self.config.motion_hint)  # a bad commanded_step_rad is refused here, not at a robot's start
        self.warm_up()
        compiled.warm_up()  # once per process: the chain's and the edge's loops, before any robot streams
        # Digits are classified ahead in a thread of their own, so a robot's next messages (one sample
        # a millisecond after the flush hint) are fed meanwhile rather than queued behind 2–4 ms of it.
        self._ahead_pool = ThreadPoolExecutor(1, thread_name_prefix="digitact-ahead", initializer=self.warm_up)
        # Its thread (and its warm-up) start now: a pool makes its thread at the first submit, which
        # would put the warm-up's ~10 ms on the first robot's first digit.
        self._ahead_pool.submit(lambda: None)
        limits = self.config.limits
        self.hub = _event_hub(self.config.events, limits)
        self.commands = CommandRouter(
            queue_size=limits.command_queue_size, max_inboxes=limits.max_command_subscriptions
        )
        self._sessions: dict[str, RobotSession] = {}
        self._lock = threading.Lock()

    def warm_up(self) -> None:
        """One inference in the calling thread. A thread's first is several times slower than the rest
        (allocations, kernel choice: 10 against 1.5 ms, measured): a server pays it in each thread that
        will classify, not on a robot's first digit."""
        self.digit_model.predict(np.zeros((1, SEGMENT_LENGTH, len(CHANNEL_NAMES)), np.float32))

    # --- robot streams -----------------------------------------------------------------------

    def open_session(self, robot_id: str, reply_mode: str = "each_sample", *, factory=None) -> RobotSession:
        """A new session for ``robot_id``; AlreadyExistsError while that robot streams elsewhere.

        ``factory(robot_id, reply_mode)``, when given, makes the session instead (one that runs in a
        session worker process); the id bookkeeping and limits are the same.
        """
        check_robot_id(robot_id)
        if reply_mode not in REPLY_MODES:
            raise InvalidArgumentError("reply", f"unknown mode {reply_mode!r}")
        with self._lock:
            if robot_id in self._sessions:
                raise AlreadyExistsError(f"robot_id: {robot_id!r} is already streaming (one stream per robot)")
            if len(self._sessions) >= self.config.limits.max_robots:
                raise ResourceExhaustedError(
                    f"max_robots: {len(self._sessions)} robots are streaming, the limit of this server"
                )
            # Reserve the id before the (slower) recognizer is built, so a racing duplicate is refused.
            self._sessions[robot_id] = None  # type: ignore[assignment]
        try:
            session = factory(robot_id, reply_mode) if factory else self.new_local_session(robot_id)
        except BaseException:
            with self._lock:
                del self._sessions[robot_id]
            raise
        session.reply_mode = reply_mode
        with self._lock:
            self._sessions[robot_id] = session
        return session

    def new_local_session(self, robot_id: str) -> RobotSession:
        """A session in this process (no id bookkeeping: ``open_session`` does that)."""
        recognizer = DigitRecognizer(
            self.robot_model, self.digit_model, self.config.recognizer, ahead_executor=self._ahead_pool
        )
        return RobotSession(
            robot_id,
            recognizer,
            self.hub,
            max_samples_per_message=self.config.limits.max_samples_per_message,
            motion_hint=self.config.motion_hint,
        )

    def close_session(self, session: RobotSession, reason: str = "") -> None:
        """Ends a session (its pending events flushed); the robot id is free again."""
        try:
            session.close(reason)
        finally:
            with self._lock:
                if self._sessions.get(session.robot_id) is session:
                    del self._sessions[session.robot_id]

    def connected_robots(self) -> list[str]:
        with self._lock:
            return sorted(robot for robot, session in self._sessions.items() if session is not None)

    # --- events and commands -------------------------------------------------------------------

    def subscribe(self, robot_ids=(), kinds=(), resume_after: str = "") -> Subscription:
        """A subscription; ``resume_after`` (an event id) resumes after it where the backend keeps a log
        (redis); the embedded hub keeps none and starts from now. InvalidArgumentError names a bad field."""
        for i, robot_id in enumerate(robot_ids):
            check_robot_id(robot_id, f"robot_ids[{i}]")
        if resume_after:
            parse_event_id(resume_after)
        if isinstance(self.hub, EventHub):
            return self.hub.subscribe(robot_ids, kinds)
        return self.hub.subscribe(robot_ids, kinds, after=resume_after)

    def unsubscribe(self, subscription: Subscription) -> None:
        self.hub.unsubscribe(subscription)

    def send_command(self, command: Command) -> None:
        check_robot_id(command.robot_id)
        if command.kind == "move_to":
            q = np.asarray(command.q, float)
            n = len(JOINT_NAMES)
            if q.shape != (n,):
                raise InvalidArgumentError("q", f"expected {n} values for move_to, got {q.size}")
            if not np.isfinite(q).all():
                raise InvalidArgumentError("q", "not all finite")
            if not (np.isfinite(command.duration_s) and command.duration_s > 0):
                raise InvalidArgumentError(
                    "duration_s", f"must be a positive number of seconds, got {command.duration_s}"
                )
        self.commands.send(command)

    def open_command_inbox(self, robot_id: str) -> CommandInbox:
        return self.commands.open(check_robot_id(robot_id))

    def close_command_inbox(self, inbox: CommandInbox) -> None:
        self.commands.close(inbox)

    # --- classify and info -----------------------------------------------------------------------

    def classify(self, channels: list[str], values, t=()) -> Classification:
        """Classifies one segmented series: ``values`` row-major (samples × channels), baseline-corrected."""
        if not channels:
            raise InvalidArgumentError("channels", "required (name the series' channels)")
        if len(set(channels)) != len(channels):
            raise InvalidArgumentError("channels", "a channel is named twice")
        needed = self.digit_model.source_channels
        missing = [name for name in needed if name not in channels]
        if missing:
            raise InvalidArgumentError(
                "channels", f"the model needs {', '.join(missing)} (it reads {', '.join(needed)})"
            )
        values = np.asarray(values, float)
        c = len(channels)
        if values.size == 0 or values.size % c:
            raise InvalidArgumentError("values", f"{values.size} values do not make whole rows of {c} channels")
        n = values.size // c
        if n < 2:
            raise InvalidArgumentError("values", "at least 2 samples are needed")
        if n > self.config.limits.max_classify_samples:
            raise InvalidArgumentError("values", f"{n} samples, the limit is {self.config.limits.max_classify_samples}")
        if not np.isfinite(values).all():
            raise InvalidArgumentError("values", "not all finite")
        times = np.asarray(t, float) if len(t) else np.arange(n, dtype=float)
        if times.shape != (n,):
            raise InvalidArgumentError("t", f"{times.size} times for {n} samples")
        if not (np.isfinite(times).all() and np.all(np.diff(times) > 0)):
            raise InvalidArgumentError("t", "times must be finite and strictly increasing")
        columns = [channels.index(name) for name in needed]
        check_channels(values.reshape(n, c), channels, columns, self.ranges)
        series = resample_segment(times, values.reshape(n, c)[:, columns], SEGMENT_LENGTH)[None]
        prediction = self.digit_model.classify(series, needed)
        probabilities = prediction.probabilities
        if not np.isfinite(probabilities).all():
            # In-range input should never get here; a NaN confidence is never answered (INTERNAL, logged).
            raise RuntimeError("the digit model gave non-finite probabilities for an in-range series")
        return Classification(
            int(prediction.digits[0]),
            float(prediction.confidence[0]),
            tuple(map(float, probabilities[0])),
            bool(prediction.rejected[0]),
            prediction.reject_reason(0),
        )

    def info(self) -> dict:
        """What GetInfo reports."""
        model = self.digit_model
        return {
            "version": __version__,
            "model": {
                "classes": [str(c) for c in range(model.config.classes)],
                "channels": list(model.source_channels),
                "architecture": model.config.architecture,
                "reject_threshold": model.reject_threshold,
                "summary": model.summary,
                "source": self.model_source,
            },
            "robot_model": {
                "directives": self.config.robot_model.directives,
                "joint_names": list(JOINT_NAMES),
                "pad_frame": PAD_SURFACE_FRAME,
            },
            "config_json": self.config.as_json(),
            "connected_robots": self.connected_robots(),
        }

    def shutdown(self) -> None:
        """Ends every subscription and command inbox so their streams finish (server stop)."""
        self.hub.close_all()
        self.commands.close_all()
        self._ahead_pool.shutdown(wait=False)  # a digit still ending is classified in its session's thread
