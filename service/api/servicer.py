"""The DigiTact servicer on grpc.aio: convert → call the core → convert, and map errors.

Open streams hold no thread: each waits on the server's event loop. What takes long or may block
(a big block's chain, a session worker's reply, opening and closing sessions, Classify) runs in the
servicer's thread pools; one call at a time per robot stream, so a robot's messages keep their order,
and the loop stays free for health checks, unary calls and new streams however many are open. A
small message to a session in this process (≤ ``inline_samples``, a few ms at most) is fed on the
loop itself: the hop to a thread and back costs more than its chain.
"""

import asyncio
import functools
import logging
import time
from collections.abc import AsyncIterator
from concurrent.futures import Future, ThreadPoolExecutor

import grpc

from digitact.service.api import converters
from digitact.service.api.errors import status_for
from digitact.service.api.hosts import HostedSession, SessionHost
from digitact.service.api.metrics import ServiceMetrics
from digitact.service.core.core import DigiTactCore
from digitact.service.core.errors import InvalidArgumentError, UnavailableError
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc

__all__ = ["DigiTactServicer", "queue_items", "read_ahead"]

log = logging.getLogger("digitact.service")

CANCEL_GRACE_S = 0.1
"""How long a robot stream that ended waits to learn whether it was cancelled [s]."""


async def _settle(context: grpc.aio.ServicerContext) -> None:
    ended = asyncio.Event()
    context.add_done_callback(lambda _: ended.set())
    try:
        await asyncio.wait_for(ended.wait(), CANCEL_GRACE_S)
    except TimeoutError:
        pass


async def _fail(context: grpc.aio.ServicerContext, error: Exception, method: str) -> None:
    code = status_for(error)
    if code == grpc.StatusCode.INTERNAL:
        log.exception("internal error in %s", method, exc_info=error)
        await context.abort(code, f"internal error ({type(error).__name__}); see the server log")
    await context.abort(code, str(error))


def unary(method):
    """Maps the core's errors to status codes for a unary method (a coroutine)."""

    @functools.wraps(method)
    async def wrapper(self, request, context):
        try:
            return await method(self, request, context)
        except Exception as error:
            failure = error
        await _fail(context, failure, method.__name__)

    return wrapper


def streaming(method):
    """Maps the core's errors to status codes for a server-streaming method (an async generator)."""

    @functools.wraps(method)
    async def wrapper(self, request, context):
        replies = method(self, request, context)
        try:
            async for reply in replies:
                yield reply
            return
        except Exception as error:
            failure = error
        finally:
            # Close the method's generator now (its finally releases the session or subscription), not
            # whenever the collector finds it.
            await replies.aclose()
        await _fail(context, failure, method.__name__)

    return wrapper


async def queue_items(queue, context: grpc.aio.ServicerContext) -> AsyncIterator:
    """What a core queue (event subscription, command inbox) hands out, awaited on the event loop.

    The queue's ``on_ready`` hook, called from whichever thread puts or closes, wakes this reader. Once
    the queue is closed and drained it ends, with UnavailableError if the client is still there (the
    server closed it: shutting down).
    """
    loop = asyncio.get_running_loop()
    ready = asyncio.Event()

    def wake() -> None:
        try:
            loop.call_soon_threadsafe(ready.set)
        except RuntimeError:  # the loop has stopped: nobody is waiting any more
            pass

    queue.on_ready = wake
    try:
        while True:
            ready.clear()  # before looking, so a put after the look still wakes the wait below
            item = queue.get(0)
            if item is not None:
                yield item
                continue
            if queue.closed:
                if not context.done():
                    raise UnavailableError("the server is shutting down; reconnect to another or later")
                return
            await ready.wait()
    finally:
        queue.on_ready = None


READ_AHEAD = 16
"""Messages of one robot stream read ahead of the one being fed (then gRPC's flow control holds the robot)."""


