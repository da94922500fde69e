"""A session worker's floor: CPU per round trip of a bare pipe between two processes, busy and idle.

A session worker (``session_workers`` > 0) gets each message of a robot through a multiprocessing pipe
and sends its replies back while the server's thread waits: one round trip per message. This benchmark
does only that, with the worker's message shapes (a ~1 KB message out; ten ~200-byte replies back) and
nothing else, in two ways: back to back (both processes stay awake) and paced at one message every
``--period-ms`` (as a robot's 10-sample blocks at 1 kHz arrive: both processes fall asleep between
messages and are woken by each one). The difference is what waking a sleeping process costs on this
machine; it is paid twice per message (the worker, then the server's waiting thread), per robot.
Compare with ``service_throughput.py --workers 2``'s server CPU per robot-sample times 10.

    python benchmarks/worker_pipe.py [--messages 1000] [--period-ms 10]
"""

import argparse
import json
import multiprocessing
import time

MESSAGE = b"m" * 1100  # a SampleBlock of 10 samples serialized, about
REPLIES = [b"r" * 200] * 10  # ten WrenchEstimates


def echo(connection) -> None:
    """The bare worker: answers every message as a session worker does; to "mark" and "stop" (then it
    ends) with its CPU so far, so the parent can split its runs (``time.process_time``: ns resolution
    where os.times() has 10 ms)."""
    while True:
        op, _ = connection.recv()
        if op in ("mark", "stop"):
            connection.send(time.process_time())
            if op == "stop":
                return
            continue
        connection.send(("ok", REPLIES, []))


def run(connection, messages: int, period_s: float) -> dict:
    """``messages`` round trips, each started ``period_s`` after the one before (0: back to back): wall
    time and CPU of both sides per round trip, in µs."""
    connection.send(("mark", None))
    child0 = connection.recv()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    due = wall0
    for _ in range(messages):
        if period_s:
            due += period_s
            time.sleep(max(0.0, due - time.perf_counter()))
        connection.send(("feed", MESSAGE))
        connection.recv()
    cpu1, wall1 = time.process_time(), time.perf_counter()
    connection.send(("mark", None))
    child1 = connection.recv()
    return {
        "period_ms": period_s * 1e3,
        "round_trip_wall_us": None if period_s else round((wall1 - wall0) / messages * 1e6, 1),
        "server_side_cpu_us": round((cpu1 - cpu0) / messages * 1e6, 1),
        "worker_side_cpu_us": round((child1 - child0) / messages * 1e6, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--messages", type=int, default=1000, help="round trips per run")
    parser.add_argument("--period-ms", type=float, default=10.0, help="the paced run's time between messages")
    args = parser.parse_args()
    context = multiprocessing.get_context("spawn")  # as the server starts its workers
    parent, child = context.Pipe()
    worker = context.Process(target=echo, args=(child,))
    worker.start()
    try:
        rows = [run(parent, args.messages, 0.0), run(parent, args.messages, args.period_ms / 1e3)]
    finally:
        parent.send(("stop", None))
        parent.recv()
        worker.join(10)
    busy, paced = rows
    print(f"{'':28s} server side  worker side  (CPU per round trip, µs)")
    print(f"{'back to back':28s} {busy['server_side_cpu_us']:11.1f}  {busy['worker_side_cpu_us']:11.1f}")
    label = f"one every {args.period_ms:g} ms (woken)"
    print(f"{label:28s} {paced['server_side_cpu_us']:11.1f}  {paced['worker_side_cpu_us']:11.1f}")
    woken = paced["server_side_cpu_us"] + paced["worker_side_cpu_us"]
    awake = busy["server_side_cpu_us"] + busy["worker_side_cpu_us"]
    print(f"waking both sides costs {woken - awake:.1f} µs of CPU per message ({woken / 10:.1f} µs per sample "
          f"in blocks of 10, against {awake / 10:.1f} awake)")  # fmt: skip
    print(json.dumps({"benchmark": "worker_pipe", "date": time.strftime("%Y-%m-%d"), "runs": rows,
                      "wake_cost_us_per_message": round(woken - awake, 1)}))  # fmt: skip


if __name__ == "__main__":
    main()
