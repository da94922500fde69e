"""Service throughput: N simulated robots, each streaming 1 kHz samples, against one server.

The server runs in its own process (``digitact serve`` on a free loopback port); this process is the
load generator: one stream per robot, a message of ``--batch`` samples every ``--batch`` ms, each
robot replaying a fast-physics session (digits, idle) shifted in time. Every message asks for the
estimate of its last sample back (``reply: last_sample``); the latency of a message is from sending
it to receiving that estimate. Server CPU is read from /proc, and the server's own time per message
from its Prometheus histogram (``digitact_estimate_seconds``, before and after each run).

This machine is a VM whose vCPUs the host deschedules now and then for tens of milliseconds (a plain
10 ms sleep loop here wakes > 5 ms late 1-13 % of the time, up to 180 ms, varying from minute to
minute): a probe process doing only that, paced like a robot, runs beside every load and its p99 is
reported beside the service's. End-to-end p99 below the machine's own jitter cannot be shown here, so
N passes when nothing is missing, the server's own p99 time per message (its histogram) is ≤ 5 ms and
the end-to-end median is ≤ 5 ms; N grows until one fails. Prints a table, then one JSON object.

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
import urllib.request
from pathlib import Path

import numpy as np

from digitact.clients.client import DigiTactClient, RobotSampleBatch, block_to_proto, samples_to_proto
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.models import RobotModel
from digitact_client.generated import digitact_pb2 as pb

RATE_HZ = 1000.0
LATENCY_TARGET_MS = 5.0
WARMUP_S = 1.5


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stat(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int) -> float:
    """CPU time of ``pid`` and its child processes (the server's session workers) [s]."""
    pids = [pid]
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int(_stat(int(entry.name))[1]) == pid:
                    pids.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass
    total = 0.0
    for p in pids:
        try:
            fields = _stat(p)
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


PROBE = """
import sys, time
late, t0 = [], time.perf_counter()
for i in range(int(float(sys.argv[1]) * 100)):
    due = t0 + (i + 1) * 0.01
    wait = due - time.perf_counter()  # read the clock once: a second read can be past ``due``
    if wait > 0:
        time.sleep(wait)
    late.append(time.perf_counter() - due)
late.sort()
print(late[len(late) // 2] * 1e3, late[int(len(late) * 0.99)] * 1e3)
"""


def start_server(*arguments: str) -> subprocess.Popen:
    """``digitact serve`` with ``arguments`` in its own process, its output discarded."""
    command = [sys.executable, "-m", "digitact.cli", "serve", *arguments]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def start_probe(seconds: float) -> subprocess.Popen:
    """A process that only sleeps in 10 ms steps and measures how late it wakes (the machine's own jitter)."""
    return subprocess.Popen([sys.executable, "-c", PROBE, str(seconds)], stdout=subprocess.PIPE, text=True)


def server_histogram(metrics_port: int) -> dict[float, float]:
    """The server's per-message time histogram: cumulative count by bucket bound [s]."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{metrics_port}/metrics", timeout=5).read().decode()
    out = {}
    for line in text.splitlines():
        if line.startswith("digitact_estimate_seconds_bucket"):
            bound = line.split('le="')[1].split('"')[0]
            out[float("inf") if bound == "+Inf" else float(bound)] = float(line.split()[-1])
    return out


def histogram_percentile(before: dict, after: dict, q: float) -> float:
    """The bucket bound [ms] below which fraction ``q`` of the run's messages fell."""
    bounds = sorted(after)
    counts = [after[b] - before.get(b, 0.0) for b in bounds]
    total = counts[-1]
    for bound, count in zip(bounds, counts, strict=True):
        if total and count >= q * total:
            return bound * 1e3
    return float("nan")


def messages_for(log, batch: int, seconds: float, offset: int, layout: str = "block") -> list[pb.RobotState]:
    """The robot's messages: the log cycled (time keeps rising), starting ``offset`` samples in; ``layout``
    ``block`` (one columnar SampleBlock per message) or ``samples`` (a RobotSample per sample)."""
    n_total = int(seconds * RATE_HZ)
    n = log.num_samples
    k = (offset + np.arange(n_total)) % n
    t = np.arange(n_total) / RATE_HZ
    q, v, tau = log.q[k], log.v[k], log.tau_measured[k]
    out = []
    for k0 in range(0, n_total, batch):
        k1 = min(k0 + batch, n_total)
        rows = RobotSampleBatch(t[k0:k1], q[k0:k1], v[k0:k1], tau[k0:k1])
        if layout == "block":
            out.append(pb.RobotState(block=block_to_proto(rows)))
        else:
            out.append(pb.RobotState(samples=samples_to_proto(rows)))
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
            last_t = message.block.t[-1] if message.HasField("block") else message.samples[-1].t
            self.sent_at[last_t] = time.perf_counter()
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


def run_load(
    target: str, logs, n_robots: int, batch: int, seconds: float, server_pid: int, metrics_port: int, layout: str
) -> dict:
    clients = [DigiTactClient(target) for _ in range(max(1, n_robots // 8))]
    messages = [messages_for(logs[r % len(logs)], batch, seconds, 997 * r, layout) for r in range(n_robots)]
    start_at = time.perf_counter() + 1.0
    robots = [Robot(clients[r % len(clients)], f"bench-{r}", messages[r], batch, start_at) for r in range(n_robots)]
    cpu0, wall0 = cpu_seconds(server_pid), time.perf_counter()
    histogram0 = server_histogram(metrics_port)
    probe = start_probe(seconds)
    for robot in robots:
        robot.start()
    for robot in robots:
        robot.join(seconds + 30)
    cpu = (cpu_seconds(server_pid) - cpu0) / (time.perf_counter() - wall0)
    histogram1 = server_histogram(metrics_port)
    _, probe_p99 = (float(x) for x in probe.communicate(timeout=60)[0].split())
    for client in clients:
        client.close()
    latencies = np.array([lat for robot in robots for t, lat in robot.latencies if t > WARMUP_S]) * 1e3
    sent = sum(len(robot.messages) for robot in robots)
    replies = sum(robot.replies for robot in robots)
    errors = [repr(robot.error) for robot in robots if robot.error]
    return {
        "robots": n_robots,
        "batch": batch,
        "layout": layout,
        "samples_per_s": n_robots * RATE_HZ,
        "p50_ms": float(np.percentile(latencies, 50)) if latencies.size else float("nan"),
        "p90_ms": float(np.percentile(latencies, 90)) if latencies.size else float("nan"),
        "p99_ms": float(np.percentile(latencies, 99)) if latencies.size else float("nan"),
        "probe_p99_ms": probe_p99,
        "server_p50_ms": histogram_percentile(histogram0, histogram1, 0.5),
        "server_p99_ms": histogram_percentile(histogram0, histogram1, 0.99),
        "max_ms": float(latencies.max()) if latencies.size else float("nan"),
        "missing": sent - replies,
        "late_sends": sum(robot.late_sends for robot in robots),
        "server_cpu": cpu,
        "server_rss_mb": rss_mb(server_pid),
        "errors": errors[:3],
    }


HEADER = (
    f"{'robots':>6} {'batch':>5} {'p50 ms':>7} {'p90 ms':>7} {'p99 ms':>7} {'probe p99':>9} {'srv p99':>7} "
    f"{'missing':>7} {'late':>5} {'srv CPU':>7} {'RSS MB':>7}"
)


def format_row(row: dict) -> str:
    return (
        f"{row['robots']:6d} {row['batch']:5d} {row['p50_ms']:7.2f} {row['p90_ms']:7.2f} {row['p99_ms']:7.2f} "
        f"{row['probe_p99_ms']:9.2f} {row['server_p99_ms']:7.2f} {row['missing']:7d} {row['late_sends']:5d} "
        f"{row['server_cpu']:7.0%} {row['server_rss_mb']:7.0f}" + (f"  {row['errors']}" if row["errors"] else "")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=10, help="samples per message (default %(default)s)")
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each run [s]")
    parser.add_argument("--robots", default="1,2,4,8,12,16,24,32,48", help="N to try, in order")
    parser.add_argument("--batches", default="1,5,10,20", help="batch sizes compared at --batch-robots (none: skip)")
    parser.add_argument("--batch-robots", type=int, default=4, help="N for the batch-size comparison")
    parser.add_argument("--workers", type=int, default=0, help="the server's session_workers (0: in its process)")
    parser.add_argument("--model", help="digit model folder for the server (default: the shipped one)")
    parser.add_argument("--layout", choices=("block", "samples"), default="block", help="how a message holds samples")
    args = parser.parse_args()

    model = RobotModel()
    q = home_pose(model)
    logs = [fast_session_log(q, [d, (d + 3) % 10, (d + 6) % 10], seed=100 + d)[0] for d in range(4)]
    port = free_port()
    config = Path(os.environ.get("TMPDIR", "/tmp")) / f"digitact-bench-{port}.yaml"
    metrics_port = free_port()
    config.write_text(
        f"port: {port}\nmetrics_port: {metrics_port}\nmax_workers: 256\nsession_workers: {args.workers}\n"
        "service:\n  limits:\n    max_robots: 256\n"
    )
    server = start_server("--config", str(config), *(["--model", args.model] if args.model else []))
    target = f"127.0.0.1:{port}"
    try:
        with DigiTactClient(target) as client:
            client.wait_until_serving(120)
        rows = []
        print(HEADER)
        best = 0
        for n in [int(x) for x in args.robots.split(",")]:
            row = run_load(target, logs, n, args.batch, args.seconds, server.pid, metrics_port, args.layout)
            rows.append(row)
            print(format_row(row), flush=True)
            ok = (
                row["missing"] == 0
                and not row["errors"]
                and row["p50_ms"] <= LATENCY_TARGET_MS
                and row["server_p99_ms"] <= LATENCY_TARGET_MS
            )
            if not ok:
                break
            best = n
        batch_rows = []
        for batch in [int(x) for x in args.batches.split(",")] if args.batches not in ("", "none") else []:
            row = run_load(target, logs, args.batch_robots, batch, args.seconds, server.pid, metrics_port, args.layout)
            batch_rows.append(row)
            print(format_row(row), flush=True)
    finally:
        server.terminate()
        server.wait(30)
        config.unlink(missing_ok=True)
    print(
        f"largest N passing (nothing missing, server p99 <= 5 ms, end-to-end p50 <= 5 ms), batch {args.batch}: {best}"
    )
    result = {
        "benchmark": "service_throughput",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "date": time.strftime("%Y-%m-%d"),
        "batch": args.batch,
        "session_workers": args.workers,
        "layout": args.layout,
        "largest_n": best,
        "runs": rows,
        "batch_comparison": batch_rows,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
