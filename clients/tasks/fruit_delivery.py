"""The paper's fruit-delivery task as a state machine (task_state_machine.png), free of any transport.

States: Idle → Digit detection (with its safety layer) → Motion ⇄ Stop. The
numbered transitions are the figure's:

1. Idle → Digit detection: a touch is detected.
2. Digit detection → Idle: no (confirming) touch within ``confirm_window_s``.
3. Digit detection → Motion: the digit is confirmed by a touch on the robot (task command).
4. Motion → Idle: the robot's task is finished.
5. Motion → Stop: contact on the robot arm.
6. Stop → Motion: a double tap on the arm within ``resume_window_s``.
7. Stop → Idle: no double tap within ``resume_window_s``.

Inside Digit detection: a digit below the confidence threshold (rejected) or
with no task asks the user to draw again; a good one is said aloud with a
request to confirm by touching the robot.

``FruitDeliveryTask.on_event`` and ``on_time`` take events and the clock and
return what to do (say, send a command) and the transitions taken; the runner
(fruit_demo.py) carries those out. Tests drive it with plain values.
"""

from dataclasses import dataclass, field

import numpy as np

from digitact_client.commands import Command, CommandStatus
from digitact_client.events import ARM_LINKS, DigitEvent, TouchEvent

__all__ = [
    "FRUITS",
    "FruitDeliveryConfig",
    "FruitDeliveryTask",
    "Say",
    "SendCommand",
    "State",
    "Transition",
]

FRUITS = {1: "apple", 2: "orange", 3: "lemon"}
# Where each fruit is, as joint offsets from the delivery (home) pose [rad]: the arm turns about
# its base and reaches a little, leaving the space above the pad (where the user's hand is) free.
FRUIT_OFFSETS_RAD = {
    1: (0.7, 0.15, 0.0, 0.15, 0.0, -0.1, 0.0),
    2: (0.4, 0.2, 0.0, 0.25, 0.0, -0.15, 0.0),
    3: (-0.7, 0.15, 0.0, 0.15, 0.0, -0.1, 0.0),
}


class State:
    IDLE = "Idle"
    DIGIT_DETECTION = "Digit detection"
    MOTION = "Motion"
    STOP = "Stop"


TRANSITION_REASONS = {
    1: "touch detected",
    2: "no touch detected over threshold time",
    3: "task command",
    4: "robot task finished",
    5: "detected contact on the robot arm",
    6: "double tap detected on robot arm within threshold time",
    7: "no double tap detected on robot arm over threshold time",
}


@dataclass(frozen=True)
class Transition:
    number: int
    source: str
    target: str
    at: float

    def __str__(self) -> str:
        return f"[{self.number}] {self.source} -> {self.target} ({TRANSITION_REASONS[self.number]})"


@dataclass(frozen=True)
class Say:
    text: str


@dataclass(frozen=True)
class SendCommand:
    command: Command


@dataclass
class FruitDeliveryConfig:
    """The task's thresholds and where things are."""

    robot_id: str = "sim-robot"
    home_q: tuple[float, ...] = ()
    """Delivery pose [rad] (where the user stands); the fruit poses are offsets from it."""
    digit_window_s: float = 10.0
    """After a touch, how long to wait for a digit before going back to Idle [s]."""
    confirm_window_s: float = 8.0
    """How long to wait for the confirming touch [s] (transition 2 after it)."""
    resume_window_s: float = 10.0
    """How long a stopped task waits for a double tap [s] (transition 7 after it)."""
    move_s: float = 3.0
    """Duration of each leg of the fetch [s]."""
    fruit_offsets_rad: dict[int, tuple[float, ...]] = field(default_factory=lambda: dict(FRUIT_OFFSETS_RAD))


