"""Where robot sessions run: one interface, in this process or in session worker processes.

The servicer opens every robot's session through a ``SessionHost`` and feeds it whole RobotState
messages, so it never asks which kind of host it has. ``LocalSessionHost`` runs the chain in the
server process; ``digitact.service.api.workers.SessionWorkers`` runs it in worker processes.
"""

from typing import Protocol

from digitact.service.api.converters import feed_message
from digitact.service.core.commands import CommandStatus
from digitact.service.core.core import DigiTactCore
from digitact.service.core.session import RobotSession
from digitact_client.generated import digitact_pb2 as pb

__all__ = ["HostedSession", "LocalSession", "LocalSessionHost", "SessionHost"]


class HostedSession(Protocol):
    """One robot's session, wherever it runs. Calls block (the servicer makes them off its event loop)."""

    robot_id: str
    session_id: str
    reply_mode: str
    computes_in_process: bool
    """True when ``feed_message`` only computes here (it waits on no other process), so the servicer
    may feed a small message on its event loop."""

    @property
    def samples_in(self) -> int: ...

    def feed_message(self, message: pb.RobotState) -> list[pb.WrenchEstimate]:
        """The message's samples through the chain; the estimates its reply mode asks for."""
        ...

    def report_command_status(self, statuses: list[CommandStatus]) -> None: ...

    def close(self, reason: str = "") -> None:
        """Flushes the session's pending events and ends it."""
        ...


class SessionHost(Protocol):
    """Makes sessions; ``DigiTactCore.open_session(..., factory=host.open)`` keeps the id bookkeeping."""

    def open(self, robot_id: str, reply_mode: str) -> HostedSession: ...

    def close(self) -> None:
        """Releases what the host holds (worker processes); sessions are closed before."""
        ...


class LocalSession:
    """A ``RobotSession`` in this process, fed whole messages."""

    computes_in_process = True

    def __init__(self, session: RobotSession) -> None:
        self.session = session
        self.robot_id, self.session_id = session.robot_id, session.session_id

    @property
    def reply_mode(self) -> str:
        return self.session.reply_mode

    @reply_mode.setter
    def reply_mode(self, mode: str) -> None:
        self.session.reply_mode = mode

    @property
    def samples_in(self) -> int:
        return self.session.samples_in

    def feed_message(self, message: pb.RobotState) -> list[pb.WrenchEstimate]:
        return feed_message(self.session, message)

    def report_command_status(self, statuses: list[CommandStatus]) -> None:
        self.session.report_command_status(statuses)

    def close(self, reason: str = "") -> None:
        self.session.close(reason)


class LocalSessionHost:
    """Sessions in the server process, sharing the core's models."""

    def __init__(self, core: DigiTactCore) -> None:
        self._core = core

    def open(self, robot_id: str, reply_mode: str) -> LocalSession:
        return LocalSession(self._core.new_local_session(robot_id))

    def close(self) -> None:
        pass
