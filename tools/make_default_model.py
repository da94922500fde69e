"""Train the shipped default digit model and write its report.

1. Training data: 60 simulated writers (user1..user60) × 5 of each digit, standard only, at 6 random
   poses within the paper's ranges, fast physics (seed 1000).
2. Validation data: 8 other writers (user301..), every digit twice in each variant below, at 3 other
   poses, fast physics: the settings (network size, rotations at inference) were chosen on it alone.
   Held-out data: 12 writers never seen in training (user101..) drawing every digit 3 times standard,
   reversed, rotated +90, −90, 45, 135 and 180 degrees for real, at 4 other random poses, fast physics;
   and 6 + 6 more (user201.., user211..) once each at 3 other poses, in the full Drake world with real contact.
3. Train: Bi-LSTM (64 hidden per direction) on the wrench, the paper's optimizer settings (Adam 0.002,
   70/30 split; 250 epochs, twice the paper's data per epoch), with our physical augmentation: a
   reversed copy of half the cases and a fresh random rotation (±180°) of every case in every epoch.
4. Classify at 3 rotations 120° apart and average (``inference_rotations``): of the settings within
   0.85 ms per digit on one core (benchmarks/classifier.py), the best on the validation writers, and
5. write the model into service/recognition/default_model/ with REPORT.md and confusion.png; the
   report also scores the same network without rotation averaging.

Datasets are cached in out/default_model_work/ (delete it to regenerate). ``--evaluate-only`` keeps
the network (the shipped one, or ``--model``) and rewrites its settings and report into ``--out`` (the
shipped folder by default): a minute instead of ten.

    python tools/make_default_model.py [--epochs 250] [--inference-rotations 3] [--train-writers 60] [--hidden 64]
    python tools/make_default_model.py --evaluate-only --inference-rotations 4 --out out/k4
"""

import argparse
import json
import os
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from digitact.clients.simulation.dataset import DatasetSpec, cached_dataset
from digitact.clients.simulation.writers import parse_variant
from digitact.evaluation.figures import confusion_matrix_png
from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.classifiers import ClassifierConfig
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel, TrainingConfig
from digitact.service.recognition.online import CHANNEL_NAMES

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "out" / "default_model_work"
TEST_VARIANTS = "standard,reversed,rot+90,rot-90,rot:45,rot:135,rot:180"


def every_variant(users: int, per_digit: int, poses: str, physics: str, *, seed: int, first_user: int) -> DatasetSpec:
    """A scoring set: ``users`` writers drawing every digit ``per_digit`` times in each of TEST_VARIANTS."""
    variants = [parse_variant(v) for v in TEST_VARIANTS.split(",")]
    return DatasetSpec(
        users=users,
        per_digit=per_digit,
        variants=variants,
        poses=poses,
        physics=physics,
        seed=seed,
        first_user=first_user,
    )


DATASETS = {
    "train, 60 writers": DatasetSpec(users=60, per_digit=5, poses="random:6", physics="fast", seed=1000, first_user=1),
    # Chooses among settings (the network's size); the held-out sets below only score the choice.
    "validation writers, fast physics": every_variant(8, 2, "random:3", "fast", seed=4000, first_user=301),
    "held-out writers, fast physics": every_variant(12, 3, "random:4", "fast", seed=2000, first_user=101),
    "held-out writers, full physics": every_variant(6, 1, "random:3", "full", seed=3000, first_user=201),
    # Added after the model was chosen, to read the full-contact figures on twice the digits.
    "more held-out writers, full physics": every_variant(6, 1, "random:3", "full", seed=3100, first_user=211),
}


def dataset(name: str) -> tuple[dict, dict]:
    folder = WORK / name.replace(" ", "_").replace(",", "")
    arrays = cached_dataset(DATASETS[name], folder, workers=os.cpu_count() or 1, progress=print)
    return arrays, json.loads(str(arrays["metadata"]))


def report_progress(epoch: int, loss: float) -> None:
    if epoch % 50 == 0:
        print(f"epoch {epoch} loss {loss:.4f}", flush=True)