class FruitDeliveryTask:
    """See the module docstring. Times are seconds on one monotonic clock chosen by the caller."""

    def __init__(self, config: FruitDeliveryConfig) -> None:
        if len(config.home_q) != 7:
            raise ValueError(f"home_q: expected 7 joint angles, got {len(config.home_q)}")
        self.config = config
        self.state = State.IDLE
        self.transitions: list[Transition] = []
        self.digits: list[DigitEvent] = []
        self._deadline: float | None = None
        self._candidate: int | None = None
        self._fruit: int | None = None
        self._leg = ""
        self._task_number = 0
        self.finished_tasks: list[str] = []

    # --- inputs --------------------------------------------------------------------------------

    def on_event(self, payload, now: float) -> list:
        """Reacts to one event payload (DigitEvent, TouchEvent, CommandStatus); returns actions."""
        if isinstance(payload, TouchEvent):
            return self._on_touch(payload, now)
        if isinstance(payload, DigitEvent):
            return self._on_digit(payload, now)
        if isinstance(payload, CommandStatus):
            return self._on_status(payload, now)
        return []

    def on_time(self, now: float) -> list:
        """Expires the waiting windows; call it regularly."""
        if self._deadline is None or now < self._deadline:
            return []
        self._deadline = None
        if self.state == State.DIGIT_DETECTION:
            text = "No confirmation. Cancelled." if self._candidate is not None else "No digit drawn."
            self._candidate = None
            return [Say(text), self._go(2, State.IDLE, now)]
        if self.state == State.STOP:
            actions = [self._command("cancel"), Say("No double tap. Task cancelled."), self._go(7, State.IDLE, now)]
            self._fruit = None
            return actions
        return []

    # --- the states ------------------------------------------------------------------------------

    def _on_touch(self, touch: TouchEvent, now: float) -> list:
        config = self.config
        if self.state == State.IDLE and touch.kind == "contact_start":
            self._deadline = now + config.digit_window_s
            return [self._go(1, State.DIGIT_DETECTION, now)]
        if self.state == State.DIGIT_DETECTION and self._candidate is not None:
            # The confirming touch: any touch on an arm link (or a short one on the pad) once it ends; one
            # whose place the torques could not tell confirms nothing.
            confirms = (touch.kind == "contact_end" and touch.link in ARM_LINKS) or touch.kind == "pad_tap"
            if confirms:
                return self._start_task(now)
        if self.state == State.MOTION and touch.kind == "contact_start":
            self._deadline = now + config.resume_window_s
            return [
                self._command("stop"),
                Say(f"Stopped. Double tap me within {config.resume_window_s:.0f} seconds to go on."),
                self._go(5, State.STOP, now),
            ]
        if self.state == State.STOP and touch.kind == "arm_double_tap":
            self._deadline = None
            return [self._command("resume"), Say("Going on."), self._go(6, State.MOTION, now)]
        return []

    def _on_digit(self, digit: DigitEvent, now: float) -> list:
        if self.state == State.IDLE:
            # The touch's start was missed (e.g. we subscribed late): the digit itself is the touch.
            actions = [self._go(1, State.DIGIT_DETECTION, now)]
        elif self.state == State.DIGIT_DETECTION:
            actions = []
        else:
            return []
        self.digits.append(digit)
        self._deadline = now + self.config.digit_window_s
        if digit.rejected:
            self._candidate = None
            return [*actions, Say(f"I am not sure ({digit.confidence:.0%}). Please draw the digit again.")]
        if digit.digit not in FRUITS:
            self._candidate = None
            return [*actions, Say(f"You drew {digit.digit}. I only know 1, 2 and 3. Please draw again.")]
        self._candidate = digit.digit
        self._deadline = now + self.config.confirm_window_s
        return [*actions, Say(f"You drew {digit.digit}: the {FRUITS[digit.digit]}. Touch me to confirm.")]

    def _start_task(self, now: float) -> list:
        self._fruit, self._candidate = self._candidate, None
        self._deadline = None
        self._task_number += 1
        self._leg = "fetch"
        fruit = FRUITS[self._fruit]
        return [Say(f"Fetching the {fruit}."), self._move(self._leg), self._go(3, State.MOTION, now)]

    def _on_status(self, status: CommandStatus, now: float) -> list:
        if self._fruit is None or status.command_id != self._command_id(self._leg) or status.state != "done":
            return []
        if self.state not in (State.MOTION, State.STOP):
            return []
        if self._leg == "fetch":
            self._leg = "deliver"
            return [Say("Got it. Bringing it to you."), self._move(self._leg)]
        fruit = FRUITS[self._fruit]
        self.finished_tasks.append(fruit)
        self._fruit = None
        return [Say(f"Here is your {fruit}."), self._go(4, State.IDLE, now)]

    # --- helpers ---------------------------------------------------------------------------------

    def _go(self, number: int, target: str, now: float) -> Transition:
        transition = Transition(number, self.state, target, now)
        self.state = target
        self.transitions.append(transition)
        return transition

    def _command_id(self, leg: str) -> str:
        return f"task{self._task_number}-{leg}"

    def _move(self, leg: str) -> SendCommand:
        home = np.asarray(self.config.home_q, float)
        target = home + np.asarray(self.config.fruit_offsets_rad[self._fruit]) if leg == "fetch" else home
        label = f"{leg} the {FRUITS[self._fruit]}"
        return SendCommand(
            Command(
                self.config.robot_id,
                self._command_id(leg),
                "move_to",
                tuple(map(float, target)),
                self.config.move_s,
                label,
            )
        )

    def _command(self, kind: str) -> SendCommand:
        return SendCommand(Command(self.config.robot_id, f"task{self._task_number}-{kind}", kind))
