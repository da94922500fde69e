"""A fleet on loopback: 2 replicas (`digitact serve`, redis event backend) behind HAProxy, Redis, 8 robots.

Robots reach the replicas through HAProxy, which hashes their x-robot-id header (deploy/haproxy.cfg,
the compose file's own config with the replicas filled in); one subscriber, also through HAProxy,
follows every robot. Mid-stream the replica serving the subscriber (and some robots) is killed with
SIGKILL: its robots reconnect through HAProxy to the other and go on, the subscriber resumes after its
last event id. Every event in the Redis stream must reach the subscriber exactly once, in order.
"""

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import grpc
import pytest
from fleet_helpers import free_port, haproxy_config, need, redis_server, servers_up, stop, wait_for_port

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches
from digitact.clients.simulation.sessions import fast_session_log
from digitact_client.converters import event_from_proto
from digitact_client.events import DigitEvent, RobotConnection
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc

redis = pytest.importorskip("redis", reason="the redis package (the fleet extra) is not installed")

pytestmark = pytest.mark.slow

ROBOTS = [f"fleet-robot-{k}" for k in range(8)]
DIGITS = [
    [1, 4, 7, 0],
    [2, 5, 8, 1],
    [3, 6, 9, 2],
    [0, 2, 4, 3],
    [5, 7, 9, 4],
    [1, 3, 8, 5],
    [6, 0, 2, 6],
    [4, 8, 3, 7],
]
SPEED = 2.0
"""Robots stream their logs at this multiple of real time."""
BATCH = 20
STREAM = "digitact:events"
QUIET_BEFORE_S, QUIET_AFTER_S = 1.2, 0.3
"""A robot whose stream was cut goes on where the pad stays untouched this long (a new session sets its
baseline from its first 0.6 s, the estimator settling meanwhile) and has been untouched this long [s]."""


@dataclass
class Replica:
    name: str
    port: int
    metrics_port: int
    process: subprocess.Popen
    log: Path

    @property
    def target(self) -> str:
        return f"127.0.0.1:{self.port}"

    def subscribers(self) -> int:
        """Event subscriptions open on this replica (its Prometheus gauge)."""
        text = urllib.request.urlopen(f"http://127.0.0.1:{self.metrics_port}/metrics", timeout=2).read().decode()
        line = next(line for line in text.splitlines() if line.startswith("digitact_subscribers "))
        return int(float(line.split()[1]))

    def robots(self) -> list[str]:
        with DigiTactClient(self.target, timeout_s=2) as client:
            return list(client.info().connected_robots)


def start_replica(name: str, config: Path, tmp: Path) -> Replica:
    port, metrics_port = free_port(), free_port()
    log = tmp / f"{name}.log"
    digitact = Path(sys.executable).with_name("digitact")
    args = [str(digitact), "serve", "--config", str(config), "--port", str(port), "--metrics-port", str(metrics_port)]
    process = subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT)
    return Replica(name, port, metrics_port, process, log)


@dataclass
class Subscriber:
    """Follows every robot through HAProxy; on a cut stream it reconnects, resuming after its last event id.

    It keeps every event it gets, duplicates included (no client-side de-duplication: the server's
    exactly-once is what is tested)."""

    target: str
    events: list = field(default_factory=list)
    """(event id, PublishedEvent) in arrival order."""
    connection_of: list = field(default_factory=list)
    """The connection (1, 2, ...) each event came on."""
    connections: int = 0
    resumed_after: list = field(default_factory=list)
    cuts: list = field(default_factory=list)
    """The status codes its streams ended with."""
    live: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None

    def run(self) -> None:
        try:
            with grpc.insecure_channel(self.target) as channel:
                stub = digitact_pb2_grpc.DigiTactStub(channel)
                while not self.stop.is_set():
                    last = self.events[-1][0] if self.events else ""
                    if self.connections:
                        self.resumed_after.append(last)
                    self.connections += 1
                    call = stub.SubscribeEvents(pb.SubscribeRequest(resume_after=last))
                    threading.Thread(target=self._cancel_on_stop, args=(call,), daemon=True).start()
                    try:
                        for message in call:
                            if message.WhichOneof("kind") == "subscribed":
                                self.live.set()
                            else:
                                self.events.append((message.event_id, event_from_proto(message)))
                                self.connection_of.append(self.connections)
                    except grpc.RpcError as error:
                        if self.stop.is_set():
                            return
                        self.cuts.append(error.code())
                    self.stop.wait(0.2)
        except BaseException as error:
            self.error = error

    def _cancel_on_stop(self, call) -> None:
        while not self.stop.wait(0.1):
            if call.done():
                return
        call.cancel()

    def of(self, robot_id: str, kind: type) -> list:
        return [e for _, e in self.events if e.robot_id == robot_id and isinstance(e.payload, kind)]


