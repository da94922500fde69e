"""``digitact stroke-demo``: simulate a finger stroke on the pad, estimate it from joint torques, compare.

Drake simulates the iiwa holding the paper's home pose while a known force
(1–4 N, sliding with friction) is applied at a moving point on the pad; the
estimator sees only q, v and the joint torques, as on a real robot.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.scenarios import contact_window, home_pose, simulate_pad_stroke
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import ContactEstimator, estimate_log
from digitact.service.logs import save_npz_atomic, validate_robot_log
from digitact.service.models import RobotModel

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``stroke-demo`` subcommand."""
    parser = subparsers.add_parser(
        "stroke-demo", help="simulate a stroke on the pad and recover it from joint torques", description=__doc__
    )
    parser.add_argument("-o", "--output-dir", default="out/demo", help="where the log and estimate go")
    parser.set_defaults(run=run)


def _row(label: str, t: float, wrench: np.ndarray, point: np.ndarray) -> str:
    f, m = wrench[:3], wrench[3:]
    p = "   --     --  " if np.isnan(point).any() else f"{point[0] * 1e3:6.1f} {point[1] * 1e3:6.1f}"
    return f"{t:6.2f}  {label:9s} {f[0]:6.2f} {f[1]:6.2f} {f[2]:6.2f}   {m[0]:7.4f} {m[1]:7.4f} {m[2]:7.4f}   {p}"


def run(args: argparse.Namespace) -> int:
    """Runs the demo and prints what it recovered."""
    out = Path(args.output_dir)
    model = RobotModel()
    q = home_pose(model)
    print(f"home pose (inverse kinematics): q = [{', '.join(f'{x:.3f}' for x in q)}] rad")
    profile = StrokeForceProfile()
    started = time.perf_counter()
    log = simulate_pad_stroke(q, profile)
    sim_s = time.perf_counter() - started
    duration = log["t"][-1]
    print(f"simulated {duration:.2f} s at 1 kHz in {sim_s:.2f} s ({duration / sim_s:.1f}x real time)")
    log_path = save_npz_atomic(out / "log.npz", log)

    robot_log = validate_robot_log(log)
    result = estimate_log(ContactEstimator(model), robot_log)
    save_npz_atomic(out / "estimate.npz", result)

    print("\nforce the finger applies to the pad [N], moment about the pad centre [N m], touch point [mm]")
    print("     t  source        Fx     Fy     Fz        Mx      My      Mz        x      y")
    for t_show in np.arange(profile.start_s + 0.1, profile.start_s + profile.duration_s, 0.3):
        k = int(np.searchsorted(result["t"], t_show))
        print(_row("applied", result["t"][k], log["wrench_true"][k], log["contact_point_true"][k]))
        print(_row("estimated", result["t"][k], result["wrench"][k], result["contact_point"][k]))
    window = contact_window(result["t"], profile)
    accuracy = wrench_accuracy(
        result["wrench"], result["contact_point"], log["wrench_true"], log["contact_point_true"], window
    )
    print(
        f"\nover the stroke (from 50 ms after touch-down): force error {accuracy.force_relative * 100:.1f} % RMS, "
        f"moment error {accuracy.moment_relative * 100:.1f} % RMS, touch point within "
        f"{accuracy.touch_point_max_error_mm:.2f} mm"
    )
    print(f"wrote {log_path} and {out / 'estimate.npz'}")
    print(f"try: digitact estimate {log_path} -o {out / 'estimate_again.npz'}")
    return 0
