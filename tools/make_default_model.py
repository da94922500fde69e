"""Train the shipped default digit model and write its report.

1. Training data, standard digits only: 60 simulated writers (user1..user60) × 5 of each digit at 6
   random poses within the paper's ranges, fast physics (seed 1000); and 40 other writers
   (user401..user440) × 3 of each digit at 3 random poses in the full Drake world with real contact
   (seed 5000), which has the stiction and finger lag the quasi-static fast path lacks.
2. Validation data: 8 other writers (user301..) drawing every digit twice in each variant below at 3
   other poses, fast physics, and 8 + 20 more (user321.., user341..) once each in full contact. The
   settings were chosen on them alone: network size and rotations at inference (fast set), then the
   training data and epochs by ``--compare`` (the mean of the 7 fast cells and the 7 pooled
   full-contact cells): adding the full-contact training set at 200 epochs beat 250 epochs, the
   fast-only model, and adding also 40 more writers' digits drawn reversed in full contact
   (``--full-contact-reversed-writers 40``). The 20 extra validation writers were added after that
   choice to check it, and upheld it; the report scores the shipped model on the 800 reversed digits.
   When the segments became bin means instead of samples (service/recognition/resampling.py; every
   dataset here segmented again from its logs), the same rule chose the wrench + touch-path input
   (``--channels wrench+touch``, 98.2 %) over the wrench alone retrained (97.7 %). Then a cosine decay
   of Adam's rate to 0 over the epochs (``--lr-schedule cosine``, 98.36 %) beat the paper's constant
   rate (98.21 %) and, by a hair, the same with every training case trained on (``--test-fraction 0
   --epochs 140``, the same number of steps: 98.35 %).
   Held-out data: 12 writers never seen in training (user101..) drawing every digit 3 times standard,
   reversed, rotated +90, −90, 45, 135 and 180 degrees for real, at 4 other random poses, fast physics;
   and 6 + 6 + 20 more (user201.., user211.., user231..) once each at 3 other poses in full contact
   (the 20 were added after the choice, and scored once). Confirmation data, declared after the
   cosine-schedule model was chosen (every set above had been read by earlier shipped models): 12 more
   writers (user121..) on the fast path and 20 (user261..) in full contact, drawn as the held-out ones.
3. Train: Bi-LSTM (64 hidden per direction) on the wrench and the touch path recovered from it (centred
   on the digit, scaled to its size: ``wrench+touch``), Adam from the paper's rate 0.002 decaying to 0
   along a cosine, the paper's 70/30 split, 200 epochs, with our physical augmentation: a reversed
   copy of half the cases and a fresh random rotation (±180°) of every case in every epoch.
4. Classify at 3 rotations 120° apart and average (``inference_rotations``): of the settings within
   0.85 ms per digit on one core (benchmarks/classifier.py), the best on the validation writers for the
   wrench network (kept for wrench+touch, which costs 1.1× as much), and
5. write the model into service/recognition/default_model/ with REPORT.md and confusion.png; the
   report also scores the same network without rotation averaging, and pools every full-contact
   held-out digit into one row for the targets.

Datasets are cached in out/default_model_work/ (delete it to regenerate). ``--evaluate-only`` keeps
the network (the shipped one, or ``--model``) and rewrites its settings and report into ``--out`` (the
shipped folder by default): a minute instead of ten. ``--compare DIR …`` scores models on the
validation writers alone and prints the rule's mean.

    python tools/make_default_model.py [--epochs 200] [--inference-rotations 3] [--train-writers 60]
        [--full-contact-writers 40] [--hidden 64] [--channels wrench+touch] [--lr-schedule cosine]
    python tools/make_default_model.py --evaluate-only --inference-rotations 4 --out out/k4
    python tools/make_default_model.py --compare service/recognition/default_model out/cand/B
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

from digitact.clients.simulation.dataset import FEATURES, DatasetSpec, cached_dataset
from digitact.clients.simulation.writers import parse_variant
from digitact.evaluation.figures import confusion_matrix_png
from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.classifiers import ARCHITECTURES, ClassifierConfig
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import LR_SCHEDULES, DigitModel, TrainingConfig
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
    # Real contact (stiction, finger lag) that the quasi-static path lacks, drawn by other writers.
    "train, 40 writers, full physics": DatasetSpec(
        users=40, per_digit=3, poses="random:3", physics="full", seed=5000, first_user=401
    ),
    # 40 more writers drawing reversed for real: in full contact, time reversal of a standard digit is
    # further from a digit drawn reversed than on the fast path (a candidate, chosen on the validation sets).
    "train, 40 writers, full physics, reversed": DatasetSpec(
        users=40,
        per_digit=2,
        variants=[parse_variant("reversed")],
        poses="random:3",
        physics="full",
        seed=5100,
        first_user=441,
    ),
    # Choose among settings (network size, rotations, training data); the held-out sets only score the choice.
    "validation writers, fast physics": every_variant(8, 2, "random:3", "fast", seed=4000, first_user=301),
    "validation writers, full physics": every_variant(8, 1, "random:3", "full", seed=4100, first_user=321),
    # Added when 80 digits per variant proved too few to tell the candidates apart in full contact.
    "more validation writers, full physics": every_variant(20, 1, "random:3", "full", seed=4200, first_user=341),
    "held-out writers, fast physics": every_variant(12, 3, "random:4", "fast", seed=2000, first_user=101),
    "held-out writers, full physics": every_variant(6, 1, "random:3", "full", seed=3000, first_user=201),
    # Added after the model was chosen, to read the full-contact figures on twice the digits.
    "more held-out writers, full physics": every_variant(6, 1, "random:3", "full", seed=3100, first_user=211),
    # Added after the full-contact training set was chosen: 20 writers never scored before, for the targets.
    "fresh held-out writers, full physics": every_variant(20, 1, "random:3", "full", seed=3200, first_user=231),
    # Declared after the cosine-schedule model was chosen, and scored once with it: every set above had
    # been read by earlier shipped models, so a model chosen after them is scored here on writers no
    # model or choice had seen.
    "confirmation writers, fast physics": every_variant(12, 3, "random:4", "fast", seed=2100, first_user=121),
    "confirmation writers, full physics": every_variant(20, 1, "random:3", "full", seed=3300, first_user=261),
}


def dataset(name: str) -> tuple[dict, dict]:
    folder = WORK / name.replace(" ", "_").replace(",", "")
    arrays = cached_dataset(DATASETS[name], folder, workers=os.cpu_count() or 1, progress=print)
    return arrays, json.loads(str(arrays["metadata"]))


def stacked(parts: list[dict], keys: tuple[str, ...]) -> dict:
    """The ``keys`` columns of several datasets one after the other, with their (equal) channels."""
    channels = [tuple(part["channels"]) for part in parts]
    if len(set(channels)) != 1:
        raise ValueError(f"datasets with different channels cannot be pooled: {channels}")
    return {key: np.concatenate([part[key] for part in parts]) for key in keys} | {"channels": channels[0]}


def training_data(names: list[str]) -> dict:
    """The named training datasets as one: their cases one after the other."""
    return stacked([dataset(name)[0] for name in names], ("X", "digit"))


def training_set_names(fast_writers: int, full_writers: int, full_reversed_writers: int) -> list[str]:
    """The training sets for these writer counts (0: leave that set out), each registered in DATASETS:
    the sets there with their number of writers changed."""
    names = []
    for writers, base in (
        (fast_writers, "train, 60 writers"),
        (full_writers, "train, 40 writers, full physics"),
        (full_reversed_writers, "train, 40 writers, full physics, reversed"),
    ):
        if writers:
            name = base.replace(f"{DATASETS[base].users} writers", f"{writers} writers")
            DATASETS.setdefault(name, replace(DATASETS[base], users=writers))
            names.append(name)
    return names


def writer_numbers(spec: DatasetSpec) -> set[int]:
    return set(range(spec.first_user, spec.first_user + spec.users))


# What a model's summary says of its training data; models made before it said so had this one set.
FAST_ONLY_TRAINING = {"train, 60 writers": {"users": 60, "per_digit": 5, "poses": "random:6", "physics": "fast"}}


def training_sets_not_seen(model: DigitModel) -> list[str]:
    """The training sets in DATASETS none of whose writers ``model`` was trained on (none if its training
    sets are not all in DATASETS: a model made with other writer counts, in another run)."""
    trained_on = model.summary.get("training_sets", FAST_ONLY_TRAINING)
    if not all(name in DATASETS for name in trained_on):
        return []
    seen = set().union(*(writer_numbers(DATASETS[name]) for name in trained_on))
    return [n for n in DATASETS if n.startswith("train") and not writer_numbers(DATASETS[n]) & seen]


def training_sets_text(model: DigitModel) -> str:
    """Which digits the model was trained on, in words."""
    words = []
    for spec in model.summary.get("training_sets", FAST_ONLY_TRAINING).values():
        poses = spec["poses"].replace("random:", "") + " random poses"
        drawn = " and ".join(spec.get("variants", ["standard"]))
        words.append(
            f"{spec['users']} writers × {spec['per_digit']} of each digit {drawn} at {poses}, {spec['physics']} physics"
        )
    return "; ".join(words)


def validation_sets() -> dict[str, dict]:
    """The validation digits the settings are chosen on: the fast-physics writers, and every full-contact
    validation set pooled into one."""
    full = [dataset(name)[0] for name in DATASETS if "validation" in name and name.endswith("full physics")]
    return {
        "fast physics": dataset("validation writers, fast physics")[0],
        "full physics": stacked(full, ("X", "digit", "variant")),
    }


def compare_on_validation(folders: list[Path], rotations: int) -> None:
    """Prints each model's accuracy on the validation sets, by variant, and the mean of those cells:
    the rule that chose the shipped model's settings. The held-out writers are not read."""
    sets = validation_sets()
    for folder in folders:
        model = DigitModel.load(folder)
        model.inference_rotations = rotations
        cells = []
        for label, data in sets.items():
            accuracies, text = variant_accuracies(
                data["digit"], model.predict(data["X"], tuple(data["channels"]))[0], data["variant"]
            )
            cells += accuracies.values()
            print(f"{folder}: {label}: " + " | ".join(text))
        training_s = model.summary.get("training_seconds", float("nan"))
        print(f"{folder}: mean of the {len(cells)} cells {np.mean(cells) * 100:.2f} % (trained in {training_s:.0f} s)")


