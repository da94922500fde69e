"""Per-sample cost of the estimator (observer + pad wrench + touch point + isolation) against bare Drake calls.

Runs over a simulated stroke on the pad (the arm holds its pose, as while a
person writes) and over the arm moving freely (the Jacobian changes every
sample), and times in the same run the Drake calls the estimator needs:
SetPositions, SetVelocities, mass matrix, bias term, gravity and the pad
Jacobian. Prints a table, then one JSON object on the last line.

    python benchmarks/estimator.py [--samples N] [--repeats R]
"""

import argparse
import json
import time

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from digitact.clients.simulation.scenarios import home_pose, simulate_free_motion, simulate_pad_stroke
from digitact.service.estimation.estimator import ContactEstimator
from digitact.service.models import RobotModel


def _median_per_sample_us(run, samples: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append((time.perf_counter() - started) / samples * 1e6)
    return float(np.median(times))


def time_estimator(model: RobotModel, log: dict, repeats: int) -> float:
    """Median over repeats of the per-sample time [µs] of ContactEstimator.step over ``log``."""
    t, q, v, tau = log["t"], log["q"], log["v"], log["tau_measured"]
    n = len(t)
    estimator = ContactEstimator(model)

    def run() -> None:
        estimator.reset()
        step = estimator.step
        for k in range(n):
            step(t[k], q[k], v[k], tau[k])

    return _median_per_sample_us(run, n, repeats)


def time_bare_drake(model: RobotModel, log: dict, repeats: int) -> float:
    """Median per-sample time [µs] of only the Drake calls the estimator makes."""
    q, v = log["q"], log["v"]
    n = len(q)
    plant, context, frame, world = model.plant, model.create_context(), model.pad_surface_frame, model.world_frame
    origin = np.zeros(3)

    def run() -> None:
        for k in range(n):
            plant.SetPositions(context, q[k])
            plant.SetVelocities(context, v[k])
            plant.CalcMassMatrix(context)
            plant.CalcBiasTerm(context)
            plant.CalcGravityGeneralizedForces(context)
            plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, origin, world, frame)

    return _median_per_sample_us(run, n, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7, help="timed passes over each log (median reported)")
    args = parser.parse_args()
    model = RobotModel()
    q = home_pose(model)
    logs = {"holding pose, stroke on the pad": simulate_pad_stroke(q), "arm moving freely": simulate_free_motion(q)}
    figures = {}
    for name, log in logs.items():
        time_estimator(model, log, 1)  # warm-up
        # Interleave so that both figures see the same machine state.
        estimator_us = time_estimator(model, log, args.repeats)
        bare_us = time_bare_drake(model, log, args.repeats)
        figures[name] = {
            "samples": len(log["t"]),
            "per_sample_us": round(estimator_us, 2),
            "bare_drake_us": round(bare_us, 2),
            "ratio": round(estimator_us / bare_us, 3),
        }
    print(f"{'case':34s} {'samples':>8s} {'estimator us':>13s} {'bare Drake us':>14s} {'ratio':>6s}")
    for name, f in figures.items():
        print(f"{name:34s} {f['samples']:8d} {f['per_sample_us']:13.2f} {f['bare_drake_us']:14.2f} {f['ratio']:6.2f}")
    holding, moving = figures["holding pose, stroke on the pad"], figures["arm moving freely"]
    print(
        json.dumps(
            {
                "per_sample_us": holding["per_sample_us"],
                "bare_drake_us": holding["bare_drake_us"],
                "ratio": holding["ratio"],
                "moving_per_sample_us": moving["per_sample_us"],
                "moving_bare_drake_us": moving["bare_drake_us"],
                "moving_ratio": moving["ratio"],
                "samples_per_case": holding["samples"] * args.repeats,
            }
        )
    )


if __name__ == "__main__":
    main()
