"""The DigiTact servicer: convert → call the core → convert, and map errors; nothing else lives here."""

import functools
import logging
import threading
import time

import grpc

from digitact.service.api import converters
from digitact.service.api.errors import status_for
from digitact.service.api.metrics import ServiceMetrics
from digitact.service.api.workers import RemoteSession, SessionWorkers
from digitact.service.core.errors import InvalidArgumentError, UnavailableError
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc

__all__ = ["DigiTactServicer"]

log = logging.getLogger("digitact.service")

# How often a waiting stream checks whether its client is still there [s].
POLL_S = 0.25
CANCEL_GRACE_S = 0.1
"""How long a robot stream that ended waits to learn whether it was cancelled [s]."""


def _fail(context: grpc.ServicerContext, error: Exception, method: str) -> None:
    code = status_for(error)
    if code == grpc.StatusCode.INTERNAL:
        log.exception("internal error in %s", method, exc_info=error)
        context.abort(code, f"internal error ({type(error).__name__}); see the server log")
    context.abort(code, str(error))


def unary(method):
    """Maps the core's errors to status codes for a unary method."""

    @functools.wraps(method)
    def wrapper(self, request, context):
        try:
            return method(self, request, context)
        except Exception as error:
            failure = error
        _fail(context, failure, method.__name__)

    return wrapper


def streaming(method):
    """Maps the core's errors to status codes for a server-streaming method (a generator)."""

    @functools.wraps(method)
    def wrapper(self, request, context):
        try:
            yield from method(self, request, context)
            return
        except Exception as error:
            failure = error
        _fail(context, failure, method.__name__)

    return wrapper


class DigiTactServicer(digitact_pb2_grpc.DigiTactServicer):
    """Serves one DigiTactCore; until it is loaded every call gets UNAVAILABLE."""

    def __init__(self, metrics: ServiceMetrics | None = None) -> None:
        self.core = None
        self.workers: SessionWorkers | None = None
        """Session worker processes, when the server runs sessions outside its own process."""
        self.metrics = metrics or ServiceMetrics()

    def _core(self):
        core = self.core
        if core is None:
            raise UnavailableError("the service is still loading its models; retry shortly")
        return core

    @streaming
    def StreamRobotState(self, request_iterator, context):
        core = self._core()
        session, reason = None, ""
        terminated = threading.Event()  # set when the RPC ends: before this handler returns, only by a cancel
        if not context.add_callback(terminated.set):
            terminated.set()  # already over
        try:
            for message in request_iterator:
                if session is None:
                    reply_mode = converters.reply_mode_from_proto(message.reply)
                    factory = self.workers.open if self.workers else None
                    session = core.open_session(message.robot_id, reply_mode, factory=factory)
                    log.info("robot connected", extra={"robot_id": session.robot_id, "peer": context.peer()})
                elif message.robot_id and message.robot_id != session.robot_id:
                    raise InvalidArgumentError(
                        "robot_id", f"{message.robot_id!r} on a stream opened as {session.robot_id!r}"
                    )
                if message.command_status:
                    session.report_command_status(
                        [
                            converters.command_status_from_proto(status, f"command_status[{i}]")
                            for i, status in enumerate(message.command_status)
                        ]
                    )
                    if not message.samples and not message.HasField("block"):
                        continue
                started = time.perf_counter()
                try:
                    if isinstance(session, RemoteSession):
                        replies = session.feed_message(message)
                    else:
                        replies = converters.feed_message(session, message)
                except InvalidArgumentError:
                    self.metrics.observe_bad_message()
                    raise
                self.metrics.observe_message(converters.sample_count(message), time.perf_counter() - started)
                yield from replies
        except grpc.RpcError:
            # The request stream broke under us: the client cancelled or its connection dropped. Nobody is
            # left to tell; end quietly.
            reason = "client went away"
        except Exception as error:
            reason = str(error) or type(error).__name__
            raise
        finally:
            if session is not None:
                # A cancel can reach the request stream as its plain end, the RPC's termination a moment
                # later: give it that moment before taking the end for a clean one.
                if not reason and terminated.wait(CANCEL_GRACE_S):
                    reason = "client went away"
                core.close_session(session, reason)
                log.info(
                    "robot disconnected",
                    extra={"robot_id": session.robot_id, "samples": session.samples_in, "reason": reason or "done"},
                )

    @streaming
    def SubscribeEvents(self, request, context):
        core = self._core()
        subscription = core.subscribe(list(request.robot_ids), converters.event_kinds_from_proto(request.kinds))
        context.add_callback(subscription.close)  # a cancelled client wakes the waiting reader
        try:
            while context.is_active():
                item = subscription.get(timeout=POLL_S)
                if item is None:
                    if subscription.closed and context.is_active():
                        raise UnavailableError("the server is shutting down; reconnect to another or later")
                    continue
                yield converters.event_to_proto(*item)
        finally:
            core.unsubscribe(subscription)

    @unary
    def Classify(self, request, context):
        result = self._core().classify(list(request.channels), request.values, request.t)
        return converters.classification_to_proto(result)

    @unary
    def GetInfo(self, request, context):
        return converters.info_to_proto(self._core().info())

    @unary
    def SendCommand(self, request, context):
        self._core().send_command(converters.command_from_proto(request))
        return pb.SendCommandReply(delivered=True)

    @streaming
    def SubscribeCommands(self, request, context):
        core = self._core()
        inbox = core.open_command_inbox(request.robot_id)
        context.add_callback(inbox.close)
        try:
            while context.is_active():
                command = inbox.get(timeout=POLL_S)
                if command is None:
                    if inbox.closed and context.is_active():
                        raise UnavailableError("the server is shutting down; reconnect to another or later")
                    continue
                yield converters.command_to_proto(command)
        finally:
            core.close_command_inbox(inbox)
