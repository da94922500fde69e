"""The whole per-robot chain in one process: CPU time per sample fed one by one and in blocks, with
the dynamics at keyframes and without.

One simulated session at the home pose (fast physics: three digits, an arm tap or push, a free motion,
torque noise), fed through a DigitRecognizer — observer, pad wrench, baseline, segmentation, touch
events and the shipped classifier at every lift-off — ``DigitRecognizer.feed`` with batches of one
sample and of 10 and 40 (what the service does with a message). Two streams: the session as
simulated (exact v: the momentum observer) and the same through the sensors (2 µrad encoder noise,
a controller's noisy v, jitter and drops at 1 kHz: the split estimator). Each runs with keyframes
(``MomentumObserverConfig.keyframe_rad``, the default) and with every sample evaluated exactly
(``keyframe_rad`` 0, as before keyframes), interleaved, ``--repeats`` times; each sample's least time
over the runs is kept. Times are the process's CPU time (what the VM's jitter does not blur), split into the samples
where the arm holds still and those where it moves (true joint speed above 0.03 rad/s); beside them
the fraction of samples whose dynamics needed Drake calls, and the bare Drake calls per sample
(``estimator.py``'s ``time_bare_drake``, every sample exact). Prints a table, then one JSON object on
the last line.

    python benchmarks/chain.py [--repeats 3]
"""

import argparse
import json
import time
from dataclasses import replace

import numpy as np
import torch
from estimator import time_bare_drake  # benchmarks/ is on sys.path when this script runs

from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.models import RobotModel
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig
from digitact.service.samples import SampleBatch

MOVING_RAD_S = 0.03
"""A sample is ``moving`` when a true joint speed exceeds this (the observers' own motion threshold)."""
WAYS = {"one by one": 0, "blocks of 10": 10, "blocks of 40": 40}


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


def streams(model: RobotModel) -> dict[str, tuple[dict, np.ndarray]]:
    """{name: (log, (n,) bool moving)}: the session as simulated, and through the sensors."""
    clean = busy_session(model)
    sensed = SensorModel(stream_sensor(SensorConfig(), "noisy_v", 1000.0), seed=5).apply(clean)
    # The sensors' samples fall between the physics steps: the arm's true speed at the step in progress.
    index = np.clip(np.searchsorted(clean["t"], sensed["t"], side="right") - 1, 0, clean["t"].size - 1)
    moving = np.abs(clean["v"]).max(axis=1) > MOVING_RAD_S
    return {"exact v": (clean, moving), "sensors, noisy v": (sensed, moving[index])}


def one_pass(recognizer: DigitRecognizer, log: dict, block: int) -> tuple[np.ndarray, np.ndarray]:
    """((n,) CPU seconds per sample, (n,) bool: the sample's dynamics needed Drake) of one pass over
    ``log`` (block 0: a batch of one per sample, each timed; else each batch of ``block`` timed and
    shared by its samples, and the Drake flags are the batch's share). The batches are made
    beforehand, as the service's checks make them from a message."""
    t, q, v, tau = log["t"], log["q"], log["v"], log["tau_measured"]
    estimator = recognizer.pipeline.estimator
    clock = time.process_time_ns
    recognizer.reset()
    cost = np.empty(t.size)
    drake = np.empty(t.size)
    size = max(block, 1)
    parts = [slice(start, start + size) for start in range(0, t.size, size)]
    batches = [SampleBatch(t[part], q[part], v[part], tau[part]) for part in parts]
    feed = recognizer.feed
    for part, batch in zip(parts, batches, strict=True):
        samples, reused = estimator.keyframe_counts
        started = clock()
        feed(batch)
        cost[part] = (clock() - started) / len(batch)
        samples_after, reused_after = estimator.keyframe_counts
        if block == 0:
            drake[part] = (samples_after - samples) > (reused_after - reused)  # any of its keyframes missed
        else:
            drake[part] = 1.0 - (reused_after - reused) / max(samples_after - samples, 1)
    return cost * 1e-9, drake


