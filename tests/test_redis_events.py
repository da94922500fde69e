"""The redis event backend on a throwaway redis-server: fan-out across hubs (replicas), resume by event id, bounds."""

import threading
import time
from collections import Counter

import pytest
from fleet_helpers import redis_server

from digitact.service.core.config import EventsConfig, LimitsConfig
from digitact.service.core.core import _event_hub
from digitact.service.core.errors import InvalidArgumentError
from digitact_client.events import DigitEvent, TouchEvent

redis = pytest.importorskip("redis", reason="the redis package (the fleet extra) is not installed")
from digitact.service.core.redis_events import RedisEventHub  # noqa: E402  (after the skip)


@pytest.fixture(scope="module")
def redis_url(tmp_path_factory):
    with redis_server(tmp_path_factory.mktemp("redis")) as url:
        yield url


@pytest.fixture()
def config(redis_url, request):
    # A stream of its own per test: tests do not see each other's events.
    return EventsConfig(backend="redis", redis_url=redis_url, stream=f"test:{request.node.name}", max_len=10_000)


def hub(config, queue_size=1024):
    return RedisEventHub(config, queue_size=queue_size, max_subscribers=8)


def take(subscription, n, timeout_s=5.0):
    """``n`` items of a subscription, failing if they do not come in time."""
    items, deadline = [], time.monotonic() + timeout_s
    while len(items) < n and time.monotonic() < deadline:
        item = subscription.get(0.1)
        if item is not None:
            items.append(item)
    assert len(items) == n, f"got {len(items)} of {n} events"
    return items


def digit(k):
    return DigitEvent(k, k + 1.0, k % 10, 0.9, tuple([0.1] * 10), False)


def test_an_event_published_on_one_replica_reaches_a_subscriber_of_another_once(config):
    a, b = hub(config), hub(config)
    try:
        everything = b.subscribe()
        digits_of_r1 = b.subscribe(robot_ids=["r1"], kinds=["digit"])
        a.publish("r1", "s1", 1, "digit", digit(3))
        a.publish("r2", "s2", 1, "touch", TouchEvent(1.0, 1.2, "arm_tap", 4))
        a.publish("r1", "s1", 2, "touch", TouchEvent(2.0, 2.2, "pad_tap", 8))
        got = take(everything, 3)
        ((event, dropped, event_id),) = take(digits_of_r1, 1)
        assert everything.get(0.3) is None and digits_of_r1.get(0.3) is None  # nothing more, nothing twice
        assert [(e.robot_id, e.sequence, e.kind) for e, _, _ in got] == [
            ("r1", 1, "digit"),
            ("r2", 1, "touch"),
            ("r1", 2, "touch"),
        ]
        assert event.payload == digit(3) and event.session_id == "s1" and dropped == 0
        assert got[1][0].payload == TouchEvent(1.0, 1.2, "arm_tap", 4)
        ids = [i for _, _, i in got]
        assert (
            ids[0] == event_id
            and len(set(ids)) == 3
            and ids == sorted(ids, key=lambda i: tuple(map(int, i.split("-"))))
        )
        assert a.published_total == 3 and a.published_by_kind["touch"] == 2 and b.published_total == 0
    finally:
        a.close_all()
        b.close_all()


def test_a_subscriber_resumes_after_its_last_event_on_another_replica(config):
    a, b = hub(config), hub(config)
    try:
        first = a.subscribe()
        for k in range(1, 6):
            a.publish("r", "s", k, "digit", digit(k))
        seen = take(first, 5)
        a.unsubscribe(first)  # its server went away here
        for k in range(6, 11):
            b.publish("r", "s", k, "digit", digit(k))  # published while it was away
        resumed = b.subscribe(after=seen[-1][2])
        b.publish("r", "s", 11, "digit", digit(11))  # and one after it is back
        rest = take(resumed, 6)
        assert resumed.get(0.3) is None
        sequences = [e.sequence for e, _, _ in seen + rest]
        assert sequences == list(range(1, 12)) and Counter(sequences).most_common(1)[0][1] == 1
    finally:
        a.close_all()
        b.close_all()


def test_resume_while_events_pour_in_misses_none_and_repeats_none(config):
    """The catch-up and the live reader meet without a gap or a repeat, however the race falls."""
    publisher, server = hub(config), hub(config, queue_size=4096)
    total = 1500
    try:
        published = []

        def publish():
            for k in range(1, total + 1):
                published.append(publisher.publish("r", "s", k, "touch", TouchEvent(k, k, "pad_tap", 8)))

        thread = threading.Thread(target=publish)
        thread.start()
        while len(published) < 200:
            time.sleep(0.001)
        # Resume from an early event while the rest keep coming.
        client = server._redis
        first_ids = [entry_id.decode() for entry_id, _ in client.xrange(config.stream, count=100)]
        subscription = server.subscribe(after=first_ids[49])
        thread.join()
        got = take(subscription, total - 50, timeout_s=20)
        assert subscription.get(0.3) is None
        assert [e.sequence for e, _, _ in got] == list(range(51, total + 1))
    finally:
        publisher.close_all()
        server.close_all()


