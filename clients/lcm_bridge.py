"""A live bridge between an iiwa on LCM (drake-iiwa-driver, or our simulator) and a DigiTact service.

Each ``lcmt_iiwa_status`` on ``IIWA_STATUS`` is answered at once with one
``lcmt_iiwa_command`` on ``IIWA_COMMAND`` (so commands go at the status rate,
5 ms on a real arm): the joint positions ``CommandedMotion`` makes of the
service's motion commands, always within the joint limits. The statuses go
to the service in blocks (fields mapped as ``service.recordings`` maps an LCM
log), with the commands' progress. The statuses' commanded positions go along
(``q_commanded``): the service reads a commanded motion from them, before the arm moves.

When the service goes away the bridge keeps commanding: the arm brakes within
its acceleration limit to rest and holds there, the motion is reported failed
once the service is back, and the bridge reconnects with backoff. Stopping the
command stream instead would leave drake-iiwa-driver holding the last command
it got, which mid-motion is a stop at once, not within any limit.
"""

import contextlib
import logging
import queue
import threading
import time
from dataclasses import dataclass, field

import grpc
import lcm
import numpy as np

from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.clients.commanded_motion import CommandedMotion
from digitact.clients.lcm_wire import COMMAND_CHANNEL, STATUS_CHANNEL, LcmWireError, command_message, decode_status
from digitact.clients.rate_limiter import JointLimits
from digitact.service.recordings.readers import Messages
from digitact_client.commands import Command, CommandStatus

__all__ = ["BridgeStats", "LcmBridge"]

log = logging.getLogger("digitact.lcm_bridge")

# What the pump thread's motion does once the service is gone (put in the command inbox).
_LOST = object()
# Blocks kept for a service that reads slowly (about 50 s of 10-sample blocks at 200 Hz) before dropping.
_OUTBOX_BLOCKS = 1000


@dataclass
class BridgeStats:
    """What a bridge did so far."""

    statuses: int = 0
    commands_published: int = 0
    samples_sent: int = 0
    service_losses: int = 0
    commands: list[str] = field(default_factory=list)
    """'kind:id' of every command received from the service, in order."""
    problems: list[str] = field(default_factory=list)
    """Warnings about the LCM side (no statuses, foreign messages), newest last."""


