"""List the digits of a simulated dataset that the online chain did not find, and why.

For every session log of the dataset folders (``…/sessions/session_NNNN.npz``, as ``digitact
simulate``, ``digitact train --recipe`` and ``tools/make_default_model.py`` write them), runs the chain the
service runs and prints each drawn digit that no digit touch matched: its writer, digit, variant and pose, the
normal force Drake really applied meanwhile (median over the stroke), and the touch the chain made
of it instead (its span and the link contact isolation gave it), if any.

    python tools/missed_digits.py out/default_model_work/confirmation_writers_fast_physics
"""

import argparse
from pathlib import Path

import numpy as np

from digitact.learning.datasets import load_session, match_touches
from digitact.service.logs import validate_robot_log
from digitact.service.models import RobotModel
from digitact.service.recognition.online import PipelineConfig, Touch, touches_in_log

FZ_TRUE = 2  # column of the applied normal force in the log's wrench_true (pad frame, finger on pad)


def overlapping(touches: list[Touch], start: float, end: float) -> list[Touch]:
    """The touches (digit or not) that overlap [start, end]."""
    return [touch for touch in touches if touch.segment.t_end > start and touch.segment.t_start < end]


def missed_in_session(model: RobotModel, path: Path) -> tuple[int, list[str]]:
    """(digits drawn, one line per digit not found) for one session log."""
    log, labels = load_session(path)
    touches = touches_in_log(model, validate_robot_log(log), PipelineConfig())
    matches = match_touches(touches, labels["label_t_start"], labels["label_t_end"])  # digit touches only
    lines = []
    for j, match in enumerate(matches):
        if match is not None:
            continue
        start, end = float(labels["label_t_start"][j]), float(labels["label_t_end"][j])
        during = (log["t"] >= start) & (log["t"] <= end)
        press = float(np.median(-log["wrench_true"][during, FZ_TRUE])) if during.any() else float("nan")
        found = ", ".join(
            f"touch {t.segment.t_start:.2f}–{t.segment.t_end:.2f} s on link {t.contact_link}"
            for t in overlapping(touches, start, end)
        )
        lines.append(
            f"{path.name}: {labels['label_user'][j]} digit {labels['label_digit'][j]} {labels['label_variant'][j]} "
            f"at {labels['pose_name']}, {start:.2f}–{end:.2f} s, applied press {press:.2f} N: {found or 'no touch'}"
        )
    return len(matches), lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, metavar="DATASET_DIR")
    args = parser.parse_args()
    model = RobotModel()
    for folder in args.folders:
        sessions = sorted((folder / "sessions").glob("session_*.npz"))
        if not sessions:
            raise SystemExit(f"{folder}: no sessions/session_*.npz here")
        drawn, missed = 0, []
        for path in sessions:
            count, lines = missed_in_session(model, path)
            drawn += count
            missed += lines
        print("\n".join(missed))
        print(f"{folder}: {len(missed)} of {drawn} digits not found")


if __name__ == "__main__":
    main()
