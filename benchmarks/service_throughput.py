"""Service throughput: N simulated robots, each streaming 1 kHz samples, against one server.

The server runs in its own process (``digitact serve`` on a free loopback port); this process is the
load generator: one stream per robot, a message of ``--batch`` samples every ``--batch`` ms, each
robot replaying a fast-physics session (digits, idle) shifted in time. Every message asks for the
estimate of its last sample back (``reply: last_sample``); the latency of a message is from sending
it to receiving that estimate. Server CPU is read from /proc, and the server's own time per message
from its Prometheus histogram (``digitact_estimate_seconds``, before and after each run).

What the VM's stalls cannot blur is CPU time: each run reports the process CPU (utime + stime) of the
server and its session workers divided by the robot-samples the server counted
(``digitact_samples_total``), beside the bare Drake calls per sample (``estimator.py``'s
``time_bare_drake``, timed in this process right after the run while the server idles) and their
ratio. The messages are built and serialized before each run, so this process's own CPU per sample
(reported too) is what sending them and reading the replies costs. Of the server's CPU, the part its
threads spent feeding messages to the sessions (checks, chain, replies: ``digitact_feed_cpu_seconds``)
is reported per sample as ``feed``; the rest is transport (gRPC, the event loop, parsing, serializing).
On this 2-core VM the same feed costs ~1.5× what it costs in a process of its own (26 against ~40 µs
per sample) when the server and the load generator share both cores and their threads migrate between
them: ``--pin`` puts the server on one core and this process on the other, as robots streaming from
other machines would leave it. Last, the headline run's messages go at the same pace to a bare grpc.aio
server that only reads and answers them (``grpc_floor.py``): its CPU per sample is gRPC's floor
(``transport_floor_us_per_sample``, and ``transport_floor_ratio`` to bare Drake), and they are fed to as
many sessions in this process, without gRPC (``in_process_feed_us_per_sample``; ``--no-floor`` skips both).
And what 32 robots would leave: the machine's CPU per robot-sample at 32 × 1 kHz (for the server and
this process together; one core's worth for a server in one process, whose Python holds one
interpreter lock) beside the headline run's server + load generator (``cpu_budget_us_per_sample``,
``server_budget_us_per_sample``, ``cpu_needed_us_per_sample``).
``--profile`` records the server with py-spy in one more run at 8 robots (or the largest run below), so
the profiler's cost stays out of the figures; the flame graph goes to ``out/profiles/``.

This machine is a VM whose vCPUs the host deschedules now and then for tens of milliseconds (a plain
10 ms sleep loop here wakes > 5 ms late 1-13 % of the time, up to 180 ms, varying from minute to
minute): a probe process doing only that, paced like a robot, runs beside every load and its p99 is
reported beside the service's. End-to-end p99 below the machine's own jitter cannot be shown here, so
N passes when nothing is missing, the server's own p99 time per message (its histogram) is ≤ 5 ms and
the end-to-end median is ≤ 5 ms; N grows until one fails. Prints a table, then one JSON object.

    python benchmarks/service_throughput.py [--batch 10] [--seconds 8] [--robots 1,2,4,8,16,24,32] [--profile] [--pin]
"""

import argparse
import json
import logging
import os
import platform
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import grpc
import numpy as np
from estimator import time_bare_drake  # benchmarks/ is on sys.path when this script runs
from grpc_floor import floor_cpu_us_per_message

from digitact.clients.client import DigiTactClient, RobotSampleBatch, block_to_proto, samples_to_proto
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig, SensorModel, stream_sensor
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.models import RobotModel
from digitact_client.generated import digitact_pb2 as pb