class LcmBridge:
    """See the module docstring. ``start`` subscribes and connects; an LcmPump must deliver ``lc``'s messages."""

    def __init__(
        self,
        lc: lcm.LCM,
        client: DigiTactClient,
        robot_id: str,
        limits: JointLimits,
        *,
        position_lower: np.ndarray | None = None,
        position_upper: np.ndarray | None = None,
        no_velocity: bool = False,
        block: int = 10,
        status_channel: str = STATUS_CHANNEL,
        command_channel: str = COMMAND_CHANNEL,
        lcm_url: str = "",
        status_timeout_s: float = 2.0,
        max_backoff_s: float = 5.0,
    ) -> None:
        if block < 1:
            raise ValueError(f"block: must be at least 1, got {block}")
        self.lc = lc
        self.client = client
        self.robot_id = robot_id
        self.limits = limits
        self.position_lower, self.position_upper = position_lower, position_upper
        self.no_velocity = no_velocity
        self.block = block
        self.status_channel, self.command_channel = status_channel, command_channel
        self.lcm_url = lcm_url or "the LCM"
        self.status_timeout_s = status_timeout_s
        self.max_backoff_s = max_backoff_s
        self.stats = BridgeStats()
        self.motion: CommandedMotion | None = None
        self.connected = threading.Event()
        self._closed = threading.Event()
        self._inbox: queue.Queue = queue.Queue()  # service → pump thread: Commands and _LOST
        self._outbox: queue.Queue = queue.Queue(maxsize=_OUTBOX_BLOCKS)  # pump thread → service
        self._unsent: list[CommandStatus] = []  # statuses made while the service was away
        self._lock = threading.Lock()
        self._messages = self._new_block()
        self._flush_hint = False
        """The last reply's flush hint: send samples one by one until a reply comes without it."""
        self._t0_ns: int | None = None
        self._last_stamp_ns = -1
        self._last_status_at = time.monotonic()
        self._heard: set[str] = set()
        self._silent = False
        self._subscriptions: list = []
        self._threads: list[threading.Thread] = []

    # --- life --------------------------------------------------------------------------------

    def start(self) -> "LcmBridge":
        """Subscribes to the status channel and starts connecting to the service."""
        self._subscriptions = [
            self.lc.subscribe(self.status_channel, self._on_status),
            self.lc.subscribe(".*", self._on_any),  # only to name what is heard when the statuses are not
        ]
        self._last_status_at = time.monotonic()
        for target, name in ((self._serve, "lcm-bridge-service"), (self._watch, "lcm-bridge-watch")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        """Sends the samples of the last partial block, ends the service streams and unsubscribes (the
        driver then holds the last command). Stop the LcmPump first, so no status arrives meanwhile."""
        with self._lock:
            if self.connected.is_set() and self._messages.rows:
                batch, self._messages = self._to_batch(self._messages), self._new_block()
                with contextlib.suppress(queue.Full):
                    self._outbox.put_nowait(batch)
                    self.stats.samples_sent += len(batch.t)
        self._closed.set()
        for subscription in self._subscriptions:
            self.lc.unsubscribe(subscription)
        self._subscriptions = []
        for thread in self._threads:
            thread.join(3.0)

    # --- the LCM side (the pump's thread) ------------------------------------------------------

    def _on_any(self, channel: str, data: bytes) -> None:
        if channel not in (self.status_channel, self.command_channel):
            self._heard.add(channel)

    def _on_status(self, channel: str, data: bytes) -> None:
        try:
            msg = decode_status(channel, data)
        except LcmWireError as error:
            self._problem(f"{error}; ignored")
            return
        self._last_status_at = time.monotonic()
        if self._silent:
            self._silent = False
            log.info("%s is back on %s", self.status_channel, self.lcm_url)
        self.stats.statuses += 1
        t = msg.utime * 1e-6
        if self.motion is None:
            self.motion = CommandedMotion(
                np.asarray(msg.joint_position_measured, float),
                t,
                self.limits,
                position_lower=self.position_lower,
                position_upper=self.position_upper,
            )
            log.info("holding the arm at its measured position; commands on %s", self.command_channel)
        statuses = self._apply_inbox(t)
        q, reached = self.motion.step(t)
        self.lc.publish(self.command_channel, command_message(msg.utime, q).encode())
        self.stats.commands_published += 1
        self._send_sample(msg)
        self._send_statuses(statuses + reached)

    def _apply_inbox(self, t: float) -> list[CommandStatus]:
        statuses: list[CommandStatus] = []
        while True:
            try:
                item = self._inbox.get_nowait()
            except queue.Empty:
                return statuses
            if item is _LOST:
                statuses += self.motion.halt(t, "lost the service: the arm was stopped and holds")
                continue
            command: Command = item
            self.stats.commands.append(f"{command.kind}:{command.command_id}")
            log.info("command %s %s %s (status clock %.3f s)", command.kind, command.command_id, command.label, t)
            statuses += self.motion.command(command, t)

    def _send_sample(self, msg) -> None:
        stamp_ns = int(msg.utime) * 1000
        if stamp_ns <= self._last_stamp_ns:
            return  # a status published twice (or a clock step back): the service needs time to advance
        self._last_stamp_ns = stamp_ns
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        if not self.connected.is_set():
            return
        self._messages.add(msg, stamp_ns)
        # After a reply's flush hint (a touch may be ending), each sample goes at once: the digit is
        # known as soon as the samples that settle the touch's end are in, not a block later.
        if len(self._messages.rows) >= self.block or self._flush_hint:
            batch, self._messages = self._to_batch(self._messages), self._new_block()
            try:
                self._outbox.put_nowait(batch)
                self.stats.samples_sent += len(batch.t)
            except queue.Full:
                self._problem("the service reads too slowly: a block of samples was dropped")

    def _send_statuses(self, statuses: list[CommandStatus]) -> None:
        if not statuses:
            return
        with self._lock:
            if self.connected.is_set():
                self._outbox.put(statuses)
            else:
                self._unsent += statuses

    def _new_block(self) -> Messages:
        return Messages(f"channel '{self.status_channel}' (lcmt_iiwa_status)", "lcmt_iiwa_status")

    def _to_batch(self, messages: Messages) -> RobotSampleBatch:
        """A block as the service takes it; the columns are service.recordings' mapping of lcmt_iiwa_status."""
        q, v, tau, tau_ext, q_commanded = (np.asarray([row[k] for row in messages.rows], float) for k in range(5))
        t = (np.asarray(messages.stamp_ns, np.int64) - self._t0_ns) * 1e-9
        # The driver's joint_torque_external (KUKA's own estimate) goes along for passthrough mode, and
        # its joint_position_commanded tells the service a motion runs before the arm shows it (a copy
        # of the measured position, from a driver with no command to report, would tell nothing).
        commanded = None if np.array_equal(q_commanded, q) else q_commanded
        return RobotSampleBatch(t, q, None if self.no_velocity else v, tau, tau_ext, commanded)

    # --- watching the LCM side -----------------------------------------------------------------

    def _watch(self) -> None:
        while not self._closed.wait(0.1):
            silent_for = time.monotonic() - self._last_status_at
            if silent_for > self.status_timeout_s and not self._silent:
                self._silent = True
                heard = ", ".join(sorted(self._heard))
                what = f"heard only: {heard}" if heard else "heard nothing (is the driver running, the URL right?)"
                self._problem(
                    f"no lcmt_iiwa_status on channel '{self.status_channel}' of {self.lcm_url} "
                    f"for {self.status_timeout_s:.1f} s; {what}"
                )

    def _problem(self, text: str) -> None:
        if not self.stats.problems or self.stats.problems[-1] != text:
            log.warning("%s", text)
            self.stats.problems.append(text)

    # --- the service side ------------------------------------------------------------------------

    def _serve(self) -> None:
        backoff, attempts = 0.25, 0
        while not self._closed.is_set():
            try:
                serving = self.client.health() == "SERVING"
                problem = "" if serving else "not SERVING"
            except grpc.RpcError as error:
                serving, problem = False, f"{error.code().name}: {error.details()}"
            if serving:
                started = time.monotonic()
                self._session()
                attempts = 0
                if time.monotonic() - started > 5.0:
                    backoff = 0.25  # it was a working connection: try again soon
                if self._closed.wait(backoff):
                    return
                backoff = min(2 * backoff, self.max_backoff_s)
            else:
                attempts += 1
                if attempts == 1 or attempts % 10 == 0:
                    log.warning("no service at %s (%s); retrying every %.1f s", self.client.target, problem, backoff)
                if self._closed.wait(backoff):
                    return
                backoff = min(2 * backoff, self.max_backoff_s)

    def _session(self) -> None:
        """One connection: the state stream and the command subscription, until either fails."""
        stop = threading.Event()
        failure: list[BaseException] = []

        def listen() -> None:
            try:
                for command in self.client.commands(self.robot_id, stop=stop):
                    self._inbox.put(command)
            except Exception as error:
                if not stop.is_set():
                    failure.append(error)
            stop.set()

        with self._lock:
            self._outbox = queue.Queue(maxsize=_OUTBOX_BLOCKS)
            self._messages = self._new_block()
            pending, self._unsent = self._unsent, []
            self.connected.set()
        listener = threading.Thread(target=listen, name="lcm-bridge-commands", daemon=True)
        listener.start()
        log.info("connected to the service at %s: streaming robot %s", self.client.target, self.robot_id)
        try:
            for reply in self.client.stream_robot_state(
                self.robot_id, self._outgoing(stop, pending), reply="last_sample"
            ):
                self._flush_hint = reply.flush
        except grpc.RpcError as error:
            failure.append(error)
        finally:
            with self._lock:
                self.connected.clear()
            stop.set()
            listener.join(2.0)
        if self._closed.is_set():
            return
        self._inbox.put(_LOST)
        self.stats.service_losses += 1
        error = failure[0] if failure else None
        why = f"{error.code().name}: {error.details()}" if isinstance(error, grpc.RpcError) else str(error or "closed")
        log.warning(
            "lost the service at %s (%s): the arm stops within its limits and holds where it is; reconnecting",
            self.client.target,
            why,
        )

    def _outgoing(self, stop: threading.Event, pending: list[CommandStatus]):
        """The session's messages: the first is a block of samples (the service wants samples first)."""
        started = False
        while not stop.is_set():
            closing = self._closed.is_set()
            try:
                item = self._outbox.get(timeout=0.1) if not closing else self._outbox.get_nowait()
            except queue.Empty:
                if closing:
                    return  # everything queued before close() has gone out
                continue
            if isinstance(item, RobotSampleBatch):
                yield item
                if not started and pending:
                    yield pending
                started = True
            elif started:
                yield item
            else:
                pending = pending + item
