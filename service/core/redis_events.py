"""Events through a Redis stream: every replica of a fleet publishes to it and serves any subscription from it.

Layout: one stream (``EventsConfig.stream``) for all robots. A subscription may follow every robot,
including ones that connect later to another replica, and a resume point must be one position in one
order: with a stream per robot, a subscriber of all robots would have to discover new streams and
carry one id per robot. Events are few (digits, touches, connects: a handful a second per robot), so
each replica reading all of them and filtering for its subscribers costs little. The stream is
trimmed to about ``max_len`` entries (``XADD MAXLEN ~``): memory is bounded, and so is how far back a
resume reaches. A limit: a replica whose reader falls more than ``max_len`` entries behind the stream
(a burst faster than it reads, a stalled process) loses the entries trimmed before it read them, and
its subscribers are not told (``dropped_before`` counts only what their own queues drop); so is a
resume from an id older than the stream keeps.

An entry holds the robot id and kind (to filter without decoding) and the event as its wire message
(``pb.Event``, the versioned contract, so replicas of different versions read each other's). Its
stream id (``<ms>-<seq>``, increasing) is the event's ``event_id``; ``subscribe(after=id)`` first
hands out the matching entries after ``id`` still in the stream, then live ones, none twice.

Each replica runs one reader thread (a blocking XREAD from the last id it saw) that fans the entries
out to this replica's subscriptions, through the same bounded queues as the embedded hub (a slow
reader loses its oldest events, counted). Subscriptions hand out ``(event, dropped_before,
event_id)``: what ``converters.event_to_proto`` takes.
"""

import logging
import re
import threading
import time
from collections.abc import Iterable

from digitact.service.core.config import EventsConfig
from digitact.service.core.errors import InvalidArgumentError, ResourceExhaustedError, UnavailableError
from digitact.service.core.fanout import EVENT_KINDS, PublishedEvent, Subscription
from digitact_client.converters import event_from_proto, event_to_proto
from digitact_client.generated import digitact_pb2 as pb

try:
    import redis
except ImportError:  # the optional extra is not installed: RedisEventHub says so when it is asked for
    redis = None

__all__ = ["RedisEventHub", "StreamSubscription", "parse_event_id"]

log = logging.getLogger("digitact.service")

EVENT_ID = re.compile(r"^(\d{1,20})-(\d{1,20})$")
READ_BLOCK_MS = 500
"""How long one XREAD waits for new entries [ms]: the reader notices a stop within this."""
READ_COUNT = 512
"""Entries read at once."""
RETRY_S = (0.1, 2.0)
"""The reader's backoff while Redis cannot be reached: first and longest wait [s]."""


def parse_event_id(event_id: str, field: str = "resume_after") -> tuple[int, int]:
    """A stream id ``<ms>-<seq>`` as a pair that sorts as Redis orders ids; InvalidArgumentError otherwise."""
    match = EVENT_ID.match(event_id)
    if not match:
        raise InvalidArgumentError(field, f"{event_id[:80]!r} is not an event id (<milliseconds>-<sequence>)")
    return int(match[1]), int(match[2])


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


class StreamSubscription(Subscription):
    """A subscription fed from the stream: its queue holds (event, event id); ``get`` hands out
    (event, dropped before it, event id). Entries at or before ``after`` are never queued."""

    def __init__(self, robot_ids: Iterable[str], kinds: Iterable[str], queue_size: int, after: tuple[int, int]):
        super().__init__(robot_ids, kinds, queue_size)
        self.after = after
        """The last stream position this subscription has had (or skipped), as ``parse_event_id`` gives."""

    def offer(self, event: PublishedEvent | None, event_id: str, position: tuple[int, int]) -> bool:
        """Queues the entry if it is new to this subscription and wanted (None: unreadable, passed over);
        True when an older one was dropped for it."""
        if position <= self.after:
            return False
        self.after = position
        if event is None or not self.wants(event):
            return False
        return self.put((event, event_id))  # type: ignore[arg-type]  # the base queue holds any item

    def get(self, timeout: float | None = None) -> tuple[PublishedEvent, int, str] | None:  # type: ignore[override]
        item = super().get(timeout)
        if item is None:
            return None
        (event, event_id), dropped = item
        return event, dropped, event_id


