"""Draw docs/touch_world.png: the Meshcat view of a finger drawing a "2" on the pad (full Drake world).

Needs Debian's chromium for the headless screenshot (apt-get install chromium).

    python tools/make_meshcat_figure.py
"""

import subprocess
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image
from pydrake.geometry import Meshcat

from digitact.clients.simulation.arm import FingerSetup, hold_trajectory, simulate_arm
from digitact.clients.simulation.finger import FingerScript
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.models import RobotModel

OUT = Path(__file__).resolve().parents[1] / "docs" / "touch_world.png"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def main() -> None:
    model = RobotModel()
    rng = np.random.default_rng(4)
    plan = Writer.random("w", rng).plan(2, Variant(), rng)
    meshcat = Meshcat()
    # Stop just before lift-off so the finger and its contact force are still on the pad.
    simulate_arm(
        0.5 + plan.duration - 0.05,
        desired=hold_trajectory(home_pose(model)),
        finger=FingerSetup(FingerScript([(0.5, plan)])),
        meshcat=meshcat,
    )
    meshcat.SetProperty("/Background", "visible", False)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    meshcat.SetProperty("/Cameras/default/rotated/<object>", "position", [1.05, -0.05, 0.55])
    with tempfile.TemporaryDirectory() as profile, tempfile.TemporaryDirectory() as shots:
        raw = Path(shots) / "raw.png"
        subprocess.run(
            [
                "chromium",
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--screenshot={raw}",
                "--window-size=1000,800",
                "--virtual-time-budget=8000",
                meshcat.web_url(),
            ],
            check=True,
            capture_output=True,
            timeout=180,
        )
        Image.open(raw).crop((380, 22, 740, 480)).save(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
