"""Motion commands relayed from task clients to robots: one bounded queue per robot that subscribed."""

import threading
from collections import deque
from collections.abc import Callable

from digitact.service.core.errors import AlreadyExistsError, NotFoundError, ResourceExhaustedError
from digitact_client.commands import COMMAND_KINDS, COMMAND_STATES, Command, CommandStatus

__all__ = ["COMMAND_KINDS", "COMMAND_STATES", "Command", "CommandInbox", "CommandRouter", "CommandStatus"]


class CommandInbox:
    """The commands waiting for one robot."""

    def __init__(self, robot_id: str, size: int) -> None:
        self.robot_id = robot_id
        self.size = size
        self.closed = False
        self._queue: deque[Command] = deque()
        self._ready = threading.Condition()
        self.on_ready: Callable[[], None] | None = None
        """Called (from the sending thread) after each put and on close: an asyncio reader's wake-up."""

    def put(self, command: Command) -> None:
        """Queues ``command``; ResourceExhaustedError when the robot has not read ``size`` of them."""
        with self._ready:
            if len(self._queue) >= self.size:
                raise ResourceExhaustedError(f"robot_id: {self.robot_id!r} has {self.size} unread commands")
            self._queue.append(command)
            self._ready.notify()
        if self.on_ready is not None:
            self.on_ready()

    def get(self, timeout: float | None = None) -> Command | None:
        """The next command; None on timeout or once closed."""
        with self._ready:
            if not self._queue and not self.closed:
                self._ready.wait(timeout)
            return self._queue.popleft() if self._queue else None

    def close(self) -> None:
        with self._ready:
            self.closed = True
            self._ready.notify_all()
        if self.on_ready is not None:
            self.on_ready()


class CommandRouter:
    """Robots' command inboxes by robot id; ``send`` refuses when the robot has none or it is full."""

    def __init__(self, *, queue_size: int, max_inboxes: int = 64) -> None:
        self._queue_size = queue_size
        self._max = max_inboxes
        self._inboxes: dict[str, CommandInbox] = {}
        self._lock = threading.Lock()

    def open(self, robot_id: str) -> CommandInbox:
        with self._lock:
            if robot_id in self._inboxes:
                raise AlreadyExistsError(f"robot_id: {robot_id!r} already has a command subscription")
            if len(self._inboxes) >= self._max:
                raise ResourceExhaustedError(
                    f"max_command_subscriptions: {self._max} command subscriptions are open, the limit of this server"
                )
            inbox = self._inboxes[robot_id] = CommandInbox(robot_id, self._queue_size)
        return inbox

    def close(self, inbox: CommandInbox) -> None:
        inbox.close()
        with self._lock:
            if self._inboxes.get(inbox.robot_id) is inbox:
                del self._inboxes[inbox.robot_id]

    def send(self, command: Command) -> None:
        with self._lock:
            inbox = self._inboxes.get(command.robot_id)
        if inbox is None:
            raise NotFoundError(f"robot_id: {command.robot_id!r} has no command subscription")
        inbox.put(command)

    def close_all(self) -> None:
        with self._lock:
            inboxes, self._inboxes = list(self._inboxes.values()), {}
        for inbox in inboxes:
            inbox.close()
