"""Event fan-out: every published event goes to every matching subscriber through a bounded queue.

A subscriber that reads too slowly loses its oldest events (and is told how
many with the next one it gets); publishing never blocks and never grows
memory beyond ``queue_size`` events per subscriber.
"""

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

from digitact.service.core.errors import ResourceExhaustedError
from digitact_client.events import EVENT_KINDS, PublishedEvent

__all__ = ["EVENT_KINDS", "EventHub", "PublishedEvent", "Subscription"]


class Subscription:
    """One subscriber's queue; ``get`` hands out (event, events dropped just before it)."""

    def __init__(self, robot_ids: Iterable[str], kinds: Iterable[str], queue_size: int) -> None:
        self.robot_ids = frozenset(robot_ids)
        self.kinds = frozenset(kinds)
        # Each entry: [event, events lost just before it].
        self._queue: deque[list] = deque()
        self._size = queue_size
        self._dropped = 0
        self._closed = False
        self._ready = threading.Condition()
        self.dropped_total = 0
        self.on_ready: Callable[[], None] | None = None
        """Called (from the publishing thread) after each put and on close: an asyncio reader's wake-up."""

    def wants(self, event: PublishedEvent) -> bool:
        return (not self.robot_ids or event.robot_id in self.robot_ids) and (not self.kinds or event.kind in self.kinds)

    def put(self, event: PublishedEvent) -> bool:
        """Queues ``event``; True when the oldest queued event had to be dropped for it."""
        with self._ready:
            if self._closed:
                return False
            lost = 0
            if len(self._queue) >= self._size:
                _, lost_before = self._queue.popleft()
                lost = 1 + lost_before
                self.dropped_total += 1
            if lost:
                # The next event still queued (or else this one) tells the reader of the loss.
                if self._queue:
                    self._queue[0][1] += lost
                else:
                    self._dropped += lost
            self._queue.append([event, self._dropped])
            self._dropped = 0
            self._ready.notify()
        if self.on_ready is not None:
            self.on_ready()
        return bool(lost)

    def get(self, timeout: float | None = None) -> tuple[PublishedEvent, int] | None:
        """The next event and how many were dropped before it; None on timeout or once closed and drained."""
        with self._ready:
            if not self._queue and not self._closed:
                self._ready.wait(timeout)
            if self._queue:
                event, dropped = self._queue.popleft()
                return event, dropped
            return None

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify_all()
        if self.on_ready is not None:
            self.on_ready()

    def __len__(self) -> int:
        return len(self._queue)


class EventHub:
    """Subscriptions by subscriber; ``publish`` delivers to each that wants the event."""

    def __init__(self, *, queue_size: int, max_subscribers: int) -> None:
        self._queue_size = queue_size
        self._max = max_subscribers
        self._subscriptions: list[Subscription] = []
        self._lock = threading.Lock()
        self.published_total = 0
        self.published_by_kind = dict.fromkeys(EVENT_KINDS, 0)
        self.dropped_total = 0

    def subscribe(self, robot_ids: Iterable[str] = (), kinds: Iterable[str] = ()) -> Subscription:
        """A new subscription (empty filters: everything). ResourceExhaustedError beyond the limit."""
        kinds = tuple(kinds)
        unknown = sorted(set(kinds) - set(EVENT_KINDS))
        if unknown:
            raise ValueError(f"unknown event kind(s) {unknown}")
        subscription = Subscription(robot_ids, kinds, self._queue_size)
        with self._lock:
            if len(self._subscriptions) >= self._max:
                raise ResourceExhaustedError(
                    f"max_subscribers: {self._max} event subscriptions are open, the limit of this server"
                )
            self._subscriptions.append(subscription)
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        subscription.close()
        with self._lock:
            if subscription in self._subscriptions:
                self._subscriptions.remove(subscription)

    def publish(self, robot_id: str, session_id: str, sequence: int, kind: str, payload: object) -> PublishedEvent:
        event = PublishedEvent(robot_id, session_id, sequence, kind, payload, time.time())
        with self._lock:
            targets = [s for s in self._subscriptions if s.wants(event)]
            self.published_total += 1
            self.published_by_kind[kind] += 1
        dropped = sum(subscription.put(event) for subscription in targets)
        if dropped:
            with self._lock:
                self.dropped_total += dropped
        return event

    @property
    def num_subscribers(self) -> int:
        with self._lock:
            return len(self._subscriptions)

    def close_all(self) -> None:
        """Ends every subscription (server shutdown): their readers drain and stop."""
        with self._lock:
            subscriptions, self._subscriptions = self._subscriptions, []
        for subscription in subscriptions:
            subscription.close()