class RedisEventHub:
    """The EventHub interface (publish, subscribe, unsubscribe, close_all, counters) over a Redis stream.

    Connects at construction: UnavailableError naming ``events.redis_url`` when Redis cannot be reached.
    """

    def __init__(self, config: EventsConfig, *, queue_size: int, max_subscribers: int) -> None:
        if redis is None:
            raise ImportError("events.backend redis needs the redis package: pip install 'digitact[fleet]'")
        if config.max_len < 1:
            raise ValueError(f"events.max_len: must be at least 1, got {config.max_len}")
        self._config = config
        self._stream = config.stream
        self._queue_size = queue_size
        self._max = max_subscribers
        try:
            # Publishing shares one pool across the session threads; the reader holds a connection of its own
            # (a blocking XREAD occupies it), with a socket timeout longer than its block.
            self._redis = redis.Redis.from_url(config.redis_url, socket_timeout=5, socket_connect_timeout=5)
            self._reader_redis = redis.Redis.from_url(
                config.redis_url, socket_timeout=READ_BLOCK_MS / 1000 + 5, socket_connect_timeout=5
            )
            last = self._redis.xrevrange(self._stream, count=1)
        except (redis.RedisError, ValueError) as error:
            raise UnavailableError(f"events.redis_url: cannot reach Redis at {config.redis_url} ({error})") from error
        # Where the reader goes on from: the stream's newest entry now (a new subscription starts here).
        self._last_id = _text(last[0][0]) if last else "0-0"
        self._subscriptions: list[StreamSubscription] = []
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.published_total = 0
        self.published_by_kind = dict.fromkeys(EVENT_KINDS, 0)
        self.dropped_total = 0
        self.publish_failures = 0
        self._reader = threading.Thread(target=self._read_loop, name="digitact-redis-events", daemon=True)
        self._reader.start()

    # --- publishing ------------------------------------------------------------------------------

    def publish(self, robot_id: str, session_id: str, sequence: int, kind: str, payload: object) -> PublishedEvent:
        """Adds the event to the stream (trimmed to about ``max_len``). UnavailableError when Redis
        cannot take it: the robot's stream then ends with UNAVAILABLE rather than losing events silently."""
        event = PublishedEvent(robot_id, session_id, sequence, kind, payload, time.time())
        fields = {"robot": robot_id, "kind": kind, "event": event_to_proto(event).SerializeToString()}
        try:
            self._redis.xadd(self._stream, fields, maxlen=self._config.max_len, approximate=True)
        except redis.RedisError as error:
            with self._lock:
                self.publish_failures += 1
            raise UnavailableError(
                f"events: Redis at {self._config.redis_url} did not take the event ({error})"
            ) from error
        with self._lock:
            self.published_total += 1
            self.published_by_kind[kind] += 1
        return event

    # --- subscriptions ---------------------------------------------------------------------------

    def subscribe(
        self, robot_ids: Iterable[str] = (), kinds: Iterable[str] = (), after: str = ""
    ) -> StreamSubscription:
        """A new subscription (empty filters: everything), from now or after the event id ``after``.

        The entries after ``after`` still in the stream are queued first (a slow reader's bound applies:
        beyond ``queue_size`` the oldest are dropped, counted), then the live ones. ValueError for an
        unknown kind, InvalidArgumentError for a malformed id, ResourceExhaustedError beyond the limit.
        """
        kinds = tuple(kinds)
        unknown = sorted(set(kinds) - set(EVENT_KINDS))
        if unknown:
            raise ValueError(f"unknown event kind(s) {unknown}")
        position = parse_event_id(after) if after else None
        with self._lock:
            self._check_room()
            start = self._last_id
            if position is None or position >= parse_event_id(start):
                # Nothing to catch up: the reader delivers every entry after ``start`` (or after ``after``,
                # when that is ahead of this replica's reader) from here.
                subscription = StreamSubscription(robot_ids, kinds, self._queue_size, position or parse_event_id(start))
                self._subscriptions.append(subscription)
                return subscription
        # Catch up without the lock (the backlog may be long), then the rest under it: the reader
        # delivers only entries after the id it had when it let go of the lock, so none is missed or twice.
        subscription = StreamSubscription(robot_ids, kinds, self._queue_size, position)
        self._catch_up(subscription, start)
        with self._lock:
            self._check_room()
            self._catch_up(subscription, self._last_id)
            self._subscriptions.append(subscription)
        return subscription

    def _check_room(self) -> None:
        if len(self._subscriptions) >= self._max:
            raise ResourceExhaustedError(
                f"max_subscribers: {self._max} event subscriptions are open, the limit of this server"
            )

    def _catch_up(self, subscription: StreamSubscription, until: str) -> None:
        """Queues the stream's entries after the subscription's position up to ``until`` (inclusive)."""
        while subscription.after < parse_event_id(until):
            low = "({}-{}".format(*subscription.after)
            try:
                entries = self._redis.xrange(self._stream, min=low, max=until, count=READ_COUNT)
            except redis.RedisError as error:
                raise UnavailableError(f"events: cannot read Redis at {self._config.redis_url} ({error})") from error
            if not entries:
                return
            for entry_id, fields in entries:
                self._offer(subscription, _text(entry_id), fields)

    def _offer(self, subscription: StreamSubscription, entry_id: str, fields: dict) -> None:
        event = self._decode(entry_id, fields)
        if subscription.offer(event, entry_id, parse_event_id(entry_id)):
            self.dropped_total += 1

    def _decode(self, entry_id: str, fields: dict) -> PublishedEvent | None:
        try:
            return event_from_proto(pb.Event.FromString(fields[b"event"]))
        except Exception as error:  # not ours, or a newer replica's payload this one cannot read
            log.warning("skipping stream entry %s it cannot read (%s)", entry_id, error)
            return None

    def unsubscribe(self, subscription: Subscription) -> None:
        subscription.close()
        with self._lock:
            if subscription in self._subscriptions:
                self._subscriptions.remove(subscription)

    @property
    def num_subscribers(self) -> int:
        with self._lock:
            return len(self._subscriptions)

    def close_all(self) -> None:
        """Ends every subscription (server shutdown) and stops the reader."""
        self._stopping.set()
        with self._lock:
            subscriptions, self._subscriptions = self._subscriptions, []
        for subscription in subscriptions:
            subscription.close()
        self._reader.join(READ_BLOCK_MS / 1000 + 1)
        self._redis.close()
        self._reader_redis.close()

    # --- the reader ------------------------------------------------------------------------------

    def _read_loop(self) -> None:
        """Reads the stream after the last id seen and fans it out; waits and retries while Redis is away."""
        backoff = RETRY_S[0]
        while not self._stopping.is_set():
            try:
                answer = self._reader_redis.xread({self._stream: self._last_id}, count=READ_COUNT, block=READ_BLOCK_MS)
                backoff = RETRY_S[0]
            except redis.RedisError as error:
                if self._stopping.is_set():
                    return
                log.warning("event stream: cannot read Redis (%s); retrying in %.1f s", error, backoff)
                self._stopping.wait(backoff)
                backoff = min(2 * backoff, RETRY_S[1])
                continue
            for _, entries in answer or ():
                self._dispatch(entries)

    def _dispatch(self, entries: list) -> None:
        with self._lock:
            for raw_id, fields in entries:
                entry_id = _text(raw_id)
                self._last_id = entry_id
                if not self._subscriptions:
                    continue
                robot, kind = _text(fields.get(b"robot", b"")), _text(fields.get(b"kind", b""))
                # Decode only what some subscription wants (the filters read the plain fields).
                probe = PublishedEvent(robot, "", 0, kind, None, 0.0)
                targets = [s for s in self._subscriptions if s.wants(probe)]
                event = self._decode(entry_id, fields) if targets else None
                if event is None:
                    continue
                position = parse_event_id(entry_id)
                for subscription in targets:
                    if subscription.offer(event, entry_id, position):
                        self.dropped_total += 1
