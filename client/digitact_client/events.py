"""The events a DigiTact server publishes, as plain values (what ``DigiTactClient.events`` yields).

The server's recognizer reports digits, numbers and touches; its sessions report robots connecting
and leaving; robots report command statuses (``digitact_client.commands``). Each reaches a
subscriber as a ``PublishedEvent`` whose ``kind`` names the payload's type.
"""

from dataclasses import dataclass

from digitact_client.commands import CommandStatus

__all__ = [
    "EVENT_KINDS",
    "NO_CONTACT",
    "PAD_CONTACT",
    "DigitEvent",
    "Event",
    "NumberEvent",
    "PublishedEvent",
    "RobotConnection",
    "TouchEvent",
]

EVENT_KINDS = ("digit", "number", "touch", "command_status", "robot")

NO_CONTACT = -1
"""Link number when nothing touches the robot."""
PAD_CONTACT = 8
"""Link number of a touch on the pad; arm links are 1..7 (iiwa_link_j), so the pad is one past the last."""


@dataclass(frozen=True)
class DigitEvent:
    """A digit drawn on the pad, reported at lift-off."""

    t_start: float
    t_end: float
    digit: int
    confidence: float
    probabilities: tuple[float, ...]
    rejected: bool

    def as_dict(self) -> dict:
        return {
            "t_start": self.t_start,
            "t_end": self.t_end,
            "digit": self.digit,
            "confidence": self.confidence,
            "probabilities": list(self.probabilities),
            "rejected": self.rejected,
        }


@dataclass(frozen=True)
class NumberEvent:
    """Several digits drawn with short pauses, in order."""

    t_start: float
    t_end: float
    digits: tuple[int, ...]
    confidence: float
    """The lowest of its digits' confidences."""

    @property
    def value(self) -> str:
        return "".join(str(d) for d in self.digits)

    def as_dict(self) -> dict:
        return {
            "t_start": self.t_start,
            "t_end": self.t_end,
            "number": self.value,
            "digits": list(self.digits),
            "confidence": self.confidence,
        }


@dataclass(frozen=True)
class TouchEvent:
    """A touch that is not a digit: kind ``arm_tap``, ``arm_double_tap``, ``arm_push`` or ``pad_tap``;
    with the server's ``report_contacts`` also ``contact_start`` (link -1 when not yet known) and
    ``contact_end``."""

    t_start: float
    t_end: float
    kind: str
    link: int

    def as_dict(self) -> dict:
        return {"t_start": self.t_start, "t_end": self.t_end, "kind": self.kind, "link": self.link}


@dataclass(frozen=True)
class RobotConnection:
    """A robot stream began (connected) or ended (with the reason, empty when it ended cleanly)."""

    connected: bool
    reason: str = ""


Event = DigitEvent | NumberEvent | TouchEvent
"""What the recognizer reports."""


@dataclass(frozen=True, slots=True)
class PublishedEvent:
    """An event as subscribers get it."""

    robot_id: str
    session_id: str
    """The robot's stream this came from (a new one on each connect)."""
    sequence: int
    """Per stream, from 1."""
    kind: str
    """One of EVENT_KINDS."""
    payload: DigitEvent | NumberEvent | TouchEvent | CommandStatus | RobotConnection
    published_at: float
    """Server wall-clock time [s since the epoch]."""
