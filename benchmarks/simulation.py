"""Throughput of the touch simulation: full Drake world (real-time factor) and fast path (digits per second).

One writer draws the ten digits in a session at the home pose (idle gaps, a tap, a motion). The full
world runs it once; the fast path runs five such sessions. Also timed: the whole dataset pipeline
per digit (simulation + sensor model + online chain) on the fast path. Prints a table, then one
JSON object on the last line.

    python benchmarks/simulation.py
"""

import json
import time

import numpy as np

from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.learning.datasets import DatasetSpec, generate_dataset
from digitact.service.models import RobotModel


def fast_vs_full(plan, full: dict, fast: dict) -> dict[str, float]:
    """How far the fast path is from the full world on the same strokes (inside the strokes)."""
    n = min(full["t"].size, fast["t"].size)
    inside = np.zeros(n, bool)
    for digit in plan.digits:
        inside |= (full["t"][:n] > digit.start_s + 0.05) & (full["t"][:n] < digit.end_s - 0.05)

    def relative(key, columns):
        a, b = full[key][:n][inside][:, columns], fast[key][:n][inside][:, columns]
        return float(np.sqrt(np.mean(np.sum((a - b) ** 2, 1))) / np.sqrt(np.mean(np.sum(a**2, 1))))

    point = np.linalg.norm(full["contact_point_true"][:n][inside] - fast["contact_point_true"][:n][inside], axis=1)
    tau = np.sqrt(np.mean((full["tau_measured"][:n][inside] - fast["tau_measured"][:n][inside]) ** 2, axis=0))
    return {
        "normal_force_relative": relative("wrench_true", [2]),
        "tangential_force_relative": relative("wrench_true", [0, 1]),
        "moment_relative": relative("wrench_true", [3, 4, 5]),
        "touch_point_rms_mm": float(np.sqrt(np.nanmean(point**2)) * 1e3),
        "joint_torque_rms_max_nm": float(tau.max()),
    }


def main() -> None:
    model = RobotModel()
    q = home_pose(model)
    rng = np.random.default_rng(0)
    writer = Writer.random("bench", rng)
    digits = [(d, Variant()) for d in range(10)]
    plan = plan_session(writer, digits, q, rng, config=SessionConfig())

    started = time.perf_counter()
    full = simulate_session(plan)
    full_s = time.perf_counter() - started
    full_rt = plan.duration_s / full_s
    difference = fast_vs_full(plan, full, simulate_session(plan, fast=True))

    plans = [plan_session(writer, digits, q, rng) for _ in range(5)]
    simulate_session(plans[0], fast=True)  # warm the model cache
    started = time.perf_counter()
    for p in plans:
        simulate_session(p, fast=True)
    fast_s = time.perf_counter() - started
    fast_digits_per_s = 10 * len(plans) / fast_s

    import tempfile

    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        summary = generate_dataset(DatasetSpec(users=1, per_digit=3, physics="fast", seed=1), out)
        dataset_s = time.perf_counter() - started
    dataset_digits_per_s = summary["digits_drawn"] / dataset_s

    print(f"full world: {plan.duration_s:.1f} s of session in {full_s:.2f} s = {full_rt:.1f}x real time")
    print(f"fast path: {10 * len(plans)} digits in {fast_s:.3f} s = {fast_digits_per_s:.0f} digits/s")
    print(
        f"dataset on the fast path (simulation + sensors + online chain): "
        f"{summary['digits_drawn']} digits in {dataset_s:.1f} s = {dataset_digits_per_s:.1f} digits/s"
    )
    print(
        "fast path against the full world on the same strokes: "
        + ", ".join(f"{k} {v:.3f}" for k, v in difference.items())
    )
    print(
        json.dumps(
            {
                **{f"fast_vs_full_{k}": round(v, 4) for k, v in difference.items()},
                "full_realtime_factor": round(full_rt, 2),
                "fast_digits_per_s": round(fast_digits_per_s, 1),
                "dataset_fast_digits_per_s": round(dataset_digits_per_s, 2),
                "session_s": round(plan.duration_s, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