def train_model(train: dict, epochs: int, hidden: int) -> DigitModel:
    """The default network, trained on the ``train`` dataset with the recipe in the module docstring."""
    classifier = ClassifierConfig(architecture="bilstm", channels="wrench", hidden=hidden)
    training = TrainingConfig(
        epochs=epochs,
        augment="physical",
        reversed_copies=True,
        random_rotation=True,
        rotation_range_deg=180.0,
        seed=0,
    )
    started = time.perf_counter()
    model = DigitModel.fit(
        train["X"],
        train["digit"],
        source_channels=tuple(train["channels"]),
        classifier=classifier,
        training=training,
        progress=report_progress,
    )
    print(f"trained in {time.perf_counter() - started:.0f} s", flush=True)
    return model


def error_summary(name: str, data: dict, predicted: np.ndarray) -> str:
    """One line: how many of ``name``'s digits were read wrong, as what, and by whom."""
    wrong = predicted != data["digit"]
    pairs = Counter(zip(data["digit"][wrong].tolist(), predicted[wrong].tolist(), strict=True)).most_common(4)
    writers = Counter(data["user"][wrong].tolist()).most_common(1)
    top = f"; most by one writer: {writers[0][1]} ({writers[0][0]})" if writers else ""
    listed = ", ".join(f"{a} → {b}: {n}" for (a, b), n in pairs)
    return f"- {name}: {int(wrong.sum())} of {len(wrong)} wrong; {listed or 'none'}{top}"


