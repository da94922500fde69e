"""The events a DigiTact server publishes, as plain values (what ``DigiTactClient.events`` yields).

The server's recognizer reports digits, numbers and touches; its sessions report robots connecting
and leaving, and estimator resets; robots report command statuses (``digitact_client.commands``).
Each reaches a subscriber as a ``PublishedEvent`` whose ``kind`` names the payload's type.

Places are link numbers in Python: ``NO_CONTACT`` (-1), ``UNKNOWN_CONTACT`` (0), an arm link 1..7
(iiwa_link_N) or ``PAD_CONTACT`` (8); on the wire they are the ``ContactPlace`` enum
(``converters.place_to_proto``), and ``place_name`` gives their names.
"""

from dataclasses import dataclass

from digitact_client.commands import CommandStatus

__all__ = [
    "ARM_LINKS",
    "EVENT_KINDS",
    "NO_CONTACT",
    "PAD_CONTACT",
    "UNKNOWN_CONTACT",
    "DigitEvent",
    "EstimatorReset",
    "Event",
    "NumberEvent",
    "PublishedEvent",
    "RobotConnection",
    "TouchEvent",
    "place_name",
]

EVENT_KINDS = ("digit", "number", "touch", "command_status", "robot", "estimator_reset")

NO_CONTACT = -1
"""Link number when nothing touches the robot."""
UNKNOWN_CONTACT = 0
"""Link number of a contact whose place is not known (yet, or the torques could not tell)."""
PAD_CONTACT = 8
"""Link number of a touch on the pad; arm links are 1..7 (iiwa_link_j), so the pad is one past the last."""
ARM_LINKS = range(1, 8)
"""Link numbers of the arm's links (iiwa_link_1 .. iiwa_link_7)."""


def place_name(link: int) -> str:
    """``link``'s place as a name: ``none``, ``unknown``, ``pad`` or ``link_1`` .. ``link_7``."""
    if link == NO_CONTACT:
        return "none"
    if link == UNKNOWN_CONTACT:
        return "unknown"
    if link == PAD_CONTACT:
        return "pad"
    if link in ARM_LINKS:
        return f"link_{link}"
    raise ValueError(f"link {link} is no place (-1 none, 0 unknown, 1..7 an arm link, 8 the pad)")


@dataclass(frozen=True)
class DigitEvent:
    """A digit drawn on the pad, reported at lift-off."""

    t_start: float
    t_end: float
    digit: int
    confidence: float
    probabilities: tuple[float, ...]
    rejected: bool
    reject_reason: str | None = None
    """Why it is rejected: ``"unsure"`` (confidence below the reject threshold) or ``"not a digit"``
    (the model's novelty scorer); None when it is not."""

    def as_dict(self) -> dict:
        return {
            "t_start": self.t_start,
            "t_end": self.t_end,
            "digit": self.digit,
            "confidence": self.confidence,
            "probabilities": list(self.probabilities),
            "rejected": self.rejected,
            "reject_reason": self.reject_reason,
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
    with the server's ``report_contacts`` also ``contact_start`` (link ``UNKNOWN_CONTACT``), then
    ``contact_place`` (where it is, once the torques tell) and ``contact_end``."""

    t_start: float
    t_end: float
    kind: str
    link: int
    """Where: an arm link 1..7, ``PAD_CONTACT``, or ``UNKNOWN_CONTACT`` (see the module's doc)."""

    @property
    def place(self) -> str:
        """``link`` as a name (``place_name``)."""
        return place_name(self.link)

    def as_dict(self) -> dict:
        return {"t_start": self.t_start, "t_end": self.t_end, "kind": self.kind, "place": self.place, "link": self.link}


@dataclass(frozen=True)
class RobotConnection:
    """A robot stream began (connected) or ended (with the reason, empty when it ended cleanly)."""

    connected: bool
    reason: str = ""


@dataclass(frozen=True)
class EstimatorReset:
    """The robot's estimator state stopped being finite at ``t`` [s] and was restarted (the
    ``count``-th time on this stream); ``reason`` says why, for people."""

    t: float
    reason: str
    count: int

    def as_dict(self) -> dict:
        return {"t": self.t, "reason": self.reason, "count": self.count}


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
    payload: DigitEvent | NumberEvent | TouchEvent | CommandStatus | RobotConnection | EstimatorReset
    published_at: float
    """Server wall-clock time [s since the epoch]."""
