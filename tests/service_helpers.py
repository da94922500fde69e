"""Helpers of the service tests: a server on a free loopback port, event collectors, simulated logs."""

import contextlib
import socket
import threading
import time

import numpy as np

from digitact.clients.client import DigiTactClient
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.api.server import DigiTactServer
from digitact.service.core.config import ServerConfig
from digitact.service.logs import RobotLog


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def running_server(core=None, *, grace_s: float = 0.5, **config):
    """A started DigiTactServer on loopback (port 0 and a free metrics port unless ``config`` says),
    serving ``core`` (default: the configured models), stopped with ``grace_s`` on leaving."""
    config.setdefault("port", 0)
    config.setdefault("metrics_port", free_port())
    server = DigiTactServer(ServerConfig(**config), core=core)
    server.start()
    try:
        yield server
    finally:
        server.stop(grace_s)


def fast_log(q_home: np.ndarray, digits: list[int], seed: int, *, noise_nm: float = 0.02) -> RobotLog:
    """A fast-physics session of ``digits`` drawn at ``q_home``, with sensor noise."""
    return fast_session_log(q_home, digits, seed, noise_nm=noise_nm)[0]


LIVE_TIMEOUT_S = 10.0
"""How long an EventCollector waits for the server's ``subscribed`` (it returns as soon as that comes)."""


class EventCollector:
    """Collects a client's events in a thread until told to stop (or ``until`` says enough).

    Returns once the subscription is live (the server's first message), so that nothing published
    after it is missed; AssertionError when that does not come within LIVE_TIMEOUT_S."""

    def __init__(self, client: DigiTactClient, robot_ids=(), kinds=(), *, until=None) -> None:
        self.events = []
        self.error = None
        self.stop = threading.Event()
        self._live = threading.Event()
        self._until = until
        self._thread = threading.Thread(target=self._run, args=(client, robot_ids, kinds), daemon=True)
        self._thread.start()
        assert self._live.wait(LIVE_TIMEOUT_S), f"the subscription was not live within {LIVE_TIMEOUT_S:g} s"

    def _run(self, client, robot_ids, kinds) -> None:
        try:
            for received in client.events(robot_ids, kinds, stop=self.stop, live=self._live):
                self.events.append(received)
                if self._until and self._until(self.events):
                    return
        except Exception as error:
            self.error = error

    def wait(self, timeout: float = 30.0) -> list:
        self._thread.join(timeout)
        self.stop.set()
        self._thread.join(2.0)
        return self.events

    def finish(self, settle_s: float = 0.5) -> list:
        time.sleep(settle_s)
        self.stop.set()
        self._thread.join(5.0)
        return self.events

    def of_kind(self, *kinds: str) -> list:
        return [e.payload for e in self.events if e.kind in kinds or getattr(e.payload, "kind", None) in kinds]
