"""Draw docs/demo.png: the demo's stroke recovered from joint torques, beside what Drake applied.

python tools/make_readme_figure.py
"""

import argparse
import os
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt

from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.scenarios import contact_window, home_pose, simulate_pad_stroke
from digitact.service.estimation.estimator import ContactEstimator, estimate_log
from digitact.service.logs import validate_robot_log
from digitact.service.models import RobotModel

OUT = Path(__file__).resolve().parents[1] / "docs" / "demo.png"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", default=str(OUT))
    args = parser.parse_args()
    model = RobotModel()
    profile = StrokeForceProfile()
    log = simulate_pad_stroke(home_pose(model), profile)
    result = estimate_log(ContactEstimator(model), validate_robot_log(log))
    t = result["t"]
    window = contact_window(t, profile)

    fig, (pad, forces) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.6]})
    pad.add_patch(plt.Rectangle((-60, -60), 120, 120, fill=False, lw=1.5, color="0.4"))
    pad.plot(*(log["contact_point_true"][window] * 1e3).T, color="0.6", lw=4, label="finger path (applied)")
    pad.plot(*(result["contact_point"][window] * 1e3).T, color="C3", lw=1.2, label="recovered from joint torques")
    pad.set(xlim=(-65, 65), ylim=(-65, 65), aspect="equal", xlabel="x on pad [mm]", ylabel="y on pad [mm]")
    pad.set_title("touch point on the 120 mm pad")
    pad.legend(loc="upper right", fontsize=8)
    for j, name in enumerate(["Fx", "Fy", "Fz"]):
        forces.plot(t, log["wrench_true"][:, j], color=f"C{j}", lw=4, alpha=0.35)
        forces.plot(t, result["wrench"][:, j], color=f"C{j}", lw=1.2, label=f"{name} recovered (thick: applied)")
    forces.set(xlabel="time [s]", ylabel="force on the pad [N]", title="force the finger applies, in the pad frame")
    forces.legend(loc="lower left", fontsize=8)
    fig.suptitle("iiwa 14 holding its home pose in Drake; the estimator sees only q, v and the joint torques")
    fig.tight_layout()
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
