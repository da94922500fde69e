"""Motion commands a task client sends a robot, and the statuses the robot reports back."""

from dataclasses import dataclass

__all__ = ["COMMAND_KINDS", "COMMAND_STATES", "Command", "CommandStatus"]

COMMAND_KINDS = ("move_to", "stop", "resume", "cancel")
COMMAND_STATES = ("accepted", "running", "paused", "done", "failed", "cancelled")


@dataclass(frozen=True)
class Command:
    """A motion command for one robot."""

    robot_id: str
    command_id: str
    kind: str
    q: tuple[float, ...] = ()
    duration_s: float = 0.0
    label: str = ""


@dataclass(frozen=True)
class CommandStatus:
    """What a robot reported about a command."""

    command_id: str
    state: str
    detail: str = ""