async def read_ahead(requests: AsyncIterator, limit: int = READ_AHEAD) -> AsyncIterator:
    """The messages of a request stream, read by a task of their own up to ``limit`` ahead of the caller.

    A stream's handler feeds a message, then waits for its reply to be written, then asks gRPC for the
    next message, which takes it ~0.8 ms more to hand over under load: ~2 ms a message, so a robot that
    sends one sample a millisecond (the ``flush`` hint, while a touch ends) fell up to 27 ms behind
    (p99; 9 ms at the median; benchmarks/digit_latency.py). Read ahead, the next message is there when
    the handler asks. However the reading ends (the stream's end, its error, a cancel), the caller gets
    the messages read before it, then the end or the error.
    """
    inbox: asyncio.Queue = asyncio.Queue()  # unbounded: the reader's own wait below keeps it to ``limit``
    room = asyncio.Event()
    end = object()

    async def read() -> None:
        async for message in requests:
            inbox.put_nowait(message)
            while inbox.qsize() >= limit:
                room.clear()
                await room.wait()

    def finished(task: asyncio.Task) -> None:
        if task.cancelled():
            inbox.put_nowait(asyncio.CancelledError())
        else:
            inbox.put_nowait(task.exception() or end)

    reader = asyncio.ensure_future(read())
    reader.add_done_callback(finished)
    try:
        while True:
            item = await inbox.get()
            room.set()
            if item is end:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        reader.cancel()


