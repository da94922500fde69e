"""Digit latency: from lift-off in a robot's stream to the digit event at a subscriber, p50/p99, by stage.

The server, the robots (threads of this process) and a subscriber run in three processes: ``--robots``
robots each replay, in real time at 1 kHz, a fast-physics session of ``--digits`` digits in blocks of 10
samples, as a bridge sends them, following the replies' flush hint (after it, samples go one at a time;
``--no-flush-hint``: blocks throughout), and a subscriber process stamps every digit event as it
arrives. Times are wall clock (the same in every process here): each message's send time, the
server's ``published_at`` and the arrival. Lift-off is the simulated finger's (the session's labels);
the whole latency is the event's arrival minus the send time of the lift-off sample, and it is also
reported in four stages that follow one another: the finger off until the sample that shows the touch
over (the detection window and the segmenter's hold, ``merge_gap_s``: stream time); that sample's wait
for its message (batching); from its send to the server's publish (transport in, the chain,
classification); from the publish to the subscriber. A probe process that only sleeps in 10 ms steps
runs beside and reports how late this machine wakes it. Prints a table, then one JSON object.

``--background-robots M`` adds M robots that stream as the throughput benchmark's do (fast-physics
sessions with digits, blocks of 10, serialized beforehand so that they cost this process little), so the
latency of the drawing robots' digits is measured with 5 + M robots connected; a replay that follows the
flush hint sample by sample costs too much here to be run for 16 or 32 robots itself.

    python benchmarks/digit_latency.py [--robots 5] [--digits 40] [--no-flush-hint] [--chain-threads 4]
                                       [--watch-samples 10] [--background-robots 0] [--pin]
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path

import grpc
import numpy as np

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.models import RobotModel
from digitact.service.recognition.segmentation import SegmenterConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_throughput import (
    Robot,
    free_port,
    messages_for,
    raw_state_stream,
    serialized,
    session_logs,
    split_cpus,
    start_probe,
    start_server,
    stop_server,
    wait_serving,
)

SUBSCRIBER = """
import json, sys, time
from digitact.clients.client import DigiTactClient
with DigiTactClient(sys.argv[1]) as client:
    client.wait_until_serving(120)
    print("ready", flush=True)
    for event in client.events(kinds=["digit"]):
        arrived = time.time()
        line = [event.robot_id, event.payload.t_end, event.payload.digit, arrived, event.event.published_at]
        print(json.dumps(line), flush=True)
"""


STAGES = {
    "from lift-off": "lift_off",
    "finger off until the touch's end is known": "detection_and_hold",
    "batching: that sample waits for its message": "batching",
    "server: transport in, chain, classification": "server",
    "fan-out and transport to the subscriber": "fan_out",
}
"""The stages a digit's latency is reported in: the first is the whole, from the send of the lift-off
sample to the event at the subscriber; the other four follow one another from the finger's lift-off."""


WATCH_SAMPLES = 10
"""Samples of each block at which a robot following the hint looks for it: all of them, as the LCM bridge
does (it decides at every sample it receives). Before 2026-12-15's last runs: the first 4 only, which let
a hint whose reply came later than 4 ms wait for the block's end (the batching stage's 9 ms p99)."""


def start_subscriber(target: str) -> tuple[subprocess.Popen, list[tuple[str, float, int, float, float]]]:
    """A subscriber in its own process; its (robot, t_end, digit, arrival, published_at) lines (wall clock,
    the same in every process here) land in the returned list."""
    process = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, target], stdout=subprocess.PIPE, text=True)
    received: list[tuple[str, float, int, float, float]] = []
    if process.stdout.readline().strip() != "ready":
        raise RuntimeError("the subscriber process did not start")

    def read() -> None:
        for line in process.stdout:
            received.append(tuple(json.loads(line)))

    threading.Thread(target=read, daemon=True).start()
    return process, received


def session(q, digits: int, seed: int):
    """A fast-physics session: its robot log (with noise) and the digits' true (lift-off time, digit)."""
    order = np.random.default_rng(seed).integers(0, 10, digits).tolist()
    log, labels = fast_session_log(q, order, seed)
    return log, labels["label_t_end"], labels["label_digit"]