def summary(cost: np.ndarray, drake: np.ndarray, moving: np.ndarray) -> dict[str, float]:
    """CPU µs per sample and the Drake-call fraction, holding / moving / all."""
    out = {}
    for name, where in (("holding", ~moving), ("moving", moving), ("all", np.ones_like(moving))):
        out[f"{name}_us"] = round(float(cost[where].mean()) * 1e6, 2)
        out[f"{name}_drake_fraction"] = round(float(drake[where].mean()), 4)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)  # as the service runs it
    model = RobotModel()
    classifier = load_default_model()
    configs = {"keyframes": RecognizerConfig(), "exact": RecognizerConfig()}
    observer = configs["exact"].pipeline.estimator.observer
    configs["exact"].pipeline.estimator.observer = replace(observer, keyframe_rad=0.0)
    figures: dict = {}
    logs = streams(model)
    for stream, (log, moving) in logs.items():
        recognizers = {name: DigitRecognizer(model, classifier, config) for name, config in configs.items()}
        for way, block in WAYS.items():
            costs: dict[str, list] = {name: [] for name in configs}
            drake: dict[str, np.ndarray] = {}  # the same in every run: the keyframes are deterministic
            for _ in range(args.repeats):
                for name, recognizer in recognizers.items():  # interleaved: both see the same machine
                    cost, drake[name] = one_pass(recognizer, log, block)
                    costs[name].append(cost)
            # Each sample's least cost over the runs: what another process's burst added is gone, what
            # every run pays (a classification at lift-off, a Drake call) stays.
            best = {name: summary(np.min(costs[name], axis=0), drake[name], moving) for name in configs}
            for name in configs:
                best[name]["samples"], best[name]["moving_samples"] = int(moving.size), int(moving.sum())
            ratio = {f"{part}_ratio": round(best["keyframes"][f"{part}_us"] / best["exact"][f"{part}_us"], 3)
                     for part in ("holding", "moving", "all")}  # fmt: skip
            figures.setdefault(stream, {})[way] = best | {"keyframes_over_exact": ratio}
    bare_us = float(np.median(time_bare_drake(model, logs["exact v"][0], 1)))
    print(f"CPU µs per sample, least of {args.repeats} runs (moving: true joint speed > {MOVING_RAD_S} rad/s):")
    print(
        f"  {'stream':18s} {'way':13s} {'dynamics':10s} {'holding':>8s} {'moving':>8s} {'all':>8s}"
        f" {'Drake calls: holding':>21s} {'moving':>7s} {'all':>7s}"
    )
    for stream, ways in figures.items():
        for way, rows in ways.items():
            for name in configs:
                f = rows[name]
                print(
                    f"  {stream:18s} {way:13s} {name:10s} {f['holding_us']:8.1f} {f['moving_us']:8.1f}"
                    f" {f['all_us']:8.1f} {f['holding_drake_fraction']:21.1%} {f['moving_drake_fraction']:7.1%}"
                    f" {f['all_drake_fraction']:7.1%}"
                )
            r = rows["keyframes_over_exact"]
            print(
                f"  {'':18s} {'':13s} {'ratio':10s} {r['holding_ratio']:8.2f} {r['moving_ratio']:8.2f}"
                f" {r['all_ratio']:8.2f}"
            )
    print(f"  bare Drake calls per sample, every sample exact: {bare_us:.1f} µs")
    default = figures["exact v"]
    print(
        json.dumps(
            {
                "samples": default["one by one"]["keyframes"]["samples"],
                "per_sample_us": default["one by one"]["keyframes"]["all_us"],
                "block10_per_sample_us": default["blocks of 10"]["keyframes"]["all_us"],
                "block40_per_sample_us": default["blocks of 40"]["keyframes"]["all_us"],
                "bare_drake_us_per_sample": round(bare_us, 2),
                "clock": "process CPU time",
                "streams": figures,
            }
        )
    )


if __name__ == "__main__":
    main()