@dataclass
class Robot:
    """Streams its log through HAProxy at SPEED; when the stream is cut it reconnects and goes on (its
    clock keeps running: the samples of the meantime are not sent).

    It goes on at its next quiet moment, from the log's truth: a new session takes its baseline from
    its first samples, and one opened mid-touch would take the press for the rest state (a stream cut
    mid-touch loses that touch, wherever it reconnects)."""

    robot_id: str
    log: object
    touches: list
    """(start, end) [s] of each digit drawn, from the log's labels."""
    target: str
    started: float = 0.0
    resumed_at: list = field(default_factory=list)
    """Log times [s] it went on from after each cut."""
    cuts: list = field(default_factory=list)
    """(status code, seconds since start) of each stream that failed."""
    done: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None

    def run(self) -> None:
        batches = list(log_batches(self.log, BATCH, speed=0))
        t0 = float(self.log.t[0])
        position = 0
        self.started = time.monotonic()

        def paced():
            nonlocal position
            while position < len(batches):
                batch = batches[position]
                delay = (float(batch.t[-1]) - t0) / SPEED - (time.monotonic() - self.started)
                if delay > 0:
                    time.sleep(delay)
                position += 1
                yield batch

        try:
            with DigiTactClient(self.target) as client:
                while position < len(batches):
                    try:
                        for _ in client.stream_robot_state(self.robot_id, paced(), reply="none"):
                            pass
                    except grpc.RpcError as error:
                        self.cuts.append((error.code(), time.monotonic() - self.started))
                        if len(self.cuts) > 40:
                            raise
                        time.sleep(0.2)
                        position = self._next_quiet(batches, position)
        except BaseException as error:
            self.error = error
        finally:
            self.done.set()

    def _next_quiet(self, batches: list, position: int) -> int:
        """The first batch from ``position`` on, at the pace, that starts in a quiet moment."""
        position = max(position, self._due(batches))
        while position < len(batches):
            t = float(batches[position].t[0])
            busy = [end for start, end in self.touches if start - QUIET_BEFORE_S <= t <= end + QUIET_AFTER_S]
            if not busy:
                self.resumed_at.append(t)
                return position
            position = next(
                (k for k in range(position, len(batches)) if batches[k].t[0] > busy[0] + QUIET_AFTER_S), len(batches)
            )
        return position

    def _due(self, batches: list) -> int:
        """The batch due now at SPEED (the ones before it were due while the stream was down)."""
        t = float(self.log.t[0]) + (time.monotonic() - self.started) * SPEED
        return next((k for k, batch in enumerate(batches) if batch.t[-1] >= t), len(batches))


def wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.1)


def tail(path: Path, lines: int = 30) -> str:
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:]) if path.exists() else ""


