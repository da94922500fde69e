"""Runs the fruit-delivery task against a DigiTact server: events in, speech and motion commands out."""

import queue
import threading
import time
from dataclasses import dataclass

import grpc

from digitact.clients.speech import Speaker
from digitact.clients.tasks.fruit_delivery import FruitDeliveryConfig, FruitDeliveryTask, Say, SendCommand, Transition
from digitact_client import DigiTactClient
from digitact_client.events import DigitEvent, RobotConnection

__all__ = ["FruitDemo", "FruitDemoResult"]


@dataclass
class FruitDemoResult:
    transitions: list[Transition]
    digits: list[DigitEvent]
    finished_tasks: list[str]
    ended_because: str


class FruitDemo:
    """The task client: subscribes to one robot's events and carries out the task's actions."""

    def __init__(
        self,
        client: DigiTactClient,
        config: FruitDeliveryConfig,
        *,
        speaker: Speaker | None = None,
        printer=print,
    ) -> None:
        self.client = client
        self.task = FruitDeliveryTask(config)
        self.speaker = speaker or Speaker(printer=printer)
        self.print = printer
        self.stop = threading.Event()
        self.live = threading.Event()
        """Set once the task's event subscription is live (start the robot after it)."""
        self._events: queue.Queue = queue.Queue()
        self._started = time.monotonic()

    def run(self, *, tasks: int = 1, timeout_s: float = 300.0) -> FruitDemoResult:
        """Runs until ``tasks`` deliveries are done, the robot leaves, ``stop`` is set or the timeout."""
        listener = threading.Thread(target=self._listen, name="fruit-demo-events", daemon=True)
        listener.start()
        self.print(f"[{self._clock():6.2f} s] state: {self.task.state} (waiting for a digit)")
        deadline = time.monotonic() + timeout_s
        reason = "timeout"
        try:
            while not self.stop.is_set() and time.monotonic() < deadline:
                try:
                    item = self._events.get(timeout=0.05)
                except queue.Empty:
                    item = None
                now = time.monotonic()
                if isinstance(item, Exception):
                    reason = f"event stream failed: {item}"
                    break
                if item is not None:
                    payload = item.payload
                    if isinstance(payload, RobotConnection) and not payload.connected:
                        reason = "robot disconnected"
                        break
                    if isinstance(payload, DigitEvent):
                        verdict = "rejected" if payload.rejected else "accepted"
                        self.print(
                            f"[{self._clock():6.2f} s] digit {payload.digit} recognised "
                            f"(confidence {payload.confidence:.1%}, {verdict})"
                        )
                    self._carry_out(self.task.on_event(payload, now))
                self._carry_out(self.task.on_time(now))
                if len(self.task.finished_tasks) >= tasks:
                    reason = "done"
                    break
        finally:
            self.stop.set()
        return FruitDemoResult(
            list(self.task.transitions), list(self.task.digits), list(self.task.finished_tasks), reason
        )

    def _listen(self) -> None:
        robot = self.task.config.robot_id
        try:
            kinds = ["digit", "touch", "command_status", "robot"]
            events = self.client.events([robot], kinds, stop=self.stop, live=self.live)
            for received in events:
                self._events.put(received)
        except grpc.RpcError as error:
            self._events.put(error)

    def _carry_out(self, actions: list) -> None:
        # The transition is printed first, then what is said and done on entering the new state.
        for action in sorted(actions, key=lambda action: not isinstance(action, Transition)):
            if isinstance(action, Transition):
                self.print(f"[{self._clock():6.2f} s] transition {action}")
            elif isinstance(action, Say):
                self.speaker.say(action.text)
            elif isinstance(action, SendCommand):
                try:
                    self.client.send_command(action.command)
                except grpc.RpcError as error:
                    self.print(f"  command {action.command.kind} failed: {error.code().name}: {error.details()}")

    def _clock(self) -> float:
        return time.monotonic() - self._started
