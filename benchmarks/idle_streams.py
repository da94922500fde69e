"""Idle streams: how fast health and GetInfo answer with 1000 idle subscriptions and 32 idle robot streams open.

Issue 18's target: with every stream limit reached, health answers in < 100 ms at p99 and over-limit
calls get RESOURCE_EXHAUSTED. The server runs in its own process (``digitact serve``, limits set to the
streams opened here plus one); this process opens ``--subscribers`` SubscribeEvents and ``--robots``
StreamRobotState streams that send one block and then nothing, then times ``--checks`` health checks
and GetInfo calls one after the other, before the streams open and with them open. A probe process
that only sleeps in 10 ms steps runs beside and its p99 lateness is printed too: where it is itself
near 100 ms the machine, not the server, sets the figure (rerun later).

    python benchmarks/idle_streams.py [--subscribers 1000] [--robots 32] [--checks 500]
"""

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

import grpc
import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc
from service_throughput import (  # benchmarks/ is on sys.path
    free_port,
    messages_for,
    start_probe,
    start_server,
    stop_server,
    wait_serving,
)

from digitact.clients.client import DigiTactClient
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.models import RobotModel
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc

HEALTH_TARGET_MS = 100.0


def percentiles_ms(seconds: list[float]) -> tuple[float, float]:
    """p50 and p99 of ``seconds``, in milliseconds."""
    values = np.sort(np.asarray(seconds)) * 1e3
    return float(np.percentile(values, 50)), float(np.percentile(values, 99))


def time_calls(channel: grpc.Channel, checks: int) -> dict:
    """Health Check and GetInfo ``checks`` times each, one after the other: their latencies' p50/p99 [ms]."""
    health = health_pb2_grpc.HealthStub(channel)
    stub = digitact_pb2_grpc.DigiTactStub(channel)
    health_s, info_s = [], []
    for _ in range(checks):
        started = time.perf_counter()
        health.Check(health_pb2.HealthCheckRequest(), timeout=5.0)
        health_s.append(time.perf_counter() - started)
        started = time.perf_counter()
        stub.GetInfo(pb.GetInfoRequest(), timeout=5.0)
        info_s.append(time.perf_counter() - started)
    (h50, h99), (i50, i99) = percentiles_ms(health_s), percentiles_ms(info_s)
    return {"health_p50_ms": h50, "health_p99_ms": h99, "info_p50_ms": i50, "info_p99_ms": i99}


def refused_with(call) -> str:
    """The status code name a streaming call ended with before its first message ('' when not refused)."""
    try:
        next(iter(call))
    except grpc.RpcError as error:
        return error.code().name
    return ""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subscribers", type=int, default=1000)
    parser.add_argument("--robots", type=int, default=32)
    parser.add_argument("--checks", type=int, default=500)
    args = parser.parse_args()

    port = free_port()
    config = Path(os.environ.get("TMPDIR", "/tmp")) / f"digitact-idle-{port}.yaml"
    config.write_text(
        f"port: {port}\nservice:\n  limits:\n    max_subscribers: {args.subscribers}\n    max_robots: {args.robots}\n"
    )
    server = start_server("--config", str(config))
    target = f"127.0.0.1:{port}"
    hold = threading.Event()
    calls = []
    try:
        with DigiTactClient(target) as client:
            wait_serving(client, server, 180)
        log = fast_session_log(home_pose(RobotModel()), [1], seed=3)[0]
        first = messages_for(log, 10, 0.05, 0)[0]
        channel = grpc.insecure_channel(target)
        stub = digitact_pb2_grpc.DigiTactStub(channel)
        before = time_calls(channel, args.checks)

        def idle_robot(robot_id: str):
            message = pb.RobotState()
            message.CopyFrom(first)
            message.robot_id, message.reply = robot_id, pb.ESTIMATE_REPLY_NONE
            yield message
            hold.wait()

        calls += [stub.SubscribeEvents(pb.SubscribeRequest()) for _ in range(args.subscribers)]
        calls += [stub.StreamRobotState(idle_robot(f"idle-{i}")) for i in range(args.robots)]
        deadline = time.monotonic() + 60
        while len(stub.GetInfo(pb.GetInfoRequest(), timeout=5).connected_robots) < args.robots:
            if time.monotonic() > deadline:
                sys.exit("the idle robot streams did not all open within 60 s")
            time.sleep(0.1)
        probe = start_probe(max(5.0, args.checks * 0.004))
        loaded = time_calls(channel, args.checks)
        _, probe_p99 = (float(x) for x in probe.communicate(timeout=120)[0].split())
        over_subscription = refused_with(stub.SubscribeEvents(pb.SubscribeRequest()))
        over_robot = refused_with(stub.StreamRobotState(idle_robot("one-more")))
    finally:
        hold.set()
        for call in calls:
            call.cancel()
        stop_server(server)
        config.unlink(missing_ok=True)

    print(f"{'':34} {'health p50':>10} {'p99 ms':>7} {'GetInfo p50':>11} {'p99 ms':>7}")
    loaded_name = f"{args.subscribers} subscriptions + {args.robots} robots"
    for name, row in (("no streams open", before), (loaded_name, loaded)):
        print(
            f"{name:34} {row['health_p50_ms']:10.2f} {row['health_p99_ms']:7.2f} "
            f"{row['info_p50_ms']:11.2f} {row['info_p99_ms']:7.2f}"
        )
    print(f"probe p99 lateness while loaded: {probe_p99:.2f} ms")
    print(f"one subscription over the limit: {over_subscription or 'accepted'}")
    print(f"one robot stream over the limit: {over_robot or 'accepted'}")
    passed = loaded["health_p99_ms"] < HEALTH_TARGET_MS and over_subscription == over_robot == "RESOURCE_EXHAUSTED"
    print(
        json.dumps(
            {
                "subscribers": args.subscribers,
                "robots": args.robots,
                "before": before,
                "loaded": loaded,
                "probe_p99_ms": probe_p99,
                "over_limit_subscription": over_subscription,
                "over_limit_robot": over_robot,
                "health_target_ms": HEALTH_TARGET_MS,
                "pass": passed,
            }
        )
    )


if __name__ == "__main__":
    main()
