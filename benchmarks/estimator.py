"""Per-sample cost of the estimator (observer + pad wrench + touch point + isolation) against bare Drake calls.

Runs over a simulated stroke on the pad (the arm holds its pose, as while a
person writes) and over the arm moving freely (the Jacobian changes every
sample), and times in the same run the Drake calls the estimator needs:
SetPositions, SetVelocities, inverse dynamics and gravity (the observer) and the
pad Jacobian. Every sample is timed on its own; figures are medians over all
samples of all passes (≥ 18 000 per case). The service feeds a message's samples
as one SampleBatch (``ContactEstimator.estimate``): batches of 10 are timed too, divided by 10.
Prints a table, then one JSON object on the last line.

    python benchmarks/estimator.py [--repeats R]
"""

import argparse
import json
import time

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

from digitact.clients.simulation.scenarios import home_pose, simulate_free_motion, simulate_pad_stroke
from digitact.service.estimation.estimator import ContactEstimator
from digitact.service.models import RobotModel
from digitact.service.samples import SampleBatch


def _per_sample_us(step, samples: int, repeats: int) -> np.ndarray:
    """Durations [µs] of ``step(k)`` for every sample k, over ``repeats`` passes (timer overhead included,
    the same for every case timed this way)."""
    clock = time.perf_counter_ns
    durations = np.empty((repeats, samples))
    for r in range(repeats):
        row = durations[r]
        for k in range(samples):
            started = clock()
            step(k)
            row[k] = clock() - started
    return durations.ravel() / 1e3


def time_estimator(model: RobotModel, log: dict, repeats: int) -> np.ndarray:
    """Per-sample durations [µs] of ContactEstimator.estimate over ``log`` fed as batches of one
    sample (made beforehand, as the service's checks make them), ``repeats`` times."""
    t, q, v, tau = log["t"], log["q"], log["v"], log["tau_measured"]
    estimator = ContactEstimator(model)
    estimate = estimator.estimate
    batches = [SampleBatch.one(t[k], q[k], v[k], tau[k]) for k in range(len(t))]

    def step(k: int) -> None:
        if k == 0:
            estimator.reset()
        estimate(batches[k])

    return _per_sample_us(step, len(t), repeats)


def time_estimator_blocks(model: RobotModel, log: dict, repeats: int, block: int = 10) -> np.ndarray:
    """Per-sample durations [µs] of ContactEstimator.estimate over ``log`` in batches of ``block``
    samples (each batch timed, divided by its length)."""
    t, q, v, tau = log["t"], log["q"], log["v"], log["tau_measured"]
    estimator = ContactEstimator(model)
    starts = range(0, len(t) - block + 1, block)
    batches = [SampleBatch(t[s : s + block], q[s : s + block], v[s : s + block], tau[s : s + block]) for s in starts]
    clock = time.perf_counter_ns
    durations = []
    for _ in range(repeats):
        estimator.reset()
        for batch in batches:
            began = clock()
            estimator.estimate(batch)
            durations.append((clock() - began) / block)
    return np.array(durations) / 1e3


def time_bare_drake(model: RobotModel, log: dict, repeats: int) -> np.ndarray:
    """Per-sample durations [µs] of only the Drake calls the estimator makes."""
    q, v = log["q"], log["v"]
    plant, context, frame, world = model.plant, model.create_context(), model.pad_surface_frame, model.world_frame
    origin = np.zeros(3)
    kv = JacobianWrtVariable.kV
    no_forces, acceleration = MultibodyForces(plant), np.zeros(7)

    def step(k: int) -> None:
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        plant.CalcInverseDynamics(context, acceleration, no_forces)
        plant.CalcGravityGeneralizedForces(context)
        plant.CalcJacobianSpatialVelocity(context, kv, frame, origin, world, frame)

    return _per_sample_us(step, len(q), repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7, help="timed passes over each log")
    args = parser.parse_args()
    model = RobotModel()
    q = home_pose(model)
    logs = {"holding pose, stroke on the pad": simulate_pad_stroke(q), "arm moving freely": simulate_free_motion(q)}
    figures = {}
    for name, log in logs.items():
        time_estimator(model, log, 1)  # warm-up
        estimator_us = time_estimator(model, log, args.repeats)
        bare_us = time_bare_drake(model, log, args.repeats)
        block_us = time_estimator_blocks(model, log, args.repeats)
        figures[name] = {
            "samples": estimator_us.size,
            "per_sample_us": round(float(np.median(estimator_us)), 2),
            "block_per_sample_us": round(float(np.median(block_us)), 2),
            "bare_drake_us": round(float(np.median(bare_us)), 2),
            "ratio": round(float(np.median(estimator_us) / np.median(bare_us)), 3),
            "p99_us": round(float(np.percentile(estimator_us, 99)), 2),
        }
    print(
        f"{'case':34s} {'samples':>8s} {'estimator us':>13s} {'p99 us':>7s} {'in blocks of 10':>16s} "
        f"{'bare Drake us':>14s} {'ratio':>6s}"
    )
    for name, f in figures.items():
        print(
            f"{name:34s} {f['samples']:8d} {f['per_sample_us']:13.2f} {f['p99_us']:7.2f} "
            f"{f['block_per_sample_us']:16.2f} {f['bare_drake_us']:14.2f} {f['ratio']:6.2f}"
        )
    holding, moving = figures["holding pose, stroke on the pad"], figures["arm moving freely"]
    print(
        json.dumps(
            {
                "per_sample_us": holding["per_sample_us"],
                "bare_drake_us": holding["bare_drake_us"],
                "ratio": holding["ratio"],
                "block_per_sample_us": holding["block_per_sample_us"],
                "moving_block_per_sample_us": moving["block_per_sample_us"],
                "moving_per_sample_us": moving["per_sample_us"],
                "moving_bare_drake_us": moving["bare_drake_us"],
                "moving_ratio": moving["ratio"],
                "p99_us": holding["p99_us"],
                "moving_p99_us": moving["p99_us"],
                "samples_per_case": holding["samples"],
            }
        )
    )


if __name__ == "__main__":
    main()
