"""The server's cost of the message that ends a digit, which a digit's latency waits for.

One session of the service core (no gRPC) is fed a fast-physics session of ``--digits`` digits as a robot
sends it: blocks of 10 samples, and one sample at a time while the replies' ``flush`` hint is on (a touch
may be ending), as ``digit_latency.py``'s robots and the LCM bridge do; ``--no-flush-hint``: blocks of 10
throughout. For each digit, the CPU time (this thread's) of the message whose feed published it, beside
the median of all other messages, and how many digits were classified ahead (while their touch was
ending, from the end of the message that showed it, in the core's own thread: its CPU
is not the feeding thread's, which only waits for it if it is not done). Prints a table, then one JSON
object.

    python benchmarks/digit_message.py [--digits 12] [--no-flush-hint]
"""

import argparse
import json
import platform
import time

import numpy as np
import torch

from digitact.clients.replay import log_batches
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.api.converters import feed_message
from digitact.service.core.core import DigiTactCore
from digitact.service.models import RobotModel
from digitact_client.events import DigitEvent
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.samples import block_to_proto


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--digits", type=int, default=12)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--no-flush-hint", dest="flush_hint", action="store_false")
    args = parser.parse_args()
    torch.set_num_threads(1)  # as the service runs it
    model = RobotModel()
    core = DigiTactCore(robot_model=model)
    order = np.random.default_rng(args.seed).integers(0, 10, args.digits).tolist()
    log, _ = fast_session_log(home_pose(model), order, seed=args.seed)
    # Messages are built as the feed goes (their size follows the hint), outside the timing.
    whole = next(iter(log_batches(log, log.num_samples, speed=0)))
    session = core.new_local_session("digit-message")
    published: list = []
    publish = session.publish
    session.publish = lambda payload: (published.append(payload), publish(payload))
    clock = time.thread_time_ns
    digit_costs, other_costs = [], []
    k, n = 0, log.num_samples
    while k < n:
        size = 1 if args.flush_hint and session.touch_ending else 10
        message = pb.RobotState(
            robot_id="digit-message",
            reply=pb.ESTIMATE_REPLY_LAST_SAMPLE,
            block=block_to_proto(whole.rows(k, min(k + size, n))),
        )
        before = len(published)
        started = clock()
        feed_message(session, message)
        cost = (clock() - started) * 1e-6
        digits = sum(isinstance(p, DigitEvent) for p in published[before:])
        (digit_costs if digits else other_costs).append(cost)
        k += size
    recognizer = session.recognizer
    digits = [p for p in published if isinstance(p, DigitEvent)]
    figures = {
        "benchmark": "digit_message",
        "machine": f"{platform.machine()}, {torch.get_num_threads()} torch thread",
        "date": time.strftime("%Y-%m-%d"),
        "flush_hint": args.flush_hint,
        "digits": len(digits),
        # In order, when every digit came out once (else not scored).
        "digits_right": int(sum(d.digit == want for d, want in zip(digits, order, strict=True)))
        if len(digits) == len(order)
        else None,
        "classified_ahead": recognizer.classified_ahead,
        "digit_message_ms_median": round(float(np.median(digit_costs)), 3),
        "digit_message_ms_max": round(float(np.max(digit_costs)), 3),
        "other_message_ms_median": round(float(np.median(other_costs)), 3),
        "other_message_ms_max": round(float(np.max(other_costs)), 3),
        "messages": len(digit_costs) + len(other_costs),
    }
    print(
        f"{len(digits)} digits ({figures['digits_right']} right), {figures['messages']} messages, flush hint "
        f"{'followed' if args.flush_hint else 'ignored'}; {recognizer.classified_ahead} classified ahead"
    )
    print(
        f"message that ends a digit: median {figures['digit_message_ms_median']:.2f} ms CPU, "
        f"max {figures['digit_message_ms_max']:.2f} ms"
    )
    print(
        f"every other message:       median {figures['other_message_ms_median']:.2f} ms CPU, "
        f"max {figures['other_message_ms_max']:.2f} ms"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