def test_a_slow_subscriber_loses_its_oldest_events_counted(config):
    # The stream keeps them all here: what is lost is lost in the subscriber's own queue, not to the
    # stream's trimming (a replica's reader that falls behind the trim loses entries uncounted: the
    # module docstring's limit, tested apart below).
    roomy = EventsConfig(backend="redis", redis_url=config.redis_url, stream=config.stream, max_len=5000)
    a = hub(roomy, queue_size=4)
    try:
        slow = a.subscribe()
        for k in range(1, 1001):
            a.publish("r", "s", k, "digit", digit(k))
        deadline = time.monotonic() + 10
        while a.dropped_total < 996 and time.monotonic() < deadline:  # the reader fans them out
            time.sleep(0.05)
        items = take(slow, 4)
        assert [e.sequence for e, _, _ in items] == [997, 998, 999, 1000]
        assert items[0][1] == 996 and sum(d for _, d, _ in items) == 996 and a.dropped_total == 996
    finally:
        a.close_all()


def test_the_stream_stays_bounded(config):
    small = EventsConfig(backend="redis", redis_url=config.redis_url, stream=config.stream, max_len=100)
    a = hub(small, queue_size=4)
    try:
        for k in range(1, 1001):
            a.publish("r", "s", k, "digit", digit(k))
        # MAXLEN ~ trims whole nodes of the stream: about 100 kept, never all 1000.
        assert 100 <= a._redis.xlen(small.stream) < 300
    finally:
        a.close_all()


def test_bad_settings_and_ids_are_refused_naming_the_field(config, tmp_path):
    a = hub(config)
    try:
        with pytest.raises(InvalidArgumentError, match=r"resume_after.*'12:3' is not an event id"):
            a.subscribe(after="12:3")
        with pytest.raises(ValueError, match="unknown event kind"):
            a.subscribe(kinds=["digits"])
    finally:
        a.close_all()
    with pytest.raises(ValueError, match=r"events\.backend: 'kafka' is none of embedded, redis"):
        _event_hub(EventsConfig(backend="kafka"), LimitsConfig())
    with pytest.raises(Exception, match=r"events\.redis_url: cannot reach Redis at redis://127\.0\.0\.1:1/0"):
        RedisEventHub(EventsConfig(backend="redis", redis_url="redis://127.0.0.1:1/0"), queue_size=4, max_subscribers=1)


def test_an_entry_no_replica_can_read_is_passed_over_live_and_on_resume(config):
    a = hub(config)
    try:
        live = a.subscribe()
        a.publish("r", "s", 1, "digit", digit(1))
        ((_, _, first_id),) = take(live, 1)
        a._redis.xadd(config.stream, {"robot": "r", "kind": "digit", "event": b"\xff not a message"})
        a.publish("r", "s", 2, "digit", digit(2))
        assert [e.sequence for e, _, _ in take(live, 1)] == [2] and live.get(0.3) is None
        resumed = a.subscribe(after=first_id)
        assert [e.sequence for e, _, _ in take(resumed, 1)] == [2] and resumed.get(0.3) is None
    finally:
        a.close_all()


def test_the_python_client_resumes_after_its_last_event_when_its_stream_is_cut(config, model):
    """Through the real server: the client's reconnect asks for the events after the last one it got,
    so the ones published while it was away still come, and none twice."""
    from service_helpers import running_server

    from digitact.clients.client import DigiTactClient
    from digitact.service.core.config import ServiceConfig
    from digitact.service.core.core import DigiTactCore

    core = DigiTactCore(ServiceConfig(events=config), robot_model=model)
    with running_server(core) as server, DigiTactClient(server.target) as client:
        with client.subscribe(kinds=["digit"]) as events:
            assert events.wait_live(10)
            for k in range(1, 4):
                core.hub.publish("r", "s", k, "digit", digit(k))
            first = [events.get(5) for _ in range(3)]
            assert all(first) and first[-1].event_id
            # The server ends this stream (as a dying replica would); the client reconnects after 1/4 s.
            (subscription,) = core.hub._subscriptions
            subscription.close()
            for k in range(4, 7):
                core.hub.publish("r", "s", k, "digit", digit(k))  # while it is away
            rest = [events.get(5) for _ in range(3)]
            assert events.get(0.5) is None
    assert [e.event.sequence for e in first + rest] == [1, 2, 3, 4, 5, 6]
    assert len({e.event_id for e in first + rest}) == 6
