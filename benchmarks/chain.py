"""The whole per-robot chain in one process: time per sample fed one by one and in blocks.

One simulated session at the home pose (fast physics: three digits, an arm tap or push, a free motion,
sensor noise), fed through a DigitRecognizer — observer, pad wrench, baseline, segmentation, touch
events and the shipped classifier at every lift-off — one sample per ``step`` and in blocks of 10
and 40 per ``step_block`` (what the service does with a message). Each way is run ``--repeats`` times
and the best run is kept. Prints a table, then one JSON object on the last line.

    python benchmarks/chain.py [--repeats 3]
"""

import argparse
import json
import time

import numpy as np
import torch

from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.models import RobotModel
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.recognizer import DigitRecognizer


def busy_session(model: RobotModel) -> dict:
    rng = np.random.default_rng(5)
    plan = plan_session(
        Writer.random("chain-writer", rng),
        [(d, Variant()) for d in (3, 8, 1)],
        home_pose(model),
        rng,
        config=SessionConfig(taps=2, motions=1),
    )
    log = simulate_session(plan, fast=True)
    log["tau_measured"] = log["tau_measured"] + rng.normal(0.0, 0.02, log["tau_measured"].shape)
    return log


def seconds_per_sample(recognizer: DigitRecognizer, log: dict, block: int) -> float:
    """Wall time per sample of one pass over ``log`` (block 0: ``step`` per sample)."""
    t, q, v, tau = log["t"], log["q"], log["v"], log["tau_measured"]
    recognizer.reset()
    started = time.perf_counter()
    if block == 0:
        for k in range(t.size):
            recognizer.step(t[k], q[k], v[k], tau[k])
    else:
        for start in range(0, t.size, block):
            part = slice(start, start + block)
            recognizer.step_block(t[part], q[part], v[part], tau[part])
    return (time.perf_counter() - started) / t.size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)  # as the service runs it
    model = RobotModel()
    log = busy_session(model)
    recognizer = DigitRecognizer(model, load_default_model())
    ways = {"one by one": 0, "blocks of 10": 10, "blocks of 40": 40}
    figures = {}
    for name, block in ways.items():
        figures[name] = min(seconds_per_sample(recognizer, log, block) for _ in range(args.repeats)) * 1e6
    print(f"{log['t'].size} samples ({log['t'][-1]:.0f} s of session), best of {args.repeats}:")
    for name, us in figures.items():
        print(f"  {name:14s} {us:6.1f} µs per sample")
    print(
        json.dumps(
            {
                "samples": int(log["t"].size),
                "per_sample_us": round(figures["one by one"], 2),
                "block10_per_sample_us": round(figures["blocks of 10"], 2),
                "block40_per_sample_us": round(figures["blocks of 40"], 2),
            }
        )
    )


if __name__ == "__main__":
    main()
