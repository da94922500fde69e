"""Service throughput: N simulated robots, each streaming 1 kHz samples, against one server.

The server runs in its own process (``digitact serve`` on a free loopback port); this process is the
load generator: one stream per robot, a message of ``--batch`` samples every ``--batch`` ms, each
robot replaying a fast-physics session (digits, idle) shifted in time. Every message asks for the
estimate of its last sample back (``reply: last_sample``); the latency of a message is from sending
it to receiving that estimate. N grows until the p99 latency passes 5 ms or an estimate is missing
(or the load generator itself cannot keep its pace). Server CPU is read from /proc. Prints a table,
then one JSON object on the last line.

    python benchmarks/service_throughput.py [--batch 10] [--seconds 8] [--robots 1,2,4,8,16,24,32]
"""

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from service_helpers import fast_log

from digitact.clients.client import DigiTactClient
from digitact.clients.simulation.scenarios import home_pose
from digitact.service.api.generated import digitact_pb2 as pb
from digitact.service.models import RobotModel

RATE_HZ = 1000.0
LATENCY_TARGET_MS = 5.0
WARMUP_S = 1.5


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def messages_for(log, batch: int, seconds: float, offset: int) -> list[pb.RobotState]:
    """The robot's messages: the log cycled (time keeps rising), starting ``offset`` samples in."""
    n_total = int(seconds * RATE_HZ)
    n = log.num_samples
    k = (offset + np.arange(n_total)) % n
    t = np.arange(n_total) / RATE_HZ
    q, v, tau = log.q[k], log.v[k], log.tau_measured[k]
    out = []
    for k0 in range(0, n_total, batch):
        samples = [
            pb.RobotSample(t=float(t[i]), q=q[i].tolist(), v=v[i].tolist(), tau_measured=tau[i].tolist())
            for i in range(k0, min(k0 + batch, n_total))
        ]
        out.append(pb.RobotState(samples=samples))
    return out


class Robot(threading.Thread):
    """One robot's stream: sends its messages on time, records each one's latency."""

    def __init__(self, client, robot_id, messages, batch, start_at):
        super().__init__(daemon=True)
        self.client, self.robot_id, self.messages, self.batch = client, robot_id, messages, batch
        self.start_at = start_at
        self.sent_at: dict[float, float] = {}
        self.latencies: list[tuple[float, float]] = []  # (send time since start, latency s)
        self.late_sends = 0
        self.replies = 0
        self.error = None

    def requests(self):
        period = self.batch / RATE_HZ
        for i, message in enumerate(self.messages):
            due = self.start_at + (i + 1) * period  # when its last sample exists on a real robot
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                self.late_sends += 1
            if i == 0:
                message.robot_id = self.robot_id
                message.reply = pb.ESTIMATE_REPLY_LAST_SAMPLE
            self.sent_at[message.samples[-1].t] = time.perf_counter()
            yield message

    def run(self):
        try:
            for estimate in self.client.raw_stream(self.requests()):
                now = time.perf_counter()
                sent = self.sent_at.pop(estimate.t)
                self.latencies.append((sent - self.start_at, now - sent))
                self.replies += 1
        except Exception as error:
            self.error = error