RATE_HZ = 1000.0
LATENCY_TARGET_MS = 5.0
WARMUP_S = 1.5
CPU_FIGURES_ROBOTS = 8  # the run whose CPU per sample is the headline (issue 19's reference load)
STREAM_METHOD = "/digitact.v1.DigiTact/StreamRobotState"
PROFILES = Path(__file__).resolve().parents[1] / "out" / "profiles"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stat(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def process_cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` alone, all its threads, none of its children [s] (0 once it is gone)."""
    try:
        fields = _stat(pid)
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` (session workers and whatever they start)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                children.setdefault(int(_stat(int(entry.name))[1]), []).append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass  # gone between listing and reading
    found, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def cpu_seconds(pid: int) -> float:
    """CPU time of ``pid`` and its descendants (the server's session workers) [s]."""
    return sum(process_cpu_seconds(p) for p in [pid, *descendants(pid)])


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


def start_server(*arguments: str, cpus: set[int] | None = None) -> subprocess.Popen:
    """``digitact serve`` with ``arguments`` in its own process, on ``cpus`` only (its threads and session
    workers with it) when given. Its output goes to a temporary file (``output_path`` on the returned
    process), which ``wait_serving`` shows if the server does not come up."""
    command = [sys.executable, "-m", "digitact.cli", "serve", *arguments]
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    with tempfile.NamedTemporaryFile("wb", prefix="digitact-bench-server-", suffix=".log", delete=False) as output:
        server = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT, preexec_fn=pin)
    server.output_path = Path(output.name)
    return server


