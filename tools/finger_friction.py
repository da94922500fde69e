"""How a digit model reads fingers grippier or slicker than the writer model's (another simulator, a real hand).

Every training set is drawn with one finger: its friction on the pad is 0.45 (``FingerConfig.friction``).
A real finger's runs from about 0.2 (dry, on smooth plastic) to 1 and beyond (moist skin), and another
simulator's contact may use its own default (1 in several). The network reads the stroke mostly from the
friction's direction, and also from its size, so this tool draws fresh writers (numbers and seeds no
other set uses) at several coefficients, every kind of stream as the scored sets are, and reads them:

- writers of the training families and of the unseen style family, standard digits, fast physics, at
  each coefficient of ``FRICTIONS``;
- the training families' writers in full contact (the Drake world) at the writer model's 0.45 and at 1.

Prints a table, then one JSON object on the last line. The sets are cached in out/default_model_work/
(about five minutes to simulate on two cores).

    python tools/finger_friction.py [--model service/recognition/default_model]
"""

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

from make_default_model import UNSEEN_STYLE, WORK

from digitact.learning.datasets import DatasetSpec, cached_dataset
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel

FRICTIONS = (0.2, 0.45, 0.7, 1.0)
"""The coefficients of the fast-physics sets (the writer model's 0.45 among them)."""
FULL_FRICTIONS = (0.45, 1.0)
"""The coefficients of the full-contact sets."""
FAST = DatasetSpec(users=8, per_digit=2, poses="random:2", physics="fast", seed=7000, first_user=701)
FAST_UNSEEN = replace(FAST, seed=7100, first_user=721, styles=UNSEEN_STYLE)
FULL = DatasetSpec(users=6, per_digit=1, poses="random:2", physics="full", seed=7200, first_user=741)


def with_friction(spec: DatasetSpec, friction: float) -> DatasetSpec:
    """``spec`` drawn by a finger of this pad–finger friction coefficient."""
    return replace(spec, finger=replace(spec.finger, friction=friction))


def accuracy(model: DigitModel, spec: DatasetSpec, name: str) -> tuple[float, int]:
    """(share read right, digits) of the set ``spec`` (simulated first unless cached under ``name``)."""
    folder = WORK / "finger_friction" / name
    data = cached_dataset(spec, folder, workers=os.cpu_count() or 1)
    digits = model.predict(data["X"], tuple(data["channels"]))[0]
    right = digits == data["digit"]
    return float(right.mean()), int(right.size)


SETS = (
    ("training families, fast physics", FAST, FRICTIONS),
    ("unseen style, fast physics", FAST_UNSEEN, FRICTIONS),
    ("training families, full physics", FULL, FULL_FRICTIONS),
)
"""(label, spec, coefficients) of the sets read."""


def friction_accuracies(model: DigitModel) -> dict[str, dict[str, list]]:
    """{set label: {coefficient: [share read right, digits]}} over ``SETS``."""
    rows: dict[str, dict[str, list]] = {}
    for label, spec, frictions in SETS:
        rows[label] = {}
        for friction in frictions:
            name = f"{label.replace(' ', '_').replace(',', '')}_{friction:g}"
            rows[label][f"{friction:g}"] = list(accuracy(model, with_friction(spec, friction), name))
    return rows


def friction_table(rows: dict[str, dict[str, list]]) -> list[str]:
    """The accuracies as a Markdown table, a column per coefficient."""
    columns = [f"{f:g}" for f in sorted(set(FRICTIONS) | set(FULL_FRICTIONS))]
    lines = ["| set | " + " | ".join(f"μ {c}" for c in columns) + " |", "|---|" + "---|" * len(columns)]
    for label, cells in rows.items():
        text = [f"{cells[c][0] * 100:.1f} % ({cells[c][1]})" if c in cells else "–" for c in columns]
        lines.append(f"| {label} | " + " | ".join(text) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=default_model_dir(), help="the model folder to read with")
    args = parser.parse_args()
    rows = friction_accuracies(DigitModel.load(args.model))
    print(f"digits read right by {args.model}, by the finger's friction coefficient (the writer model's: 0.45)")
    print("\n".join(friction_table(rows)))
    print(json.dumps({"model": str(args.model), "accuracy": rows}))


if __name__ == "__main__":
    main()