def background_messages(q, robots: int, seconds: float) -> list[list[tuple[bytes, float]]]:
    """``robots`` streams of ``seconds`` as the throughput benchmark sends them: fast-physics sessions with
    digits, blocks of 10, serialized now (robot ids ``background-<r>``)."""
    logs = session_logs(q, min(robots, 4))
    return [
        serialized(messages_for(logs[r % len(logs)], 10, seconds, 997 * r), f"background-{r}") for r in range(robots)
    ]


def start_background(target: str, streams: list[list[tuple[bytes, float]]]) -> list[Robot]:
    """The background robots' streams, started now (their first block due in a second)."""
    channels = [grpc.insecure_channel(target) for _ in range(max(1, len(streams) // 8))]
    start_at = time.perf_counter() + 1.0
    robots = [Robot(raw_state_stream(channels[r % len(channels)]), m, 10, start_at) for r, m in enumerate(streams)]
    for robot in robots:
        robot.start()
    return robots


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", type=int, default=5, help="robots streaming at once (default %(default)s)")
    parser.add_argument("--digits", type=int, default=40, help="digits per robot (default %(default)s)")
    parser.add_argument(
        "--watch-samples",
        type=int,
        default=WATCH_SAMPLES,
        help="samples of each block at which a robot looks for the flush hint (default %(default)s: all)",
    )
    parser.add_argument(
        "--chain-threads", type=int, default=4, help="the server's chain_threads (0: on its event loop)"
    )
    parser.add_argument(
        "--no-flush-hint",
        dest="flush_hint",
        action="store_false",
        help="send blocks of 10 throughout, ignoring the replies' flush hint",
    )
    parser.add_argument(
        "--background-robots",
        type=int,
        default=0,
        help="more robots streaming pre-serialized blocks of 10 meanwhile (default %(default)s)",
    )
    parser.add_argument(
        "--pin",
        action="store_true",
        help="the server on one core, the robots, the subscriber and the probe on the others (as robots "
        "streaming from other machines would leave it)",
    )
    args = parser.parse_args()
    server_cpus = None
    if args.pin:
        server_cpus, own_cpus = split_cpus()
        os.sched_setaffinity(0, own_cpus)  # the robots' threads; the subscriber and the probe inherit it
    q = home_pose(RobotModel())
    sessions = [session(q, args.digits, seed=200 + r) for r in range(args.robots)]
    background = background_messages(q, args.background_robots, max(log.t[-1] for log, _, _ in sessions) + 2.0)
    port = free_port()
    config = Path(os.environ.get("TMPDIR", "/tmp")) / f"digitact-latency-{port}.yaml"
    config.write_text(f"port: {port}\nchain_threads: {args.chain_threads}\n")
    server = start_server("--config", str(config), cpus=server_cpus)
    target = f"127.0.0.1:{port}"
    sent: dict[str, list[tuple[float, float]]] = {}  # per robot: (last sample's t, wall time sent)
    started_at: dict[str, float] = {}  # per robot: wall time its first sample was due
    subscriber = probe = None
    try:
        with DigiTactClient(target) as client:
            wait_serving(client, server)
            subscriber, received = start_subscriber(target)
            time.sleep(0.5)
            probe = start_probe(max(log.t[-1] for log, _, _ in sessions))

            def stream(name, log):
                record = sent[name] = []
                whole = next(iter(log_batches(log, log.num_samples, speed=0)))
                hint = [False]  # the last reply's flush hint

                def wait_until(k, started):
                    delay = float(log.t[k] - log.t[0]) - (time.time() - started)
                    if delay > 0:
                        time.sleep(delay)

                def batches():
                    # Blocks of 10, each sent when its last sample is due. Following the flush hint, as the
                    # LCM bridge does, which checks it at every sample it receives: the samples are taken one
                    # at a time and the block goes early once the hint is on (then each sample goes alone
                    # while it stays on).
                    started, k, n = time.time(), 0, log.num_samples
                    started_at[name] = started - float(log.t[0])
                    while k < n:
                        end, k1 = min(k + 10, n), k
                        while k1 < end:
                            if args.flush_hint and k1 - k < args.watch_samples:
                                wait_until(k1, started)
                                k1 += 1
                                if hint[0]:
                                    break
                            else:
                                wait_until(end - 1, started)
                                k1 = end
                        record.append((float(log.t[k1 - 1]), time.time()))
                        yield whole.rows(k, k1)
                        k = k1

                for reply in client.stream_robot_state(name, batches(), reply="last_sample"):
                    hint[0] = reply.flush

            threads = [
                threading.Thread(target=stream, args=(f"robot-{r}", log)) for r, (log, _, _) in enumerate(sessions)
            ]
            others = start_background(target, background)
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            for other in others:
                other.join(30)
            if errors := [repr(other.error) for other in others if other.error]:
                print(f"background robots failed: {errors[:3]}")
            time.sleep(1.0)
        _, probe_p99 = (float(x) for x in probe.communicate(timeout=60)[0].split())
    finally:
        for process in (subscriber, probe):
            if process is not None and process.poll() is None:
                process.terminate()
                process.wait(30)
        stop_server(server)
        config.unlink(missing_ok=True)
    hold = SegmenterConfig().merge_gap_s
    stages = {name: [] for name in STAGES}
    right = matched = 0
    for r, (robot_log, t_lift, digit) in enumerate(sessions):
        name = f"robot-{r}"
        log_t = robot_log.t
        t_sent = np.array([t for t, _ in sent[name]])
        wall = np.array([w for _, w in sent[name]])

        def sent_at(t, t_sent=t_sent, wall=wall):
            # When the sample at robot time t left here: the send time of the message that carried it.
            return wall[min(int(np.searchsorted(t_sent, t - 1e-9)), wall.size - 1)]

        for robot, event_t_end, event_digit, arrived, published in received:
            if robot != name:
                continue
            k = int(np.argmin(np.abs(t_lift - event_t_end)))
            if abs(t_lift[k] - event_t_end) > 0.3:
                continue
            matched += 1
            right += int(event_digit == digit[k])
            # The sample that shows the finger stayed off for the merge gap: the first one past it, by the
            # segmenter's own test (t − t_end > gap: a search for t_end + gap found the sample after it
            # whenever the two rounded alike, a block's wait where there was none).
            after = int(np.searchsorted(log_t, event_t_end))
            past = np.flatnonzero(log_t[after:] - event_t_end > hold)
            settle = float(log_t[after + int(past[0])] if past.size else log_t[-1])
            due = started_at[name]  # + t: when the robot measured the sample at t
            for stage, seconds in (
                ("from lift-off", arrived - sent_at(t_lift[k])),
                ("finger off until the touch's end is known", settle - t_lift[k]),
                ("batching: that sample waits for its message", sent_at(settle) - (due + settle)),
                ("server: transport in, chain, classification", published - sent_at(settle)),
                ("fan-out and transport to the subscriber", arrived - published),
            ):
                stages[stage].append(seconds * 1e3)
    drawn = args.robots * args.digits
    hint = "following the replies' flush hint" if args.flush_hint else "blocks of 10 throughout"
    beside = f", beside {args.background_robots} background robots" if args.background_robots else ""
    print(
        f"{drawn} digits drawn by {args.robots} robots streaming at 1 kHz in real time ({hint}{beside}); "
        f"{matched} matched"
    )
    print(f"{'stage':<46} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7}")
    figures = {}
    for stage, values in stages.items():
        values = np.array(values)
        p50, p99 = float(np.median(values)), float(np.percentile(values, 99))
        figures[STAGES[stage]] = {"p50_ms": p50, "p99_ms": p99}
        print(f"{stage:<46} {p50:7.1f} {p99:7.1f} {values.max():7.1f}")
    print(f"digits right: {right}/{matched}; this machine woke a sleeping probe up to {probe_p99:.1f} ms late (p99)")
    lift = np.array(stages["from lift-off"])
    after_hold = np.array(stages["server: transport in, chain, classification"]) + np.array(
        stages["fan-out and transport to the subscriber"]
    )
    result = {
        "benchmark": "digit_latency",
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "date": time.strftime("%Y-%m-%d"),
        "robots": args.robots,
        "background_robots": args.background_robots,
        "pinned": bool(args.pin),
        "digits": matched,
        "flush_hint": args.flush_hint,
        "chain_threads": args.chain_threads,
        "watch_samples": args.watch_samples,
        "hold_ms": hold * 1e3,
        "lift_off_p50_ms": float(np.median(lift)),
        "lift_off_p99_ms": float(np.percentile(lift, 99)),
        "after_hold_p50_ms": float(np.median(after_hold)),
        "after_hold_p99_ms": float(np.percentile(after_hold, 99)),
        "stages": figures,
        "accuracy": right / max(matched, 1),
        "probe_p99_ms": probe_p99,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