def network_text(config: ClassifierConfig) -> str:
    """ "Bi-LSTM, 64 hidden per direction" or "1-D CNN, base width 64"."""
    if config.architecture == "bilstm":
        return f"Bi-LSTM, {config.hidden} hidden per direction"
    return f"1-D CNN, base width {2 * config.hidden}"


def offline_text(summary: dict) -> str:
    """The paper's offline accuracy (on the training data's held-out share), or that none was kept out."""
    fraction = summary["training"].get("test_fraction", 0.3)
    if not summary["test_cases"]:
        return "every training case was trained on (no offline split)"
    return f"offline accuracy on the held-out {fraction * 100:.0f} %: {summary['offline_test_accuracy'] * 100:.1f} %"


def optimizer_text(training: dict) -> str:
    """``Adam 0.002`` (the paper's), or with the cosine schedule if the model used it."""
    text = f"Adam {training['learning_rate']:g}"
    return text + ", cosine decay to 0" if training.get("lr_schedule", "constant") == "cosine" else text


def report_progress(epoch: int, loss: float) -> None:
    if epoch % 50 == 0:
        print(f"epoch {epoch} loss {loss:.4f}", flush=True)


def train_model(
    train: dict, epochs: int, classifier: ClassifierConfig, *, lr_schedule: str, test_fraction: float
) -> DigitModel:
    """The ``classifier`` network, trained on the ``train`` dataset with the recipe in the module docstring."""
    training = TrainingConfig(
        epochs=epochs,
        lr_schedule=lr_schedule,
        test_fraction=test_fraction,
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


def variant_accuracies(
    truth: np.ndarray, predicted: np.ndarray, variants: np.ndarray
) -> tuple[dict[str, float], list[str]]:
    """Accuracy in each of TEST_VARIANTS drawn ({variant name: fraction}) and the table cells "98.1 % (160)"."""
    accuracies, cells = {}, []
    for text in TEST_VARIANTS.split(","):
        variant = parse_variant(text).name
        mask = variants == variant
        if not mask.any():
            cells.append("–")  # a set drawn in some variants only
            continue
        accuracies[variant] = float((predicted[mask] == truth[mask]).mean())
        cells.append(f"{accuracies[variant] * 100:.1f} % ({int(mask.sum())})")
    return accuracies, cells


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
    parser.add_argument("--epochs", type=int, default=200)
    parser.add_argument("--inference-rotations", type=int, default=3)
    parser.add_argument("--architecture", choices=ARCHITECTURES, default="bilstm")
    parser.add_argument("--hidden", type=int, default=64, help="Bi-LSTM hidden units per direction (CNN: width ÷ 2)")
    parser.add_argument(
        "--channels", choices=("wrench", "wrench+touch"), default="wrench+touch", help="the network's input channels"
    )
    parser.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="cosine", help="Adam's rate over the epochs")
    parser.add_argument(
        "--test-fraction",
        type=float,
        default=TrainingConfig.test_fraction,
        help="training cases kept out for the offline accuracy (0: none)",
    )
    parser.add_argument("--per-case-scale", action="store_true", help="divide each digit's wrench by its mean press")
    parser.add_argument(
        "--train-writers", type=int, default=60, help="simulated writers in the fast-physics training set"
    )
    parser.add_argument(
        "--full-contact-writers", type=int, default=40, help="writers in the full-contact training set (0: none)"
    )
    parser.add_argument(
        "--full-contact-reversed-writers",
        type=int,
        default=0,
        help="writers in the full-contact set of digits drawn reversed (0: none)",
    )
    parser.add_argument("--model", type=Path, help="with --evaluate-only: the network to score (default: shipped)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads for training")
    parser.add_argument("--out", type=Path, default=None, help="model folder (default: the shipped one)")
    parser.add_argument("--evaluate-only", action="store_true", help="keep the shipped network, rewrite the report")
    parser.add_argument(
        "--compare",
        type=Path,
        nargs="+",
        metavar="MODEL_DIR",
        help="only score these models on the validation writers (the rule that chose the shipped one)",
    )
    args = parser.parse_args()
    if args.compare:
        compare_on_validation(args.compare, args.inference_rotations)
        return
    torch.set_num_threads(args.threads)
    out = args.out or default_model_dir()
    out.mkdir(parents=True, exist_ok=True)
    if args.evaluate_only:
        model = DigitModel.load(args.model or default_model_dir())
        args.epochs = model.summary["training"]["epochs"]
    else:
        names = training_set_names(args.train_writers, args.full_contact_writers, args.full_contact_reversed_writers)
        train = training_data(names)
        classifier = ClassifierConfig(
            architecture=args.architecture,
            channels=args.channels,
            hidden=args.hidden,
            per_case_scale=args.per_case_scale,
        )
        model = train_model(
            train, args.epochs, classifier, lr_schedule=args.lr_schedule, test_fraction=args.test_fraction
        )
        model.summary["training_sets"] = {
            name: {
                **{key: getattr(DATASETS[name], key) for key in ("users", "per_digit", "poses", "physics")},
                "variants": [variant.name for variant in DATASETS[name].variants],
            }
            for name in names
        }
        model.summary["resampling"] = FEATURES["resampling"]  # what every dataset here is cached with
        model.save(out, extra={"dataset": "tools/make_default_model.py"})  # kept even if the report fails
    model.inference_rotations = args.inference_rotations
    model.summary["training"]["inference_rotations"] = args.inference_rotations

    lines = [
        "# The default digit model",
        "",
        "Written by `python tools/make_default_model.py` (see its docstring for the recipe). Accuracy on writers",
        "that were never in training, at poses never in training, every variant drawn for real in the simulation.",
        "The validation writers chose the settings (network size, rotations at inference, the full-contact training",
        "set, epochs, the learning-rate schedule); the held-out writers only score them.",
        "",
        f"- training data: {model.summary['cases']} digits: " + training_sets_text(model) + ";",
        f"  {offline_text(model.summary)}",
        f"- network: {network_text(model.config)}, {model.config.channels} input; {args.epochs} epochs, "
        f"{optimizer_text(model.summary['training'])};",
        "  physical augmentation (reversal, random rotation ±180°)",
        f"- segments: resampled to 100 by {model.summary.get('resampling', 'linear-interpolation')}",
        f"- training time: {model.summary['training_seconds']:.0f} s on this machine (2 cores)",
        f"- inference: the mean of the class probabilities at {args.inference_rotations} rotations "
        f"{360 / args.inference_rotations:.0f}° apart (the digit as drawn is one of them)",
        "",
        "| writers | " + " | ".join(TEST_VARIANTS.replace("rot:", "rot ").split(",")) + " | segmented |",
        "|---|" + "---|" * (len(TEST_VARIANTS.split(",")) + 1),
    ]
    scores, errors, readings = {}, [], {}
    # Validation first (it chose the settings), then held-out writers, then candidate training sets this
    # model was not trained on: writers it never saw too.
    unseen_training = training_sets_not_seen(model)
    for name in [n for n in DATASETS if not n.startswith("train")] + unseen_training:
        data, meta = dataset(name)
        title = f"{name} (not trained on)" if name.startswith("train") else name
        segmented = f"{meta['cases']}/{meta['digits_drawn']} ({meta['spurious']} spurious)"
        for rotations in sorted({args.inference_rotations, 1}, reverse=True):
            model.inference_rotations = rotations
            reading = model.predict(data["X"], tuple(data["channels"]))
            accuracies, cells = variant_accuracies(data["digit"], reading[0], data["variant"])
            if rotations == args.inference_rotations:
                readings[name] = data, reading
                scores.update({f"{name}/{variant}": accuracy for variant, accuracy in accuracies.items()})
            label = title if rotations == args.inference_rotations else f"{title}, as drawn only"
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {segmented} |")
        model.inference_rotations = args.inference_rotations
        if "held-out" in name:
            pooled_row_at = len(lines)  # the pooled row below goes after the last held-out set's rows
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
    # The targets in full contact, read on every held-out full-contact digit at once.
    pooled = [name for name in readings if "held-out" in name and name.endswith("full physics")]
    column = stacked([readings[n][0] for n in pooled], ("digit", "variant"))
    predicted = np.concatenate([readings[n][1][0] for n in pooled])
    accuracies, cells = variant_accuracies(column["digit"], predicted, column["variant"])
    scores.update({f"all held-out writers, full physics/{variant}": a for variant, a in accuracies.items()})
    lines.insert(pooled_row_at, f"| **all {len(pooled)} held-out full-physics sets** | " + " | ".join(cells) + " | |")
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
