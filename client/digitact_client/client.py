"""A typed Python client for the DigiTact service: stream robot state, subscribe to events, classify, info.

    with DigiTactClient("127.0.0.1:50051") as client:
        for event in client.events(kinds=["digit"]):
            print(event.robot_id, event.payload.digit)

Event streams reconnect with exponential backoff when the server goes away and
never deliver an event twice (they remember (robot, session, sequence)). A
subscription is live once the server's first message (``subscribed``) came:

    with client.subscribe(["robot-1"], ["digit"]) as events:
        events.wait_live()          # from now on no event is missed
        start_the_robot()
        for event in events: ...
"""

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import numpy as np

from digitact_client import converters
from digitact_client.commands import Command, CommandStatus
from digitact_client.events import PublishedEvent
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc
from digitact_client.health import check_health
from digitact_client.samples import RobotSampleBatch, block_to_proto, sample_list_to_proto

__all__ = ["DigiTactClient", "EventSubscription", "ReceivedEvent"]

log = logging.getLogger("digitact.client")


@dataclass(frozen=True)
class ReceivedEvent:
    """An event as a client gets it: the core's event plus how many were lost before it."""

    event: PublishedEvent
    dropped_before: int
    event_id: str = ""
    """Its id in the servers' shared event log (empty from a server with the embedded hub)."""

    @property
    def robot_id(self) -> str:
        return self.event.robot_id

    @property
    def kind(self) -> str:
        return self.event.kind

    @property
    def payload(self):
        return self.event.payload