def not_digits(X: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Touches that are no digit, built from real ones: noise of the digits' spread at their mean press,
    digits with their samples shuffled in time, and the first half of one digit with the second of another."""
    n = len(X) // 2
    noise = rng.normal(size=(n, *X.shape[1:])).astype(np.float32) * X.std(axis=(0, 1))
    fz = CHANNEL_NAMES.index("Fz")
    noise[..., fz] = X[..., fz].mean()
    shuffled = np.stack([case[rng.permutation(len(case))] for case in X[:n]])
    halves = np.concatenate([X[:n, : X.shape[1] // 2], X[n : 2 * n, X.shape[1] // 2 :]], axis=1)
    return {"noise": noise, "shuffled in time": shuffled, "two half digits": halves}


def reject_table(model: DigitModel, data: dict, digits: np.ndarray, confidence: np.ndarray) -> list[str]:
    """What the reject threshold ("please draw it again") turns away, by threshold, on ``data`` (read by
    ``model`` as ``digits`` with ``confidence``) and on touches that are no digit made from it."""
    channels = tuple(data["channels"])
    right = digits == data["digit"]
    made_up = not_digits(data["X"], np.random.default_rng(0))
    garbage = {name: model.predict(X, channels)[1] for name, X in made_up.items()}
    lines = [
        "## Reject threshold",
        "",
        f"On the validation writers ({len(right)} digits, {int((~right).sum())} read wrong), and on touches that are "
        "no digit made from them (`not_digits` in this script): what each confidence threshold turns away. The model "
        f"ships with {model.reject_threshold:g}.",
        "",
        "| threshold | right digits refused | wrong digits refused | " + " | ".join(garbage) + " |",
        "|---|---|---|" + "---|" * len(garbage),
    ]
    for threshold in (0.5, 0.6, 0.7, 0.8, 0.9):
        refused = [f"{(c < threshold).mean() * 100:.0f} %" for c in garbage.values()]
        lines.append(
            f"| {threshold:g} | {(confidence[right] < threshold).mean() * 100:.1f} % | "
            f"{int((confidence[~right] < threshold).sum())} of {int((~right).sum())} | " + " | ".join(refused) + " |"
        )
    return [*lines, ""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--epochs", type=int, default=250)
    parser.add_argument("--inference-rotations", type=int, default=3)
    parser.add_argument("--hidden", type=int, default=64, help="Bi-LSTM hidden units per direction")
    parser.add_argument("--train-writers", type=int, default=60, help="simulated writers in the training set")
    parser.add_argument("--model", type=Path, help="with --evaluate-only: the network to score (default: shipped)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads for training")
    parser.add_argument("--out", type=Path, default=None, help="model folder (default: the shipped one)")
    parser.add_argument("--evaluate-only", action="store_true", help="keep the shipped network, rewrite the report")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    name = f"train, {args.train_writers} writers"
    DATASETS.setdefault(name, replace(DATASETS["train, 60 writers"], users=args.train_writers))
    train, train_meta = dataset(name)
    out = args.out or default_model_dir()
    out.mkdir(parents=True, exist_ok=True)
    if args.evaluate_only:
        model = DigitModel.load(args.model or default_model_dir())
        args.epochs = model.summary["training"]["epochs"]
    else:
        model = train_model(train, args.epochs, args.hidden)
        model.save(out, extra={"dataset": "tools/make_default_model.py"})  # kept even if the report fails
    model.inference_rotations = args.inference_rotations
    model.summary["training"]["inference_rotations"] = args.inference_rotations

    lines = [
        "# The default digit model",
        "",
        "Written by `python tools/make_default_model.py` (see its docstring for the recipe). Accuracy on writers",
        "that were never in training, at poses never in training, every variant drawn for real in the simulation.",
        "The validation writers chose the settings (network size, rotations at inference); the held-out writers",
        "only score them.",
        "",
        f"- training data: {train_meta['cases']} digits of {args.train_writers} writers at 6 random poses "
        "(standard only);",
        f"  offline accuracy on the held-out 30 %: {model.summary['offline_test_accuracy'] * 100:.1f} %",
        f"- network: Bi-LSTM, {model.config.hidden} hidden per direction, wrench input; {args.epochs} epochs, "
        "Adam 0.002;",
        "  physical augmentation (reversal, random rotation ±180°)",
        f"- training time: {model.summary['training_seconds']:.0f} s on this machine (2 cores)",
        f"- inference: the mean of the class probabilities at {args.inference_rotations} rotations "
        f"{360 / args.inference_rotations:.0f}° apart (the digit as drawn is one of them)",
        "",
        "| writers | " + " | ".join(TEST_VARIANTS.replace("rot:", "rot ").split(",")) + " | segmented |",
        "|---|" + "---|" * (len(TEST_VARIANTS.split(",")) + 1),
    ]
    scores, errors, readings = {}, [], {}
    for name in [n for n in DATASETS if not n.startswith("train")]:  # validation first: chose the settings
        data, meta = dataset(name)
        for rotations in sorted({args.inference_rotations, 1}, reverse=True):
            model.inference_rotations = rotations
            reading = model.predict(data["X"], tuple(data["channels"]))
            if rotations == args.inference_rotations:
                readings[name] = data, reading
            predicted = reading[0]
            row = []
            for text in TEST_VARIANTS.split(","):
                variant = parse_variant(text).name
                mask = data["variant"] == variant
                accuracy = float((predicted[mask] == data["digit"][mask]).mean()) if mask.any() else float("nan")
                if rotations == args.inference_rotations:
                    scores[f"{name}/{variant}"] = accuracy
                row.append(f"{accuracy * 100:.1f} % ({int(mask.sum())})")
            label = name if rotations == args.inference_rotations else f"{name}, as drawn only"
            segmented = f"{meta['cases']}/{meta['digits_drawn']} ({meta['spurious']} spurious)"
            lines.append(f"| {label} | " + " | ".join(row) + f" | {segmented} |")
        model.inference_rotations = args.inference_rotations
        predicted = readings[name][1][0]
        errors.append(error_summary(name, data, predicted))
        if name == "held-out writers, fast physics":
            standard = data["variant"] == "standard"
            confusion_matrix_png(
                data["digit"][standard],
                predicted[standard],
                out / "confusion.png",
                "held-out writers, random poses, standard",
            )
    lines += ["", "Errors, every variant together (true → read):", "", *errors]
    lines += ["", "![Confusion matrix, held-out writers, standard digits](confusion.png)", ""]
    validation, (digits, confidence, *_) = readings["validation writers, fast physics"]
    lines += reject_table(model, validation, digits, confidence)
    model.summary.pop("held_out_accuracy", None)  # the name before validation writers were scored too
    model.summary["accuracy_by_set"] = scores
    model.save(out, extra={"dataset": "tools/make_default_model.py"})
    write_atomically(out / "REPORT.md", lambda handle: handle.write("\n".join(lines).encode()))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
