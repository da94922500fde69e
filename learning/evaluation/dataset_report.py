"""The paper's experiments on datasets given as files (imported .mat recordings or our own), as a report.

``digitact evaluate --dataset TRAIN [--test NAME=DATASET ...]`` trains the paper's Bi-LSTM on TRAIN's
standard digits five ways — plain, and with reversed or ±90° copies made by the paper's formulas (Eqs. 1–2)
or ours — and scores each offline (the paper's 70/30 split of TRAIN) and on every test dataset, e.g. the
reversed and rotated recordings of the pHRI-DIGI-TACT files after ``digitact import-mat``. Nothing is
simulated, so it runs unchanged on real recordings.
"""

from collections.abc import Callable
from pathlib import Path

import numpy as np

from digitact.learning.evaluation.figures import confusion_matrix_png, training_set_figures
from digitact.learning.training import TrainingConfig, fit_model, split_cases
from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.classifiers import ClassifierConfig, select_channels

__all__ = ["MODEL_RECIPES", "evaluate_datasets", "write_dataset_report"]

MODEL_RECIPES: dict[str, dict] = {
    "Multi-user": {},
    "rev. aug. (paper)": {"augment": "paper", "reversed_copies": True},
    "rev. aug. (ours)": {"augment": "physical", "reversed_copies": True},
    "rot. aug. (paper)": {"augment": "paper", "rotation_angles_deg": [90.0, -90.0]},
    "rot. aug. (ours)": {"augment": "physical", "rotation_angles_deg": [90.0, -90.0]},
}
"""Table 2's networks: the training options of each, on top of the paper's defaults."""


def _standard(data: dict) -> np.ndarray:
    """Which cases are digits drawn normally (all of them when the file says nothing)."""
    if "variant" not in data:
        return np.ones(len(data["digit"]), bool)
    return np.asarray(data["variant"]) == "standard"


def evaluate_datasets(
    train: dict,
    tests: dict[str, dict],
    *,
    epochs: int,
    seed: int = 0,
    progress: Callable[[str], None] = print,
) -> dict:
    """Trains every recipe of MODEL_RECIPES on ``train``'s standard digits and scores it.

    ``train`` and each of ``tests`` hold ``X`` (n, T, c), ``digit`` (n,) and ``channels`` (c,) (and
    optionally ``variant``, ``user``), as ``digitact.commands.train.load_dataset`` returns them.
    Returns {"rows": {recipe: {"offline": acc, test name: acc}}, "sizes": ..., "confusion": (digits,
    predicted) of the plain network on its offline split}.
    """
    keep = _standard(train)
    if keep.sum() < 20:
        raise ValueError(f"the training dataset has {int(keep.sum())} standard digits; at least 20 are needed")
    X, y, channels = train["X"][keep], train["digit"][keep], tuple(str(c) for c in train["channels"])
    rows: dict[str, dict[str, float]] = {}
    confusion = None
    for name, options in MODEL_RECIPES.items():
        progress(f"training {name}")
        training = TrainingConfig(epochs=epochs, seed=seed, **options)
        model = fit_model(X, y, source_channels=channels, classifier=ClassifierConfig(), training=training)
        row = {"offline": model.summary["offline_test_accuracy"]}
        for test_name, test in tests.items():
            predicted = model.predict(test["X"], tuple(str(c) for c in test["channels"]))[0]
            row[test_name] = float((predicted == test["digit"]).mean())
        rows[name] = row
        if confusion is None:
            _, held_out = split_cases(y, training.test_fraction, training.seed)
            confusion = (y[held_out], model.predict(X[held_out], channels)[0])
    users = np.asarray(train["user"])[keep] if "user" in train else np.full(len(y), "unknown")
    return {
        "train": {"wrench": select_channels(X, "wrench", channels), "digit": y, "user": users.astype(str)},
        "rows": rows,
        "sizes": {"train": int(keep.sum()), **{name: len(test["digit"]) for name, test in tests.items()}},
        "writers": sorted(set(users.astype(str))),
        "confusion": confusion,
        "epochs": epochs,
    }


def write_dataset_report(results: dict, out: str | Path, *, sources: dict[str, str]) -> Path:
    """Writes ``out/report.md`` with its figures (confusion matrix, t-SNE, digit-4 profiles); ``sources``
    names each dataset's file."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tests = [name for name in results["sizes"] if name != "train"]
    digits, predicted = results["confusion"]
    confusion_matrix_png(digits, predicted, out / "confusion.png", "Multi-user, offline 30 % split")
    train = results["train"]
    figures = training_set_figures(
        train["wrench"], train["digit"], train["user"], out, "the training set's standard digits"
    )
    lines = [
        "# The paper's experiments on recorded datasets",
        "",
        f"Written by `digitact evaluate --dataset`. Training set: {results['sizes']['train']} standard digits from "
        f"`{sources['train']}` (writers: {', '.join(results['writers'])}); the paper's Bi-LSTM (23 hidden, Adam "
        f"0.002, {results['epochs']} epochs, 70/30 split). Offline: the 30 % of the training set held out.",
        "",
        "| Network | Offline | " + " | ".join(f"{name} ({results['sizes'][name]})" for name in tests) + " |",
        "|---|---|" + "---|" * len(tests),
    ]
    for name, row in results["rows"].items():
        cells = [row["offline"], *(row[test] for test in tests)]
        lines.append(f"| {name} | " + " | ".join(f"{value * 100:.1f} %" for value in cells) + " |")
    lines += ["", "Test sets:", ""]
    lines += [f"- {name}: `{sources[name]}`" for name in tests] or ["- none given"]
    lines += [
        "",
        "![Confusion matrix, Multi-user, offline split](confusion.png)",
        "",
        *figures,
        "The touch paths need the robot logs behind each digit, which recordings of segmented digits lack.",
        "",
    ]
    path = out / "report.md"
    write_atomically(path, lambda handle: handle.write("\n".join(lines).encode()))
    return path