def run_load(target: str, logs, n_robots: int, batch: int, seconds: float, server_pid: int) -> dict:
    clients = [DigiTactClient(target) for _ in range(max(1, n_robots // 8))]
    messages = [messages_for(logs[r % len(logs)], batch, seconds, offset=997 * r) for r in range(n_robots)]
    start_at = time.perf_counter() + 1.0
    robots = [Robot(clients[r % len(clients)], f"bench-{r}", messages[r], batch, start_at) for r in range(n_robots)]
    cpu0, wall0 = cpu_seconds(server_pid), time.perf_counter()
    for robot in robots:
        robot.start()
    for robot in robots:
        robot.join(seconds + 30)
    cpu = (cpu_seconds(server_pid) - cpu0) / (time.perf_counter() - wall0)
    for client in clients:
        client.close()
    latencies = np.array([lat for robot in robots for t, lat in robot.latencies if t > WARMUP_S]) * 1e3
    sent = sum(len(robot.messages) for robot in robots)
    replies = sum(robot.replies for robot in robots)
    errors = [repr(robot.error) for robot in robots if robot.error]
    return {
        "robots": n_robots,
        "batch": batch,
        "samples_per_s": n_robots * RATE_HZ,
        "p50_ms": float(np.percentile(latencies, 50)) if latencies.size else float("nan"),
        "p99_ms": float(np.percentile(latencies, 99)) if latencies.size else float("nan"),
        "max_ms": float(latencies.max()) if latencies.size else float("nan"),
        "missing": sent - replies,
        "late_sends": sum(robot.late_sends for robot in robots),
        "server_cpu": cpu,
        "server_rss_mb": rss_mb(server_pid),
        "errors": errors[:3],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=10, help="samples per message (default %(default)s)")
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each run [s]")
    parser.add_argument("--robots", default="1,2,4,8,12,16,24,32,48", help="N to try, in order")
    parser.add_argument("--batches", default="1,5,10,20", help="batch sizes compared at --batch-robots")
    parser.add_argument("--batch-robots", type=int, default=4, help="N for the batch-size comparison")
    args = parser.parse_args()

    model = RobotModel()
    q = home_pose(model)
    logs = [fast_log(q, [d, (d + 3) % 10, (d + 6) % 10], seed=100 + d) for d in range(4)]
    port = free_port()
    config = Path(os.environ.get("TMPDIR", "/tmp")) / f"digitact-bench-{port}.yaml"
    config.write_text(f"port: {port}\nmax_workers: 256\nservice:\n  limits:\n    max_robots: 256\n")
    server = subprocess.Popen(
        [sys.executable, "-m", "digitact.cli", "serve", "--config", str(config)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    target = f"127.0.0.1:{port}"
    try:
        with DigiTactClient(target) as client:
            client.wait_until_serving(120)
        rows = []
        print(f"{'robots':>6} {'batch':>5} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'missing':>7} {'late':>5} "
              f"{'srv CPU':>7} {'RSS MB':>7}")  # fmt: skip
        best = 0
        for n in [int(x) for x in args.robots.split(",")]:
            row = run_load(target, logs, n, args.batch, args.seconds, server.pid)
            rows.append(row)
            print(f"{n:6d} {args.batch:5d} {row['p50_ms']:7.2f} {row['p99_ms']:7.2f} {row['max_ms']:7.1f} "
                  f"{row['missing']:7d} {row['late_sends']:5d} {row['server_cpu']:7.0%} {row['server_rss_mb']:7.0f}"
                  + (f"  {row['errors']}" if row["errors"] else ""), flush=True)  # fmt: skip
            ok = row["p99_ms"] <= LATENCY_TARGET_MS and row["missing"] == 0 and not row["errors"]
            if not ok:
                break
            best = n
        batch_rows = []
        for batch in [int(x) for x in args.batches.split(",")] if args.batches else []:
            row = run_load(target, logs, args.batch_robots, batch, args.seconds, server.pid)
            batch_rows.append(row)
            print(f"{args.batch_robots:6d} {batch:5d} {row['p50_ms']:7.2f} {row['p99_ms']:7.2f} {row['max_ms']:7.1f} "
                  f"{row['missing']:7d} {row['late_sends']:5d} {row['server_cpu']:7.0%} {row['server_rss_mb']:7.0f}",
                  flush=True)  # fmt: skip
    finally:
        server.terminate()
        server.wait(30)
        config.unlink(missing_ok=True)
    print(f"largest N with p99 <= {LATENCY_TARGET_MS} ms and nothing missing, batch {args.batch}: {best}")
    result = {
        "benchmark": "service_throughput",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "date": time.strftime("%Y-%m-%d"),
        "batch": args.batch,
        "largest_n": best,
        "runs": rows,
        "batch_comparison": batch_rows,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
