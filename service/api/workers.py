"""Robot sessions in worker processes: many robots' per-sample chains on more than one core.

One Python process runs one interpreter at a time, and at 1 kHz per robot the per-sample chain is
most of the server's work, so a server with ``session_workers`` > 0 runs each robot's session in one
of that many worker processes (the least loaded when the robot connects). The server process keeps
gRPC, the event hub, commands and Classify; per message it passes the serialized RobotState to the
robot's worker and gets the serialized estimates and the events that came due back.
"""

import dataclasses
import gc
import logging
import multiprocessing
import threading

from digitact.service.api.converters import feed_message, sample_count
from digitact.service.core.config import EventsConfig, ServiceConfig
from digitact.service.core.errors import DomainError, UnavailableError
from digitact.service.core.fanout import EventHub
from digitact_client.generated import digitact_pb2 as pb

__all__ = ["RemoteSession", "SessionWorkers"]

log = logging.getLogger("digitact.service")


def _worker_main(conn, config: ServiceConfig) -> None:
    """A worker: its own core (models loaded once), sessions by robot id, one request at a time."""
    from digitact.service.core.core import DigiTactCore  # in the child, after spawn

    # The worker's events go back to the server, which publishes them on its own hub (embedded or redis):
    # a worker's own redis hub would read the whole fleet's events back and have them published again.
    core = DigiTactCore(dataclasses.replace(config, events=EventsConfig()))
    outbox = core.hub.subscribe()  # every event the sessions here publish goes back to the server
    sessions = {}
    gc.collect()
    gc.freeze()
    conn.send(("ready", None, []))

    def drain():
        events = []
        while (item := outbox.get(0)) is not None:
            events.append(item[0])
        return events

    while True:
        try:
            op, args = conn.recv()
        except EOFError:
            return
        try:
            result = None
            if op == "open":
                robot_id, reply_mode = args
                session = core.open_session(robot_id, reply_mode)
                sessions[robot_id] = session
                result = session.session_id
            elif op == "feed":
                robot_id, data = args
                message = pb.RobotState.FromString(data)
                result = [reply.SerializeToString() for reply in feed_message(sessions[robot_id], message)]
            elif op == "status":
                robot_id, statuses = args
                sessions[robot_id].report_command_status(statuses)
            elif op == "close":
                robot_id, reason = args
                core.close_session(sessions.pop(robot_id), reason)
            elif op == "stop":
                conn.send(("ok", None, drain()))
                return
            conn.send(("ok", result, drain()))
        except DomainError as error:
            conn.send(("error", error, drain()))
        except Exception as error:  # reported to the server; the worker goes on
            conn.send(("error", RuntimeError(f"{type(error).__name__}: {error}"), drain()))


class SessionWorkers:
    """The worker processes and which robot runs where."""

    def __init__(self, config: ServiceConfig, count: int, hub: EventHub, *, start_timeout_s: float = 180.0) -> None:
        context = multiprocessing.get_context("spawn")  # no fork: the server process holds threads
        self._hub = hub
        self._connections, self._processes, self._locks = [], [], []
        self._load = [0] * count
        self._choose = threading.Lock()
        for i in range(count):
            parent, child = context.Pipe()
            process = context.Process(target=_worker_main, args=(child, config), name=f"digitact-sessions-{i}")
            process.daemon = True
            process.start()
            self._connections.append(parent)
            self._processes.append(process)
            self._locks.append(threading.Lock())
        for i, connection in enumerate(self._connections):
            try:
                if not connection.poll(start_timeout_s):
                    raise RuntimeError(f"session worker {i} did not start within {start_timeout_s:.0f} s")
                connection.recv()
            except EOFError:
                raise RuntimeError(f"session worker {i} exited while starting (see its error above)") from None
        log.info("session workers ready", extra={"workers": count})

    def call(self, worker: int, op: str, *args):
        """Runs ``op`` in ``worker``; publishes the events it returns; raises what it raised."""
        with self._locks[worker]:
            try:
                self._connections[worker].send((op, args))
                status, result, events = self._connections[worker].recv()
            except (EOFError, OSError, BrokenPipeError) as error:
                raise UnavailableError(f"session worker {worker} is gone ({error!r})") from error
        for event in events:
            self._hub.publish(event.robot_id, event.session_id, event.sequence, event.kind, event.payload)
        if status == "error":
            raise result
        return result

    def open(self, robot_id: str, reply_mode: str) -> "RemoteSession":
        with self._choose:
            worker = min(range(len(self._load)), key=self._load.__getitem__)
            self._load[worker] += 1
        try:
            session_id = self.call(worker, "open", robot_id, reply_mode)
        except BaseException:
            with self._choose:
                self._load[worker] -= 1
            raise
        return RemoteSession(self, worker, robot_id, session_id)

    def released(self, worker: int) -> None:
        with self._choose:
            self._load[worker] -= 1

    def close(self) -> None:
        for worker in range(len(self._connections)):
            try:
                self.call(worker, "stop")
            except Exception:  # stopping anyway
                pass
        for process in self._processes:
            process.join(5)
            if process.is_alive():
                process.kill()


class RemoteSession:
    """A robot's session living in a worker; what the servicer and the core need of a session."""

    computes_in_process = False  # every call waits on the worker's reply

    def __init__(self, workers: SessionWorkers, worker: int, robot_id: str, session_id: str) -> None:
        self._workers, self._worker = workers, worker
        self.robot_id, self.session_id = robot_id, session_id
        self.samples_in = 0

    def feed_message(self, message: pb.RobotState) -> list[pb.WrenchEstimate]:
        """The message's estimates (as the reply mode asks), computed in the worker."""
        replies = self._workers.call(self._worker, "feed", self.robot_id, message.SerializeToString())
        self.samples_in += sample_count(message)
        return [pb.WrenchEstimate.FromString(data) for data in replies]

    def report_command_status(self, statuses) -> None:
        self._workers.call(self._worker, "status", self.robot_id, statuses)

    def close(self, reason: str = "") -> None:
        try:
            self._workers.call(self._worker, "close", self.robot_id, reason)
        finally:
            self._workers.released(self._worker)
