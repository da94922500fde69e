"""gRPC's own floor: server CPU per message of a bare grpc.aio bidirectional stream doing nothing.

The server (its own process) takes each message of the stream as bytes and answers with one small reply
(``--no-reply``: none), so its CPU is what grpc.aio in Python costs per message at this load, before
any DigiTact code. The load is the service benchmark's: ``--streams`` robots each sending a message of
``--bytes`` (a SampleBlock of 10 samples is ≈ 900 bytes) every 10 ms. Compare with
``service_throughput.py``'s server CPU per robot-sample times the samples per message.

    python benchmarks/grpc_floor.py [--streams 8] [--seconds 6] [--no-reply]
"""

import argparse
import asyncio
import json
import os
import subprocess
import sys
import threading
import time

import grpc

SERVICE, METHOD = "floor.Echo", "Stream"
REPLY = b"r" * 120  # about a WrenchEstimate


def serve(port: int, reply: bool) -> None:
    """The bare server: reads every message, answers each with REPLY (or nothing)."""

    async def stream(request_iterator, context):
        async for _ in request_iterator:
            if reply:
                yield REPLY

    async def run() -> None:
        server = grpc.aio.server()
        handler = grpc.stream_stream_rpc_method_handler(stream)
        server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(SERVICE, {METHOD: handler}),))
        server.add_insecure_port(f"127.0.0.1:{port}")
        await server.start()
        print("ready", flush=True)
        await server.wait_for_termination()

    asyncio.run(run())


def floor_cpu_us_per_message(
    streams: list[list[bytes]], rate_hz: float, *, reply: bool = True, cpus: set[int] | None = None
) -> float:
    """Server CPU [µs] per message of the bare server (its own process, on ``cpus`` when given) while one
    stream per entry of ``streams`` sends those messages, ``rate_hz`` a second each, and reads the replies."""
    # Only here, not in the bare server process: service_throughput imports the project (Drake, ...).
    from service_throughput import free_port, process_cpu_seconds  # benchmarks/ is on sys.path

    port = free_port()
    command = [sys.executable, __file__, "--serve", str(port), *([] if reply else ["--no-reply"])]
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    server = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, preexec_fn=pin)
    try:
        if server.stdout.readline().strip() != "ready":
            sys.exit("the bare server did not start")
        channel = grpc.insecure_channel(f"127.0.0.1:{port}")
        call = channel.stream_stream(f"/{SERVICE}/{METHOD}")
        started = time.perf_counter() + 0.5  # every stream open before the first message is due

        def robot(payloads: list[bytes]) -> None:
            def messages():
                for i, payload in enumerate(payloads):
                    delay = started + i / rate_hz - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    yield payload

            for _ in call(messages()):
                pass

        robots = [threading.Thread(target=robot, args=(payloads,)) for payloads in streams]
        for thread in robots:
            thread.start()
        time.sleep(max(0.0, started - time.perf_counter()))
        before = process_cpu_seconds(server.pid)
        for thread in robots:
            thread.join()
        used = process_cpu_seconds(server.pid) - before
        channel.close()
    finally:
        server.terminate()
        server.wait(10)
    return used / sum(len(payloads) for payloads in streams) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--rate", type=float, default=100.0, help="messages per second per stream")
    parser.add_argument("--bytes", type=int, default=900)
    parser.add_argument("--no-reply", dest="reply", action="store_false")
    parser.add_argument("--serve", type=int, help=argparse.SUPPRESS)  # the server process's own entry
    args = parser.parse_args()
    if args.serve:
        serve(args.serve, args.reply)
        return
    count = int(args.rate * args.seconds)
    streams = [[b"s" * args.bytes] * count for _ in range(args.streams)]
    per_message_us = floor_cpu_us_per_message(streams, args.rate, reply=args.reply)
    print(f"{args.streams} streams × {args.rate:g} messages/s of {args.bytes} bytes, reply: {args.reply}")
    print(f"server CPU per message: {per_message_us:.0f} µs ({args.streams * count} messages)")
    print(json.dumps({"streams": args.streams, "reply": args.reply, "server_cpu_us_per_message": per_message_us}))


if __name__ == "__main__":
    main()
