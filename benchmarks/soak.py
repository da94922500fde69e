"""Memory: resident memory per robot session, and a soak of N robots × 1 kHz with its memory growth.

The server runs in its own process; robots replay fast-physics sessions (digits and idle) in real time,
round and round with time rising, for ``--minutes``. The server's resident memory is read from /proc
every ``--every`` seconds; growth is from the first reading after the warm-up (one minute, or a tenth
of the run if shorter) to the last. Sessions' own cost: RSS with ``--robots`` idle-streaming robots
connected minus RSS before. Prints the readings, then one JSON object on the last line.

    python benchmarks/soak.py [--robots 8] [--minutes 10]
"""

import argparse
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_throughput import free_port, rss_mb, start_server, stop_server, wait_serving

from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.models import RobotModel

RATE_HZ = 1000.0


def looped(log, seconds: float, stop: threading.Event, batch: int = 10):
    """The log over and over with time rising, paced in real time, until ``seconds`` or ``stop``."""
    started = time.perf_counter()
    period = float(log.t[-1] - log.t[0]) + 1.0 / RATE_HZ
    k, n, sent = 0, log.num_samples, 0
    while not stop.is_set() and sent / RATE_HZ < seconds:
        idx = (np.arange(k, k + batch)) % n
        laps = (np.arange(k, k + batch)) // n
        t = log.t[idx] + laps * period
        delay = float(t[-1]) - (time.perf_counter() - started)
        if delay > 0:
            time.sleep(delay)
        yield RobotSampleBatch(t, log.q[idx], log.v[idx], log.tau_measured[idx])
        k += batch
        sent += batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", type=int, default=8)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--every", type=float, default=10.0, help="seconds between memory readings")
    args = parser.parse_args()
    q = home_pose(RobotModel())
    logs = [fast_session_log(q, [r % 10, (r + 4) % 10, (r + 7) % 10], seed=300 + r)[0] for r in range(args.robots)]
    port = free_port()
    server = start_server("--port", str(port))
    target = f"127.0.0.1:{port}"
    seconds = args.minutes * 60.0
    readings: list[tuple[float, float]] = []
    stop = threading.Event()
    digits = []
    try:
        with DigiTactClient(target) as client:
            wait_serving(client, server)
            time.sleep(1.0)
            idle_rss = rss_mb(server.pid)

            def listen():
                for event in client.events(kinds=["digit"], stop=stop):
                    digits.append(event.payload.digit)

            threading.Thread(target=listen, daemon=True).start()
            threads = [
                threading.Thread(
                    target=lambda r=r: list(
                        client.stream_robot_state(f"soak-{r}", looped(logs[r], seconds, stop), reply="last_sample")
                    ),
                    daemon=True,
                )
                for r in range(args.robots)
            ]
            started = time.perf_counter()
            for thread in threads:
                thread.start()
            time.sleep(5.0)
            connected_rss = rss_mb(server.pid)
            while any(thread.is_alive() for thread in threads):
                elapsed = time.perf_counter() - started
                readings.append((elapsed, rss_mb(server.pid)))
                print(
                    f"{elapsed:7.0f} s  server RSS {readings[-1][1]:7.1f} MB  digits so far {len(digits)}", flush=True
                )
                for thread in threads:
                    thread.join(timeout=args.every / max(len(threads), 1))
            stop.set()
    finally:
        stop.set()
        stop_server(server)
    warmup = min(60.0, seconds / 10)
    after = [(t, m) for t, m in readings if t >= warmup]
    first, last = after[0][1], after[-1][1]
    growth = (last - first) / first
    per_robot = (connected_rss - idle_rss) / args.robots
    print(f"idle server {idle_rss:.0f} MB; {args.robots} robots connected: {connected_rss:.0f} MB "
          f"({per_robot:.1f} MB per robot session)")  # fmt: skip
    print(f"soak {args.robots} robots x 1 kHz for {args.minutes:g} min: RSS {first:.1f} -> {last:.1f} MB "
          f"({growth:+.1%} after {warmup:.0f} s warm-up), {len(digits)} digits recognised")  # fmt: skip
    print(
        json.dumps(
            {
                "benchmark": "soak",
                "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
                "date": time.strftime("%Y-%m-%d"),
                "robots": args.robots,
                "minutes": args.minutes,
                "idle_rss_mb": idle_rss,
                "rss_per_robot_mb": per_robot,
                "rss_start_mb": first,
                "rss_end_mb": last,
                "rss_growth": growth,
                "digits": len(digits),
            }
        )
    )


if __name__ == "__main__":
    main()