class DigiTactClient:
    """One channel to a DigiTact server (TLS and a bearer token when given)."""

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        tls_ca: str | None = None,
        token: str | None = None,
        client_cert: str | None = None,
        client_key: str | None = None,
        timeout_s: float = 10.0,
    ) -> None:
        self.target = target
        self.timeout_s = timeout_s
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        if tls_ca or client_cert:
            credentials = grpc.ssl_channel_credentials(
                root_certificates=Path(tls_ca).read_bytes() if tls_ca else None,
                private_key=Path(client_key).read_bytes() if client_key else None,
                certificate_chain=Path(client_cert).read_bytes() if client_cert else None,
            )
            self._channel = grpc.secure_channel(target, credentials)
        else:
            self._channel = grpc.insecure_channel(target)
        self._stub = digitact_pb2_grpc.DigiTactStub(self._channel)

    def __enter__(self) -> "DigiTactClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._channel.close()

    # --- unary calls ---------------------------------------------------------------------------

    def health(self, service: str = "") -> str:
        """SERVING, NOT_SERVING, ... (raises grpc.RpcError when the server cannot be reached)."""
        return check_health(self._channel, service, timeout_s=self.timeout_s)

    def wait_until_serving(self, timeout_s: float = 60.0) -> None:
        """Polls health until SERVING; TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if self.health() == "SERVING":
                    return
            except grpc.RpcError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.target} not SERVING after {timeout_s:.0f} s")
            time.sleep(0.2)

    def info(self) -> pb.ServiceInfo:
        return self._stub.GetInfo(pb.GetInfoRequest(), timeout=self.timeout_s, metadata=self._metadata)

    def classify(self, series: np.ndarray, channels: Iterable[str], t: np.ndarray | None = None) -> pb.Classification:
        """Classifies ``series`` (n, c) whose columns are ``channels``."""
        series = np.asarray(series, float)
        request = pb.Segment(channels=list(channels), values=series.ravel().tolist())
        if t is not None:
            request.t.extend(np.asarray(t, float).tolist())
        return self._stub.Classify(request, timeout=self.timeout_s, metadata=self._metadata)

    def send_command(self, command: Command) -> None:
        self._stub.SendCommand(converters.command_to_proto(command), timeout=self.timeout_s, metadata=self._metadata)

    # --- streams -------------------------------------------------------------------------------

    def stream_robot_state(
        self,
        robot_id: str,
        messages: Iterable[RobotSampleBatch | list[CommandStatus]],
        *,
        reply: str = "each_sample",
        columnar: bool = True,
    ) -> Iterator[pb.WrenchEstimate]:
        """Sends each batch (or list of command statuses) as one RobotState; yields the estimates back.

        ``columnar``: batches go as one SampleBlock (default), else as per-sample RobotSample messages.
        Raises grpc.RpcError with the server's status (e.g. INVALID_ARGUMENT naming the field).
        The call carries ``x-robot-id`` metadata: a proxy in front of a fleet routes each robot to
        one replica by it (consistent hashing, docs/deployment.md).
        """
        reply_value = converters.reply_mode_to_proto(reply)

        def requests():
            for i, item in enumerate(messages):
                message = pb.RobotState(robot_id=robot_id if i == 0 else "", reply=reply_value if i == 0 else 0)
                if isinstance(item, RobotSampleBatch) and columnar:
                    message.block.CopyFrom(block_to_proto(item))
                elif isinstance(item, RobotSampleBatch):
                    message.samples.CopyFrom(sample_list_to_proto(item))
                else:
                    message.command_status.extend(converters.command_status_to_proto(s) for s in item)
                yield message

        metadata = (*self._metadata, ("x-robot-id", robot_id))
        yield from self._stub.StreamRobotState(requests(), metadata=metadata)

    def raw_stream(self, messages: Iterable[pb.RobotState]):
        """StreamRobotState with hand-made messages (bridges that build their own; tests)."""
        return self._stub.StreamRobotState(iter(messages), metadata=self._metadata)

    def events(
        self,
        robot_ids: Iterable[str] = (),
        kinds: Iterable[str] = (),
        *,
        reconnect: bool = True,
        max_backoff_s: float = 5.0,
        stop: threading.Event | None = None,
        live: threading.Event | None = None,
    ) -> Iterator[ReceivedEvent]:
        """Events as they happen, reconnecting with backoff (1/4 s doubling to ``max_backoff_s``).

        ``live``, when given, is set when the server says the subscription is live (its first
        message, ``subscribed``, which is not yielded) and cleared while the stream is lost. Ends
        when ``stop`` is set (checked between events and while reconnecting), or on an error that
        retrying cannot fix (INVALID_ARGUMENT, UNAUTHENTICATED, ...). ``subscribe`` wraps this
        with a ``wait_live``. On reconnecting it asks to resume after the last event it got (when the
        server gave event ids: a fleet's shared log), so a replica's death loses nothing.
        """
        request = pb.SubscribeRequest(robot_ids=list(robot_ids), kinds=converters.event_kinds_to_proto(kinds))
        seen: deque[tuple[str, str, int]] = deque(maxlen=4096)
        seen_set: set[tuple[str, str, int]] = set()
        backoff = 0.25
        stop = stop or threading.Event()
        while True:
            call = self._stub.SubscribeEvents(request, metadata=self._metadata)
            watcher = threading.Thread(target=_cancel_when_set, args=(stop, call), daemon=True)
            watcher.start()
            try:
                for message in call:
                    backoff = 0.25
                    if message.WhichOneof("kind") == "subscribed":
                        if live is not None:
                            live.set()
                        continue
                    key = (message.robot_id, message.session_id, message.sequence)
                    if key in seen_set:
                        continue
                    if len(seen) == seen.maxlen:
                        seen_set.discard(seen[0])
                    seen.append(key)
                    seen_set.add(key)
                    if message.event_id:
                        request.resume_after = message.event_id
                    yield ReceivedEvent(converters.event_from_proto(message), message.dropped_before, message.event_id)
                if not reconnect or stop.is_set():
                    return
            except grpc.RpcError as error:
                if stop.is_set() or error.code() == grpc.StatusCode.CANCELLED:
                    return
                if not reconnect or error.code() not in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.UNKNOWN):
                    raise
                log.info("event stream lost (%s); reconnecting in %.2f s", error.code().name, backoff)
            finally:
                call.cancel()
                if live is not None:
                    live.clear()
            if stop.wait(backoff):
                return
            backoff = min(2 * backoff, max_backoff_s)

    def subscribe(
        self,
        robot_ids: Iterable[str] = (),
        kinds: Iterable[str] = (),
        *,
        reconnect: bool = True,
        max_backoff_s: float = 5.0,
    ) -> "EventSubscription":
        """``events`` read in a background thread from now on: iterate the result for the events, and
        call its ``wait_live`` before starting what publishes them (no sleeping). Close it (or use it
        as a context manager) to end the stream."""
        return EventSubscription(self, robot_ids, kinds, reconnect=reconnect, max_backoff_s=max_backoff_s)

    def commands(self, robot_id: str, *, stop: threading.Event | None = None) -> Iterator[Command]:
        """Commands sent to ``robot_id`` (for a robot or its bridge), until ``stop`` is set."""
        stop = stop or threading.Event()
        call = self._stub.SubscribeCommands(pb.CommandSubscription(robot_id=robot_id), metadata=self._metadata)
        threading.Thread(target=_cancel_when_set, args=(stop, call), daemon=True).start()
        try:
            for message in call:
                yield converters.command_from_proto(message)
        except grpc.RpcError as error:
            if not (stop.is_set() and error.code() == grpc.StatusCode.CANCELLED):
                raise
        finally:
            call.cancel()


_END = object()


class EventSubscription:
    """One event subscription, read by a thread into a queue (``DigiTactClient.subscribe``).

    Iterating yields ``ReceivedEvent``s until the stream ends or ``close``; an error that ended
    the stream is raised there. ``live`` is set while the server's subscription is live.
    """

    def __init__(self, client: DigiTactClient, robot_ids: Iterable[str], kinds: Iterable[str], **options) -> None:
        self.live = threading.Event()
        self._stop = threading.Event()
        self._queue: queue.Queue = queue.Queue()
        self._args = (list(robot_ids), list(kinds))
        self._thread = threading.Thread(target=self._run, args=(client, options), daemon=True)
        self._thread.start()

    def _run(self, client: DigiTactClient, options: dict) -> None:
        try:
            for received in client.events(*self._args, stop=self._stop, live=self.live, **options):
                self._queue.put(received)
        except Exception as error:  # raised to the reader, in its thread
            self._queue.put(error)
        finally:
            self._queue.put(_END)

    def wait_live(self, timeout_s: float = 10.0) -> bool:
        """Waits until the server says the subscription is live; False if it did not within
        ``timeout_s`` (a server that does not send ``subscribed``, or one that is not up)."""
        return self.live.wait(timeout_s)

    def get(self, timeout_s: float | None = None) -> ReceivedEvent | None:
        """The next event, or None when none came within ``timeout_s`` or the stream has ended."""
        try:
            item = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None
        if item is _END:
            self._queue.put(_END)  # every later read ends too
            return None
        if isinstance(item, Exception):
            self._queue.put(_END)
            raise item
        return item

    def __iter__(self) -> Iterator[ReceivedEvent]:
        while (item := self.get()) is not None:
            yield item

    def close(self, timeout_s: float = 5.0) -> None:
        """Ends the stream and its thread."""
        self._stop.set()
        self._thread.join(timeout_s)

    def __enter__(self) -> "EventSubscription":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _cancel_when_set(stop: threading.Event, call) -> None:
    while not stop.wait(0.2):
        if call.done():
            return
    call.cancel()