def test_a_replica_killed_mid_stream_loses_no_event_and_repeats_none(tmp_path, q_home):
    haproxy = need("haproxy")
    need("redis-server")
    started = time.monotonic()
    with redis_server(tmp_path) as redis_url:
        config = tmp_path / "replica.yaml"
        config.write_text(
            f"service:\n  events:\n    backend: redis\n    redis_url: {redis_url}\n    stream: '{STREAM}'\n"
        )
        # Both replicas load their models at once (10-20 s each); the logs are made meanwhile.
        replicas = [start_replica(f"replica-{i}", config, tmp_path) for i in range(2)]
        front = free_port()
        stats = tmp_path / "haproxy.sock"
        (tmp_path / "haproxy.cfg").write_text(haproxy_config(front, [r.port for r in replicas], stats))
        proxy = subprocess.Popen(
            [haproxy, "-db", "-f", str(tmp_path / "haproxy.cfg")],
            stdout=(tmp_path / "haproxy.log").open("w"),
            stderr=subprocess.STDOUT,
        )
        try:
            logs = {
                r: fast_session_log(q_home, d, seed=300 + k)
                for k, (r, d) in enumerate(zip(ROBOTS, DIGITS, strict=True))
            }
            wait_for_port(front, proxy, "haproxy")
            for replica in replicas:
                try:
                    with DigiTactClient(replica.target) as client:
                        client.wait_until_serving(120)
                except TimeoutError:
                    pytest.fail(f"{replica.name} did not serve:\n{tail(replica.log)}")
            # HAProxy takes both for up (its checks run every 500 ms) before the robots come.
            wait(lambda: all(servers_up(stats).values()), 10, "HAProxy to see both replicas up")
            loaded = time.monotonic()
            target = f"127.0.0.1:{front}"
            run_fleet(target, replicas, logs, redis.Redis.from_url(redis_url))
        finally:
            stop(proxy)
            for replica in replicas:
                stop(replica.process)
    print(f"fleet test: replicas loaded in {loaded - started:.1f} s, whole test {time.monotonic() - started:.1f} s")