class DigiTactServicer(digitact_pb2_grpc.DigiTactServicer):
    """Serves one DigiTactCore; until ``attach`` every call gets UNAVAILABLE."""

    def __init__(
        self, metrics: ServiceMetrics | None = None, *, chain_threads: int = 4, inline_samples: int = 50
    ) -> None:
        """``chain_threads`` 0: robots' messages are fed on the event loop itself (no thread hop, ~10 % less
        CPU per sample, but a slow call delays every stream); sessions still open and close in a thread.
        Otherwise a message of at most ``inline_samples`` samples to a session that computes in this
        process is fed on the loop, larger ones in the threads (``ServerConfig.inline_samples``)."""
        self.core: DigiTactCore | None = None
        self.host: SessionHost | None = None
        self.metrics = metrics or ServiceMetrics()
        self._feed_on_loop = chain_threads == 0
        self._inline_samples = inline_samples
        self._chains = ThreadPoolExecutor(
            max(1, chain_threads), thread_name_prefix="digitact-chain", initializer=self._warm_up_thread
        )
        # Classify gets its own thread so a busy fleet of robots cannot queue it.
        self._unary = ThreadPoolExecutor(1, thread_name_prefix="digitact-classify", initializer=self._warm_up_thread)

    def _warm_up_thread(self) -> None:
        # A pool thread's first inference, here rather than on a robot's digit (DigiTactCore.warm_up).
        core = self.core
        if core is not None:
            try:
                core.warm_up()
            except Exception:  # only a slower first digit: never a broken pool
                log.exception("warming up a pool thread failed")

    def attach(self, core: DigiTactCore, host: SessionHost) -> None:
        """Starts serving ``core``, its robot sessions made by ``host``."""
        self.host = host
        self.core = core
        # Classify's thread (and its warm-up) start now, not on the first Classify call.
        self._unary.submit(lambda: None)

    def close(self) -> None:
        """Waits for the chain work still queued (session closes) and stops the pools."""
        self._chains.shutdown(wait=True)
        self._unary.shutdown(wait=True)

    def _core(self) -> DigiTactCore:
        core = self.core
        if core is None:
            raise UnavailableError("the service is still loading its models; retry shortly")
        return core

    def _feed(self, session: HostedSession, message: pb.RobotState) -> list[pb.WrenchEstimate]:
        started, cpu_started = time.perf_counter(), time.thread_time()
        try:
            replies = session.feed_message(message)
        except InvalidArgumentError:
            self.metrics.observe_bad_message()
            raise
        self.metrics.observe_message(
            converters.sample_count(message), time.perf_counter() - started, time.thread_time() - cpu_started
        )
        return replies

    @streaming
    async def StreamRobotState(self, request_iterator, context):
        core = self._core()
        host = self.host
        session: HostedSession | None = None
        opening: Future | None = None  # the open_session call, until it has answered
        last: Future | None = None  # the latest call made for this stream
        reason = ""
        try:
            async for message in read_ahead(request_iterator):
                if session is None:
                    reply_mode = converters.reply_mode_from_proto(message.reply)
                    opening = last = self._chains.submit(
                        core.open_session, message.robot_id, reply_mode, factory=host.open
                    )
                    session = await asyncio.wrap_future(opening)
                    opening = None
                    log.info("robot connected", extra={"robot_id": session.robot_id, "peer": context.peer()})
                elif message.robot_id and message.robot_id != session.robot_id:
                    raise InvalidArgumentError(
                        "robot_id", f"{message.robot_id!r} on a stream opened as {session.robot_id!r}"
                    )
                if message.command_status:
                    statuses = [
                        converters.command_status_from_proto(status, f"command_status[{i}]")
                        for i, status in enumerate(message.command_status)
                    ]
                    last = self._chains.submit(session.report_command_status, statuses)
                    await asyncio.wrap_future(last)
                    if converters.sample_count(message) == 0:
                        continue
                if self._feed_on_loop or (
                    session.computes_in_process and converters.sample_count(message) <= self._inline_samples
                ):
                    replies = self._feed(session, message)
                else:
                    last = self._chains.submit(self._feed, session, message)
                    replies = await asyncio.wrap_future(last)
                for reply in replies:
                    yield reply
            # A cancel can reach the request stream as its plain end and the RPC's cancellation a moment
            # later: give it that moment before taking the end for a clean one.
            await _settle(context)
            if context.cancelled():
                reason = "client went away"
        except asyncio.CancelledError:
            # The client cancelled or its connection dropped: nobody is left to tell.
            reason = "client went away"
            raise
        except Exception as error:
            reason = str(error) or type(error).__name__
            raise
        finally:
            if session is not None or opening is not None:
                # The pool runs the close after this stream's last call (which it waits for), so nothing of
                # the session runs twice at once. Awaited before the stream's status goes out, so a robot
                # that reconnects on it finds its id free; shielded, so a second cancel cannot stop it.
                closing = self._chains.submit(self._end_stream, core, session, opening, last, reason)
                await asyncio.shield(asyncio.wrap_future(closing))

    def _end_stream(
        self,
        core: DigiTactCore,
        session: HostedSession | None,
        opening: Future | None,
        last: Future | None,
        reason: str,
    ) -> None:
        if last is not None:
            try:
                last.result()
            except Exception:  # the stream's own error: already answered
                pass
        if session is None and opening is not None:
            # Cancelled while the session was opening: close what was opened.
            try:
                session = opening.result()
            except Exception:
                return
        if session is None:
            return
        try:
            core.close_session(session, reason)
        except Exception:  # the robot's id is free again either way (close_session's finally)
            log.exception("closing the session of robot %s failed", session.robot_id)
        log.info(
            "robot disconnected",
            extra={"robot_id": session.robot_id, "samples": session.samples_in, "reason": reason or "done"},
        )

    @streaming
    async def SubscribeEvents(self, request, context):
        core = self._core()
        kinds = converters.event_kinds_from_proto(request.kinds)
        subscription = core.subscribe(list(request.robot_ids), kinds, request.resume_after)
        try:
            # The subscription is live from here: a client may start its robot's stream on this message.
            yield converters.subscribed_to_proto(list(request.robot_ids), kinds)
            async for item in queue_items(subscription, context):
                yield converters.event_to_proto(*item)
        finally:
            core.unsubscribe(subscription)

    @unary
    async def Classify(self, request, context):
        core = self._core()
        classified = self._unary.submit(core.classify, list(request.channels), request.values, request.t)
        result = await asyncio.wrap_future(classified)
        return converters.classification_to_proto(result)

    @unary
    async def GetInfo(self, request, context):
        return converters.info_to_proto(self._core().info())

    @unary
    async def SendCommand(self, request, context):
        self._core().send_command(converters.command_from_proto(request))
        return pb.SendCommandReply(delivered=True)

    @streaming
    async def SubscribeCommands(self, request, context):
        core = self._core()
        inbox = core.open_command_inbox(request.robot_id)
        try:
            async for command in queue_items(inbox, context):
                yield converters.command_to_proto(command)
        finally:
            core.close_command_inbox(inbox)