def wait_serving(client: DigiTactClient, server: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Waits until the server started by ``start_server`` is SERVING; if it is not within ``timeout_s``,
    RuntimeError with its exit status and the end of its output (a benchmark cannot say why otherwise)."""
    try:
        client.wait_until_serving(timeout_s)
    except TimeoutError as error:
        status = server.poll()
        state = "still running" if status is None else f"exited with status {status}"
        tail = server.output_path.read_text(errors="replace").splitlines()[-20:]
        raise RuntimeError(f"{error}; the server {state}; its last output:\n" + "\n".join(tail)) from error


def stop_server(server: subprocess.Popen) -> None:
    """Stops a server started by ``start_server`` (if it still runs) and removes its output file."""
    if server.poll() is None:
        server.terminate()
        server.wait(30)
    server.output_path.unlink(missing_ok=True)


def split_cpus() -> tuple[set[int], set[int]]:
    """(the server's cores, the load generator's): the last core this process may use, and the rest."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise SystemExit("--pin needs two cores or more: one for the server, the rest for the robots")
    return {cpus[-1]}, set(cpus[:-1])


def start_probe(seconds: float) -> subprocess.Popen:
    """A process that only sleeps in 10 ms steps and measures how late it wakes (the machine's own jitter)."""
    return subprocess.Popen([sys.executable, "-c", PROBE, str(seconds)], stdout=subprocess.PIPE, text=True)


def server_metrics(metrics_port: int) -> tuple[dict[float, float], float, float]:
    """The server's per-message time histogram (cumulative count by bucket bound [s]), the robot-samples
    it has received so far and the CPU seconds its threads have spent feeding them to their sessions."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{metrics_port}/metrics", timeout=5).read().decode()
    histogram, samples, feeding = {}, float("nan"), float("nan")
    for line in text.splitlines():
        if line.startswith("digitact_estimate_seconds_bucket"):
            bound = line.split('le="')[1].split('"')[0]
            histogram[float("inf") if bound == "+Inf" else float(bound)] = float(line.split()[-1])
        elif line.startswith("digitact_feed_cpu_seconds_total "):
            feeding = float(line.split()[-1])
        elif line.startswith("digitact_samples_total "):
            samples = float(line.split()[-1])
    return histogram, samples, feeding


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
    if getattr(log, "own_clock", False):
        # The log's own steps (a real controller's jitter and drops), the wrap one nominal period.
        steps = np.diff(log.t, append=log.t[-1] + 1.0 / RATE_HZ)
        t = np.concatenate([[0.0], np.cumsum(steps[k[:-1]])])
    else:
        t = np.arange(n_total) / RATE_HZ
    q, tau = log.q[k], log.tau_measured[k]
    v = None if log.v is None else log.v[k]
    out = []
    for k0 in range(0, n_total, batch):
        k1 = min(k0 + batch, n_total)
        rows = RobotSampleBatch(t[k0:k1], q[k0:k1], None if v is None else v[k0:k1], tau[k0:k1])
        if layout == "block":
            out.append(pb.RobotState(block=block_to_proto(rows)))
        else:
            out.append(pb.RobotState(samples=pb.SampleList(samples=samples_to_proto(rows))))
    return out


def session_logs(q: np.ndarray, count: int = 4) -> list:
    """The robots' fast-physics sessions (three digits each, at ``q``): robot r replays log r % count."""
    return [fast_session_log(q, [d, (d + 3) % 10, (d + 6) % 10], seed=100 + d)[0] for d in range(count)]


def sensed_log(log, kind: str, seed: int):
    """``log`` as a robot streaming ``kind`` (STREAM_KINDS) at 1 kHz reports it: link-side torques with
    offsets, drift and ripple, encoder noise, a controller's noisy v or none, a jittered clock with
    drops (``SensorModel``); its messages keep that clock (``own_clock``)."""
    clean = {"t": log.t, "q": log.q, "v": log.v, "tau_measured": log.tau_measured}
    streamed = SensorModel(stream_sensor(SensorConfig(), kind, RATE_HZ), seed=seed).apply(clean)
    return SimpleNamespace(
        t=streamed["t"],
        q=streamed["q"],
        v=streamed.get("v"),
        tau_measured=streamed["tau_measured"],
        num_samples=streamed["t"].size,
        own_clock=True,
    )


def serialized(messages: list[pb.RobotState], robot_id: str) -> list[tuple[bytes, float]]:
    """Each message as wire bytes with the time of its last sample, the first naming the robot and asking
    for the last sample's estimate back: done before the run, so sending costs the generator no protobuf."""
    out = []
    for i, message in enumerate(messages):
        if i == 0:
            message.robot_id = robot_id
            message.reply = pb.ESTIMATE_REPLY_LAST_SAMPLE
        last_t = message.block.t[-1] if message.WhichOneof("data") == "block" else message.samples.samples[-1].t
        out.append((message.SerializeToString(), last_t))
    return out


def raw_state_stream(channel: grpc.Channel):
    """StreamRobotState taking already serialized RobotState bytes (no request serializer)."""
    return channel.stream_stream(
        STREAM_METHOD, request_serializer=None, response_deserializer=pb.WrenchEstimate.FromString
    )


class Robot(threading.Thread):
    """One robot's stream: sends its pre-serialized messages on time, records each one's latency."""

    def __init__(self, stream, messages: list[tuple[bytes, float]], batch: int, start_at: float) -> None:
        super().__init__(daemon=True)
        self.stream, self.messages, self.batch, self.start_at = stream, messages, batch, start_at
        self.sent_at: dict[float, float] = {}
        self.latencies: list[tuple[float, float]] = []  # (send time since start, latency s)
        self.late_sends = 0
        self.replies = 0
        self.error = None

    def requests(self):
        period = self.batch / RATE_HZ
        for i, (data, last_t) in enumerate(self.messages):
            due = self.start_at + (i + 1) * period  # when its last sample exists on a real robot
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                self.late_sends += 1
            self.sent_at[last_t] = time.perf_counter()
            yield data

    def run(self) -> None:
        try:
            for estimate in self.stream(self.requests()):
                now = time.perf_counter()
                sent = self.sent_at.pop(estimate.t)
                self.latencies.append((sent - self.start_at, now - sent))
                self.replies += 1
        except Exception as error:
            self.error = error


def bare_drake_us(model: RobotModel, log, samples: int = 3000, chunks: int = 5) -> float:
    """Time [µs] of the bare Drake calls the estimator makes per sample, timed as ``estimator.py`` does on
    the first ``samples`` of ``log`` (the robots' own stream): the lowest of ``chunks`` medians, since a
    VM slowdown of a few hundred ms shifts a whole median (11 → 16 µs here) and the reference is the
    machine's quiet speed."""
    q = log.q[:samples]
    # The same calls whatever v is (a stream without one times them at rest).
    part = {"q": q, "v": np.zeros_like(q) if log.v is None else log.v[:samples]}
    return min(float(np.median(time_bare_drake(model, part, 1))) for _ in range(chunks))


def start_profiler(server_pid: int, path: Path) -> subprocess.Popen | None:
    """py-spy recording ``server_pid`` (and its session workers) into the flame graph ``path`` until
    ``finish_profiler``; None, having said why in one line, when py-spy is missing or cannot attach."""
    py_spy = shutil.which("py-spy") or shutil.which("py-spy", path=str(Path(sys.executable).parent))
    if not py_spy:
        print("profile: py-spy is not installed (pip install py-spy, in the dev extra); going on without one")
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    # --nonblocking reads stacks without pausing the server: pausing it 100 times a second took the 8-robot
    # p50 from 5 to 560 ms; this way the profiled run's figures stay within a few % of an unprofiled one.
    command = [py_spy, "record", "--pid", str(server_pid), "--subprocesses", "--nonblocking", "--format", "flamegraph"]
    command += ["--output", str(path)]
    profiler = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        profiler.wait(1.5)  # an attach that fails (ptrace refused, no such process) ends py-spy within ~0.5 s
    except subprocess.TimeoutExpired:
        return profiler  # attached and sampling
    if profiler.returncode != 0:
        reason = (profiler.communicate()[0].strip().splitlines() or ["no output"])[0][:200]
        print(
            f"profile: py-spy cannot attach to the server (pid {server_pid}): {reason}; going on without a "
            "profile (without ptrace attach: py-spy record -o out.svg -- python -m digitact.cli serve ...)"
        )
        return None
    return profiler


def finish_profiler(profiler: subprocess.Popen, path: Path) -> Path | None:
    """Stops py-spy (SIGINT: it then writes ``path``); the path, or None having said why."""
    profiler.send_signal(signal.SIGINT)
    output = profiler.communicate(timeout=120)[0]
    if profiler.returncode == 0 and path.is_file():
        return path
    print(f"profile: py-spy failed (exit {profiler.returncode}): {' '.join(output.split())[-200:]}")
    return None


def run_load(
    target: str,
    logs,
    n_robots: int,
    batch: int,
    seconds: float,
    server_pid: int,
    metrics_port: int,
    layout: str,
    model: RobotModel,
    profile: Path | None = None,
) -> dict:
    """One run of ``n_robots`` streams for ``seconds``: latencies, the server's histogram and CPU per sample,
    the generator's CPU per sample and the bare Drake calls per sample timed right after; with ``profile``,
    py-spy records the server meanwhile into that file."""
    # Started before the messages are built, so the wait for a failed attach costs the run nothing.
    profiler = start_profiler(server_pid, profile) if profile else None
    channels = [grpc.insecure_channel(target) for _ in range(max(1, n_robots // 8))]
    streams = [raw_state_stream(channel) for channel in channels]
    messages = [
        serialized(messages_for(logs[r % len(logs)], batch, seconds, 997 * r, layout), f"bench-{r}")
        for r in range(n_robots)
    ]
    start_at = time.perf_counter() + 1.0
    robots = [Robot(streams[r % len(streams)], messages[r], batch, start_at) for r in range(n_robots)]
    histogram0, samples0, feeding0 = server_metrics(metrics_port)
    probe = start_probe(seconds)
    for robot in robots:
        robot.start()
    # The CPU window opens when the first samples are due: opening the streams is setup, not per-sample work.
    time.sleep(max(0.0, start_at - time.perf_counter()))
    cpu0, own0, wall0 = cpu_seconds(server_pid), process_cpu_seconds(os.getpid()), time.perf_counter()
    for robot in robots:
        robot.join(seconds + 30)
    cpu_s, own_s = cpu_seconds(server_pid) - cpu0, process_cpu_seconds(os.getpid()) - own0
    wall_s = time.perf_counter() - wall0
    histogram1, samples1, feeding1 = server_metrics(metrics_port)
    _, probe_p99 = (float(x) for x in probe.communicate(timeout=60)[0].split())
    profile_path = finish_profiler(profiler, profile) if profiler else None
    for channel in channels:
        channel.close()
    bare_us = bare_drake_us(model, logs[0])  # after the run: the server idles, nothing else competes
    received = samples1 - samples0
    server_us = cpu_s / received * 1e6 if received > 0 else float("nan")
    latencies = np.array([lat for robot in robots for t, lat in robot.latencies if t > WARMUP_S]) * 1e3
    sent = sum(len(robot.messages) for robot in robots)
    replies = sum(robot.replies for robot in robots)
    errors = [repr(robot.error) for robot in robots if robot.error]
    row = {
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
        "server_cpu": cpu_s / wall_s,
        "samples_received": int(received) if received == received else 0,  # NaN when the counter is missing
        "server_cpu_us_per_sample": round(server_us, 2),
        "bare_drake_us_per_sample": round(bare_us, 2),
        "cpu_ratio": round(server_us / bare_us, 2),
        # CPU inside the sessions' feed (checks, chain, replies; in this process only): the rest of the
        # server's CPU is transport (gRPC, the event loop, parsing and serializing).
        "feed_us_per_sample": round((feeding1 - feeding0) / received * 1e6, 2) if received > 0 else float("nan"),
        "loadgen_cpu_us_per_sample": round(own_s / received * 1e6, 2) if received > 0 else float("nan"),
        "server_rss_mb": rss_mb(server_pid),
        "errors": errors[:3],
    }
    if profile_path:
        row["profile"] = str(profile_path.relative_to(PROFILES.parents[1]))
    return row


def cpu_figures(rows: list[dict]) -> dict:
    """The headline CPU figures: from the run with 8 robots, else the largest run below 8, else the first.

    Their bare Drake calls are the fastest timed after any run of this invocation: the reference is the
    machine's quiet speed, and a slow second right after one run (11 → 15–18 µs here) would otherwise
    flatter that run's ratio. Each run's own timing stays in its row."""
    below = [row for row in rows if row["robots"] <= CPU_FIGURES_ROBOTS]
    chosen = max(below, key=lambda row: row["robots"]) if below else (rows[0] if rows else None)
    if chosen is None:
        return {}
    bare_us = min(row["bare_drake_us_per_sample"] for row in rows)
    return {
        "cpu_figures_robots": chosen["robots"],
        "server_cpu_us_per_sample": chosen["server_cpu_us_per_sample"],
        "bare_drake_us_per_sample": bare_us,
        "cpu_ratio": round(chosen["server_cpu_us_per_sample"] / bare_us, 2),
        "feed_cpu_us_per_sample": chosen["feed_us_per_sample"],
        "loadgen_cpu_us_per_sample": chosen["loadgen_cpu_us_per_sample"],
    }


TARGET_ROBOTS = 32
"""Issue 19's target: robots at 1 kHz on this machine, the load generator on the same cores."""


def cpu_budget(figures: dict, cores: int, robots: int = TARGET_ROBOTS, rate_hz: float = 1000.0) -> dict:
    """What ``robots`` at ``rate_hz`` leave per robot-sample of the machine's CPU, for the server and the
    load generator together (``cores`` cores) and for a server in one process (one core: its Python
    holds one interpreter lock), beside what the headline run measured (server + load generator)."""
    if "server_cpu_us_per_sample" not in figures:
        return {}
    samples_per_s = robots * rate_hz
    return {
        "target_robots": robots,
        "cpu_budget_us_per_sample": round(cores * 1e6 / samples_per_s, 1),
        "server_budget_us_per_sample": round(1e6 / samples_per_s, 1),
        "cpu_needed_us_per_sample": round(
            figures["server_cpu_us_per_sample"] + figures["loadgen_cpu_us_per_sample"], 1
        ),
    }


def headline_streams(logs, robots: int, args) -> list[list[bytes]]:
    """The serialized messages of ``robots`` streams as ``run_load`` builds them (the same logs, offsets
    and batch), without their send times."""
    streams = []
    for r in range(robots):
        messages = messages_for(logs[r % len(logs)], args.batch, args.seconds, 997 * r, args.layout)
        streams.append([data for data, _ in serialized(messages, f"bench-{r}")])
    return streams


def transport_floor(streams: list[list[bytes]], bare_us: float, args, cpus: set[int] | None) -> dict:
    """gRPC's own cost for the headline run's load: its robots' ``streams``, at the same pace, to a bare
    grpc.aio server that only reads each message and answers it (``grpc_floor.py``), its CPU per sample
    beside ``bare_us``, the bare Drake calls per sample of this invocation. What a Python gRPC server
    spends before any DigiTact code runs, so the part of the CPU target the chain cannot reach."""
    per_sample = floor_cpu_us_per_message(streams, RATE_HZ / args.batch, cpus=cpus) / args.batch
    return {
        "transport_floor_us_per_sample": round(per_sample, 2),
        "transport_floor_ratio": round(per_sample / bare_us, 2),
    }


def in_process_feed(streams: list[list[bytes]]) -> dict:
    """The headline run's feed without a server: its robots' ``streams`` parsed and fed to as many sessions
    of a service core in this process (no gRPC, no other thread), in the order they were due, its process
    CPU per sample. Beside the server's ``feed`` it shows what running inside the server adds to the same
    work."""
    from digitact.service.api.converters import sample_count
    from digitact.service.api.hosts import LocalSessionHost
    from digitact.service.core.config import ServiceConfig
    from digitact.service.core.core import DigiTactCore

    # The server's own log is discarded (start_server); so is this one's (the cycled logs' wrap is a jump).
    logging.getLogger("digitact").setLevel(logging.ERROR)
    core = DigiTactCore(ServiceConfig())
    host = LocalSessionHost(core)
    sessions = [core.open_session(f"bench-{r}", "last_sample", factory=host.open) for r in range(len(streams))]
    parse = pb.RobotState.FromString
    samples = sum(sample_count(parse(data)) for stream in streams for data in stream)
    started = time.process_time()
    for i in range(max(len(stream) for stream in streams)):
        for session, stream in zip(sessions, streams, strict=True):
            if i < len(stream):
                session.feed_message(parse(stream[i]))
    used = time.process_time() - started
    for session in sessions:
        core.close_session(session)
    return {"in_process_feed_us_per_sample": round(used / samples * 1e6, 2)}


def beside_the_server(logs, rows: list[dict], args, cpus: set[int] | None) -> dict:
    """The headline run's messages once more, without the server: to the bare gRPC server
    (``transport_floor``) and to sessions in this process (``in_process_feed``); {} without runs."""
    figures = cpu_figures(rows)
    if not figures:
        return {}
    streams = headline_streams(logs, figures["cpu_figures_robots"], args)
    return transport_floor(streams, figures["bare_drake_us_per_sample"], args, cpus) | in_process_feed(streams)


def profile_robots(rows: list[dict]) -> int:
    """N for the profiled run: 8, or the largest run below 8 when 8 was not reached."""
    return cpu_figures(rows).get("cpu_figures_robots", CPU_FIGURES_ROBOTS)


HEADER = (
    f"{'robots':>6} {'batch':>5} {'p50 ms':>7} {'p90 ms':>7} {'p99 ms':>7} {'probe p99':>9} {'srv p99':>7} "
    f"{'missing':>7} {'late':>5} {'srv CPU':>7} {'srv us/smp':>10} {'feed us':>7} {'Drake us':>8} {'ratio':>6} "
    f"{'gen us/smp':>10} {'RSS MB':>7}"
)


def format_row(row: dict) -> str:
    return (
        f"{row['robots']:6d} {row['batch']:5d} {row['p50_ms']:7.2f} {row['p90_ms']:7.2f} {row['p99_ms']:7.2f} "
        f"{row['probe_p99_ms']:9.2f} {row['server_p99_ms']:7.2f} {row['missing']:7d} {row['late_sends']:5d} "
        f"{row['server_cpu']:7.0%} {row['server_cpu_us_per_sample']:10.1f} {row['feed_us_per_sample']:7.1f} "
        f"{row['bare_drake_us_per_sample']:8.2f} "
        f"{row['cpu_ratio']:6.2f} {row['loadgen_cpu_us_per_sample']:10.1f} {row['server_rss_mb']:7.0f}"
        + (f"  {row['errors']}" if row["errors"] else "")
    )


def profiled_run(args, target: str, logs, rows: list[dict], server_pid: int, metrics_port: int, model) -> dict:
    """One more run, at 8 robots or the largest below, with py-spy recording the server; prints where the
    flame graph went. Its figures stay out of the headline ones (py-spy takes CPU on the same cores)."""
    n = profile_robots(rows)
    path = PROFILES / f"service_throughput-{n}robots-{args.workers}workers-{time.strftime('%Y%m%d-%H%M%S')}.svg"
    row = run_load(target, logs, n, args.batch, args.seconds, server_pid, metrics_port, args.layout, model, path)
    print(format_row(row) + "  (under py-spy)", flush=True)
    if "profile" in row:
        print(f"profile: flame graph of the server at {n} robots in {row['profile']}")
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=10, help="samples per message (default %(default)s)")
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each run [s]")
    parser.add_argument("--robots", default="1,2,4,8,12,16,24,32,48", help="N to try, in order")
    parser.add_argument("--batches", default="1,5,10,20", help="batch sizes compared at --batch-robots (none: skip)")
    parser.add_argument("--batch-robots", type=int, default=4, help="N for the batch-size comparison")
    parser.add_argument("--workers", type=int, default=0, help="the server's session_workers (0: in its process)")
    parser.add_argument(
        "--chain-threads", type=int, default=4, help="the server's chain_threads (0: on its event loop)"
    )
    parser.add_argument(
        "--inline-samples", type=int, default=50, help="the server's inline_samples (0: every message to the threads)"
    )
    parser.add_argument("--model", help="digit model folder for the server (default: the shipped one)")
    parser.add_argument("--layout", choices=("block", "samples"), default="block", help="how a message holds samples")
    parser.add_argument(
        "--profile", action="store_true", help="one more run at 8 robots (or the largest below) under py-spy"
    )
    parser.add_argument(
        "--stream",
        choices=("simulated", *STREAM_KINDS),
        default="simulated",
        help="the robots' joint readings: as simulated (uniform 1 kHz, exact q and v), or through the sensor "
        "model (exact, noisy_v: a controller's noisy v, no_v: KUKA FRI) with its jittered clock",
    )
    parser.add_argument(
        "--pin",
        action="store_true",
        help="the server on one core, the load generator (and probe) on the others, as when robots stream "
        "from other machines: no thread of the one migrates to the other's core",
    )
    parser.add_argument(
        "--no-floor",
        dest="floor",
        action="store_false",
        help="skip the headline run's messages without the server (gRPC's floor, the feed in this process)",
    )
    args = parser.parse_args()

    model = RobotModel()
    q = home_pose(model)
    logs = session_logs(q)
    if args.stream != "simulated":
        logs = [sensed_log(log, args.stream, seed=200 + i) for i, log in enumerate(logs)]
    port = free_port()
    config = Path(os.environ.get("TMPDIR", "/tmp")) / f"digitact-bench-{port}.yaml"
    metrics_port = free_port()
    config.write_text(
        f"port: {port}\nmetrics_port: {metrics_port}\nchain_threads: {args.chain_threads}\n"
        f"inline_samples: {args.inline_samples}\nsession_workers: {args.workers}\n"
        "service:\n  limits:\n    max_robots: 256\n"
    )
    server_cpus = None
    if args.pin:
        server_cpus, own_cpus = split_cpus()
        os.sched_setaffinity(0, own_cpus)  # the robots' threads, the probe and the Drake timing after each run
    server = start_server("--config", str(config), *(["--model", args.model] if args.model else []), cpus=server_cpus)
    target = f"127.0.0.1:{port}"
    try:
        with DigiTactClient(target) as client:
            wait_serving(client, server)
        rows = []
        print(HEADER)
        best = 0
        for n in [int(x) for x in args.robots.split(",")]:
            row = run_load(target, logs, n, args.batch, args.seconds, server.pid, metrics_port, args.layout, model)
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
            row = run_load(
                target, logs, args.batch_robots, batch, args.seconds, server.pid, metrics_port, args.layout, model
            )
            batch_rows.append(row)
            print(format_row(row), flush=True)
        profile_row = profiled_run(args, target, logs, rows, server.pid, metrics_port, model) if args.profile else None
        beside = beside_the_server(logs, rows, args, server_cpus) if args.floor else {}
    finally:
        stop_server(server)
        config.unlink(missing_ok=True)
    print(
        f"largest N passing (nothing missing, server p99 <= 5 ms, end-to-end p50 <= 5 ms), batch {args.batch}: {best}"
    )
    if beside:
        print(
            "gRPC's floor (a bare grpc.aio server, the same messages): "
            f"{beside['transport_floor_us_per_sample']:.1f} µs per sample, "
            f"{beside['transport_floor_ratio']:.2f} × bare Drake"
        )
        print(
            "the same messages fed to as many sessions in one process (no gRPC): "
            f"{beside['in_process_feed_us_per_sample']:.1f} µs per sample"
        )
    figures = cpu_figures(rows)
    budget = cpu_budget(figures, os.cpu_count() or 1)
    if budget:
        print(
            f"{budget['target_robots']} robots × 1 kHz on {os.cpu_count()} cores leave "
            f"{budget['cpu_budget_us_per_sample']:g} µs of CPU per robot-sample for the server and the load "
            f"generator together ({budget['server_budget_us_per_sample']:g} µs for a server in one process); "
            f"measured at {figures['cpu_figures_robots']} robots: {budget['cpu_needed_us_per_sample']:g} µs"
        )
    result = {
        "benchmark": "service_throughput",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "date": time.strftime("%Y-%m-%d"),
        "batch": args.batch,
        "session_workers": args.workers,
        "chain_threads": args.chain_threads,
        "inline_samples": args.inline_samples,
        "layout": args.layout,
        "pinned": bool(args.pin),
        "stream": args.stream,
        "largest_n": best,
        **figures,
        **budget,
        **beside,
        "runs": rows,
        "batch_comparison": batch_rows,
        "profile_run": profile_row,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
