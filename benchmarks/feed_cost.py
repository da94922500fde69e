"""Where a robot-sample's server CPU goes before gRPC: parsing, checks and conversions, and the chain.

One session of the service core (no gRPC) is fed a fast-physics session's RobotState messages (blocks of
``--batch`` samples, serialized beforehand as a robot would send them), and separately the recognizer
alone gets the same samples as arrays. Process CPU time per sample for both, and their difference: what
parsing, the edge's checks, the conversions and the replies cost on top of the chain. What the server
spends beyond this (``service_throughput.py``'s CPU per robot-sample) is gRPC's per-message work.

With ``--commanded`` every message also carries ``q_commanded`` (the held arm's constant commanded
position, as a robot streams it): what its checks and the motion-hint rule add at the edge. With
``--stream`` the session is streamed as a real robot's sensors report it (``service_throughput.py``'s
``--stream``: link-side torques with noise, encoder noise, a jittered clock; ``noisy_v`` a controller's
noisy v, ``no_v`` none, which the split estimator takes).

    python benchmarks/feed_cost.py [--batch 10] [--seconds 12] [--commanded] [--stream noisy_v]
"""

import argparse
import json
import time

import numpy as np
from service_throughput import messages_for, sensed_log  # benchmarks/ is on sys.path when this script runs

from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sensors import STREAM_KINDS
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.api.hosts import LocalSessionHost
from digitact.service.core.config import ServiceConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.models import RobotModel
from digitact.service.recognition.recognizer import DigitRecognizer
from digitact.service.samples import SampleBatch
from digitact_client.generated import digitact_pb2 as pb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--commanded", action="store_true", help="messages carry q_commanded too")
    parser.add_argument(
        "--stream",
        choices=["simulated", *STREAM_KINDS],
        default="simulated",
        help="the simulator's own stream (default), or as a robot streaming this kind reports it",
    )
    args = parser.parse_args()
    model = RobotModel()
    log = fast_session_log(home_pose(model), [1, 2, 3], seed=3)[0]
    if args.stream != "simulated":
        log = sensed_log(log, args.stream, seed=1)
    messages = messages_for(log, args.batch, args.seconds, 0)
    if args.commanded:
        for message in messages:
            message.block.q_commanded.extend(list(log.q[0]) * len(message.block.t))
    data = [m.SerializeToString() for m in messages]
    samples = sum(len(m.block.t) for m in messages)
    core = DigiTactCore(ServiceConfig(), robot_model=model)

    session = core.open_session("feed-cost", "last_sample", factory=LocalSessionHost(core).open)
    started = time.process_time()
    for raw in data:
        session.feed_message(pb.RobotState.FromString(raw))
    fed_us = (time.process_time() - started) / samples * 1e6
    core.close_session(session)

    recognizer = DigitRecognizer(model, core.digit_model, core.config.recognizer)
    arrays = []
    for message in messages:
        # The same samples as the session's checks leave them: (n,) t and (n, 7) columns.
        block = message.block
        n = len(block.t)
        arrays.append(SampleBatch(*(columns(getattr(block, name), n) for name in ("t", "q", "v", "tau_measured"))))
    started = time.process_time()
    for batch in arrays:
        recognizer.feed(batch)
    chain_us = (time.process_time() - started) / samples * 1e6
    # The samples the chain took in quiet runs (compiled: nothing started or ended in them).
    quiet_share = recognizer.pipeline.quiet_samples / samples

    print(f"{samples} samples in messages of {args.batch}, process CPU per sample:")
    print(f"  parse + checks + conversions + chain + reply: {fed_us:6.1f} µs")
    print(f"  the chain alone (recognizer.feed):            {chain_us:6.1f} µs")
    print(f"  on top of the chain:                          {fed_us - chain_us:6.1f} µs")
    print(f"  samples the chain took in quiet runs:         {100 * quiet_share:6.1f} %")
    figures = {"batch": args.batch, "samples": samples, "feed_us": fed_us, "chain_us": chain_us}
    figures["quiet_share"] = round(quiet_share, 4)
    print(json.dumps(figures | {"commanded": args.commanded, "stream": args.stream}))


def columns(values, n: int) -> np.ndarray | None:
    """A repeated field as a float array: (n,) for one value per sample, else (n, values / n); None
    for an empty one (a stream without v)."""
    if len(values) == 0:
        return None
    array = np.asarray(values, float)
    return array if array.size == n else array.reshape(n, -1)


if __name__ == "__main__":
    main()
