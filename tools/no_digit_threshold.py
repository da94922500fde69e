"""The "no digit" class's threshold: chosen on validation digits only, then checked on writers never scored.

The shipped model's class threshold was fixed at 0.5 before anything was scored. Its figure for the
unseen style's real digits (1.98 % turned away as no digit, issue 18's target ≤ 1 %) was read with it,
so that set can no longer judge another threshold. This tool makes the choice the way it should have
been made and judges it on writers nobody has looked at:

1. The rule, on the validation writers alone (both validation sets and the style-validation writers,
   whose digits choose settings): the largest threshold of GRID at which every kind of touch issue 18
   lists (noise, constant offset, shuffled in time, a third of a digit, half a digit, a tap) made from
   each group's digits is still rejected at ≥ 95 % (``TARGET_REJECTED``).
2. The check: fresh writers of the held-out style family (``FRESH_SETS``: seeds and writer numbers no
   other set uses), every variant, fast and full physics, simulated as the scored sets are and read at
   0.5 (shipped before the rule), at the shipped threshold and at the rule's: the real digits turned
   away as no digit, the kinds of touch made from them rejected, and the digits read right.

Prints both tables, then one JSON object on the last line. The fresh sets are cached beside the others
(out/default_model_work/; about ten minutes to simulate on two cores).

    python tools/no_digit_threshold.py [--model service/recognition/default_model]
"""

import argparse
import json

import numpy as np
from make_default_model import (
    DATASETS,
    STYLE_VALIDATION_SETS,
    UNSEEN_STYLE,
    VALIDATION_SETS,
    dataset,
    every_variant,
    stacked,
)
from novelty_report import TARGET_REJECTED

from digitact.learning.evaluation.non_digits import non_digits
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel, Prediction
from digitact.service.recognition.online import CHANNEL_NAMES

GRID = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
"""The thresholds the rule may choose among."""
BEFORE_RULE = 0.5
"""The threshold shipped until this rule chose one (``TrainingConfig``'s default): always compared."""
LISTED_KINDS = ("noise", "constant offset", "shuffled in time", "a third of a digit", "half a digit", "tap")
"""The touches issue 18 names (two halves of different digits joined are reported, not ruled on)."""
FRESH_SETS = {
    "fresh unseen style, fast physics": every_variant(
        12, 2, "random:4", "fast", seed=2600, first_user=601, styles=UNSEEN_STYLE
    ),
    "fresh unseen style, full physics": every_variant(
        8, 1, "random:3", "full", seed=3600, first_user=621, styles=UNSEEN_STYLE
    ),
}


def pooled(names: list[str], specs: dict) -> dict:
    """The digits ``X`` and labels ``digit`` of several datasets of ``specs``, one after the other."""
    return stacked([dataset(name, specs)[0] for name in names], ("X", "digit"))


def shares_at(prediction: Prediction, thresholds) -> tuple[np.ndarray, np.ndarray]:
    """((len(thresholds),) share rejected — unsure or no digit —, (len(thresholds),) share turned away as no
    digit) of one reading, at each "no digit" threshold (``DigitModel.classify``'s rule, the class's
    probability compared with each threshold in turn)."""
    rough = prediction.novelty > 1.0  # NaN compares False
    not_a_digit = np.array([(prediction.no_digit > threshold) | rough for threshold in thresholds])
    return (prediction.unsure | not_a_digit).mean(axis=1), not_a_digit.mean(axis=1)


def kinds_table(model: DigitModel, groups: dict[str, dict], thresholds) -> dict[str, dict[str, np.ndarray]]:
    """{group: {kind: (len(thresholds),) share rejected}} for the touches made from each group's digits,
    with "real digits" (the share turned away as no digit) beside them."""
    table = {}
    for name, group in groups.items():
        made = non_digits(group["X"], np.random.default_rng(2), labels=group["digit"])
        table[name] = {kind: shares_at(model.classify(X, CHANNEL_NAMES), thresholds)[0] for kind, X in made.items()}
        table[name]["real digits"] = shares_at(model.classify(group["X"], CHANNEL_NAMES), thresholds)[1]
    return table


def rule(table: dict[str, dict[str, np.ndarray]], thresholds) -> float:
    """The largest threshold at which every listed kind of every group is rejected at ≥ TARGET_REJECTED."""
    ok = np.ones(len(thresholds), bool)
    for kinds in table.values():
        for kind in LISTED_KINDS:
            ok &= kinds[kind] >= TARGET_REJECTED
    if not ok[0]:
        return float(thresholds[0])  # none meets it: the lowest (most rejecting) one
    # The largest threshold with every one at or below it also passing: rejection falls as it rises.
    last = int(np.argmin(ok)) - 1 if not ok.all() else len(thresholds) - 1
    return float(thresholds[last])


def print_table(title: str, table: dict[str, dict[str, np.ndarray]], thresholds) -> None:
    print(f"\n{title}: share rejected at each 'no digit' threshold ({', '.join(f'{x:g}' for x in thresholds)})")
    for name, kinds in table.items():
        print(f"  {name}")
        for kind, shares in kinds.items():
            label = "real digits turned away as no digit" if kind == "real digits" else kind
            print(f"    {label:38s} " + "  ".join(f"{share * 100:6.2f} %" for share in shares))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=str(default_model_dir()), help="the model folder (default: shipped)")
    args = parser.parse_args()
    model = DigitModel.load(args.model)
    if not model.config.no_digit_class:
        parser.error(f"{args.model}: the model has no 'no digit' class")
    shipped = model.no_digit_threshold
    validation = {
        "validation writers": pooled(VALIDATION_SETS, DATASETS),
        "style-validation writers": pooled(STYLE_VALIDATION_SETS, DATASETS),
    }
    table = kinds_table(model, validation, GRID)
    chosen = rule(table, GRID)
    print_table("Validation (chooses)", table, GRID)
    print(f"\nthe rule (every listed kind ≥ {TARGET_REJECTED * 100:.0f} % in every group) chooses {chosen:g}")

    fresh = {"fresh unseen-style writers": pooled(list(FRESH_SETS), FRESH_SETS)}
    compared = sorted({BEFORE_RULE, shipped, chosen})
    check = kinds_table(model, fresh, compared)
    print_table("Fresh unseen-style writers (judges; never used to choose)", check, compared)
    group = fresh["fresh unseen-style writers"]
    prediction = model.classify(group["X"], CHANNEL_NAMES)
    right = prediction.digits == group["digit"]
    accuracy = {}
    for threshold in compared:
        accepted = ~(prediction.unsure | (prediction.no_digit > threshold) | (prediction.novelty > 1.0))
        accuracy[threshold] = {
            "read right": float(right.mean()),
            "read right and accepted": float((right & accepted).mean()),
        }
        print(
            f"  at {threshold:g}: {right.mean() * 100:.1f} % of {len(right)} read right, "
            f"{(right & accepted).mean() * 100:.1f} % read right and accepted"
        )
    figures = {
        "shipped_threshold": shipped,
        "chosen_threshold": chosen,
        "validation": {g: {k: v.tolist() for k, v in kinds.items()} for g, kinds in table.items()},
        "fresh": {g: {k: v.tolist() for k, v in kinds.items()} for g, kinds in check.items()},
        "fresh_accuracy": {f"{t:g}": a for t, a in accuracy.items()},
        "fresh_digits": len(group["X"]),
        "thresholds": list(GRID),
        "compared": compared,
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