def run_fleet(target: str, replicas: list[Replica], logs: dict, store) -> None:
    subscriber = Subscriber(target)
    threading.Thread(target=subscriber.run, daemon=True).start()
    assert subscriber.live.wait(10), "the subscription through HAProxy never went live"
    robots = []
    for robot_id in ROBOTS:
        log, labels = logs[robot_id]
        touches = list(zip(labels["label_t_start"], labels["label_t_end"], strict=True))
        robots.append(Robot(robot_id, log, touches, target))
    for robot in robots:
        threading.Thread(target=robot.run, daemon=True).start()
    try:
        # HAProxy spreads the robots by their id's hash: both replicas get some, none gets one twice.
        wait(lambda: sum(len(r.robots()) for r in replicas) == len(ROBOTS), 20, "all 8 robots connected")
        placement = {r.name: r.robots() for r in replicas}
        assert all(placement.values()), f"one replica got every robot: {placement}"
        assert sorted(r for robots in placement.values() for r in robots) == sorted(ROBOTS)

        # Mid-stream (every robot has drawn a digit, none has finished): kill the replica serving the subscriber.
        wait(lambda: all(subscriber.of(r, DigitEvent) for r in ROBOTS), 60, "a first digit from every robot")
        assert not any(robot.done.is_set() for robot in robots), "a robot finished before the kill"
        victim = next(r for r in replicas if r.subscribers() == 1)
        survivor = next(r for r in replicas if r is not victim)
        moved = placement[victim.name]
        before_kill = len(subscriber.events)
        os.kill(victim.process.pid, signal.SIGKILL)
        victim.process.wait(5)

        # Its robots reconnect through HAProxy to the survivor (each at its next quiet moment) and go on;
        # every robot finishes its log.
        on_survivor: set[str] = set()
        watching = threading.Event()

        def watch() -> None:
            while not watching.wait(0.2):
                with contextlib.suppress(grpc.RpcError):
                    on_survivor.update(survivor.robots())

        threading.Thread(target=watch, daemon=True).start()
        for robot in robots:
            assert robot.done.wait(90), f"{robot.robot_id} did not finish its log"
            assert robot.error is None, f"{robot.robot_id}: {robot.error!r}"
        # Each robot's last session ends cleanly, and says so: then the subscriber has everything.
        wait(
            lambda: all(any(not e.payload.connected for e in subscriber.of(r, RobotConnection)) for r in ROBOTS),
            20,
            "every robot's disconnect event",
        )
        watching.set()
    finally:
        subscriber.stop.set()
    assert subscriber.error is None, repr(subscriber.error)

    # Exactly once: the subscriber got every entry of the stream (the events of both replicas, those
    # published before the kill included), in order, none twice.
    stream_ids = [entry_id.decode() for entry_id, _ in store.xrange(STREAM)]
    got_ids = [event_id for event_id, _ in subscriber.events]
    duplicates = [i for i, n in Counter(got_ids).items() if n > 1]
    assert not duplicates, f"{len(duplicates)} events delivered twice, e.g. {duplicates[:3]}"
    assert got_ids == stream_ids, f"got {len(got_ids)} events, the stream holds {len(stream_ids)}"
    assert before_kill > 0 and len(got_ids) > before_kill
    # Its stream was cut with the replica, and it resumed after the last event it had.
    assert subscriber.connections >= 2, "the subscriber's stream was not cut with its replica"
    # HAProxy ends it UNKNOWN or UNAVAILABLE: both are what DigiTactClient.events reconnects on.
    assert subscriber.cuts and set(subscriber.cuts) <= {grpc.StatusCode.UNKNOWN, grpc.StatusCode.UNAVAILABLE}
    assert {code for robot in robots for code, _ in robot.cuts} == {grpc.StatusCode.UNAVAILABLE}
    first_resumed = subscriber.connection_of.index(2)
    assert subscriber.resumed_after[0] == got_ids[first_resumed - 1] != "", subscriber.resumed_after
    # Within each robot stream (session) the sequence has no gap and no repeat.
    by_session: dict[tuple[str, str], list[int]] = {}
    for _, event in subscriber.events:
        by_session.setdefault((event.robot_id, event.session_id), []).append(event.sequence)
    for key, sequences in by_session.items():
        assert sequences == list(range(1, len(sequences) + 1)), f"{key}: sequences {sequences}"

    # The robots: the survivor's kept one session and drew all their digits; the moved ones went on in a
    # second session, on the survivor, and drew digits there too.
    digits_after_move = 0
    for robot in robots:
        sessions = list(dict.fromkeys(e.session_id for e in subscriber.of(robot.robot_id, RobotConnection)))
        digits = subscriber.of(robot.robot_id, DigitEvent)
        truth = DIGITS[ROBOTS.index(robot.robot_id)]
        if robot.robot_id in moved:
            assert robot.cuts, f"{robot.robot_id}'s stream was never cut"
            assert len(sessions) == 2, f"{robot.robot_id}: sessions {sessions}"
            assert robot.robot_id in on_survivor, f"{robot.robot_id} never streamed to {survivor.name}"
            # Every digit drawn after it went on is read (on the survivor), and nothing else.
            (resumed,) = robot.resumed_at
            drawn_after = [d for d, (start, _) in zip(truth, robot.touches, strict=True) if start > resumed]
            later = [e.payload.digit for e in digits if e.session_id == sessions[1]]
            assert later == drawn_after, f"{robot.robot_id}: read {later}, drawn {drawn_after} after {resumed:.2f} s"
            digits_after_move += len(later)
        else:
            assert not robot.cuts and len(sessions) == 1, f"{robot.robot_id}: cut {robot.cuts}, sessions {sessions}"
            assert [e.payload.digit for e in digits] == truth
    assert digits_after_move >= len(moved), f"only {digits_after_move} digits read after the move"
    print(f"fleet test: placement {placement}, {len(got_ids)} events, {digits_after_move} digits after the move")
