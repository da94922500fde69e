"""Streams a recorded robot log to a DigiTact server, at the log's own pace or faster."""

import time
from collections.abc import Iterator
from dataclasses import dataclass

from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.service.logs import RobotLog

__all__ = ["ReplayResult", "log_batches", "replay_log"]


@dataclass(frozen=True)
class ReplayResult:
    samples: int
    messages: int
    estimates: int
    wall_s: float


def log_batches(log: RobotLog, batch: int, *, speed: float = 1.0) -> Iterator[RobotSampleBatch]:
    """The log in batches of ``batch`` samples; with ``speed`` > 0 each is sent when its last sample is due
    (``speed`` × real time), with 0 as fast as possible."""
    started = time.perf_counter()
    t0 = float(log.t[0])
    for k0 in range(0, log.num_samples, batch):
        k1 = min(k0 + batch, log.num_samples)
        if speed > 0:
            delay = (float(log.t[k1 - 1]) - t0) / speed - (time.perf_counter() - started)
            if delay > 0:
                time.sleep(delay)
        yield RobotSampleBatch(
            t=log.t[k0:k1],
            q=log.q[k0:k1],
            v=None if log.v is None else log.v[k0:k1],
            tau_measured=None if log.tau_measured is None else log.tau_measured[k0:k1],
            tau_ext=None if log.tau_ext is None else log.tau_ext[k0:k1],
            q_commanded=None if log.q_commanded is None else log.q_commanded[k0:k1],
        )


def replay_log(
    client: DigiTactClient, robot_id: str, log: RobotLog, *, batch: int = 10, speed: float = 1.0, reply: str = "none"
) -> ReplayResult:
    """Streams ``log`` as ``robot_id``; returns what was sent. grpc.RpcError carries the server's refusal."""
    started = time.perf_counter()
    messages = 0

    def counted():
        nonlocal messages
        for item in log_batches(log, batch, speed=speed):
            messages += 1
            yield item

    estimates = sum(1 for _ in client.stream_robot_state(robot_id, counted(), reply=reply))
    return ReplayResult(log.num_samples, messages, estimates, time.perf_counter() - started)
