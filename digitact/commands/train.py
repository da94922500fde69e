"""``digitact train``: a digit classifier from a dataset (``digitact simulate`` or ``import-mat`` output), or
from a recipe (``recipes/*.yaml``) that names its own simulated datasets.

The paper's settings by default (``recipes/paper.yaml``): Bi-LSTM with 23 hidden units on the wrench,
Adam at 0.002, 500 epochs, 70/30 split. ``--recipe FILE`` takes every setting from the recipe instead;
a recipe with datasets builds them (or reuses its cache of them) and needs no DATASET. ``--check``
trains the recipe and compares the weights with a model's (the shipped one by default), printing both
hashes: the shipped model rebuilt bit for bit, or not. Writes MODEL_DIR/weights.pt and
MODEL_DIR/model.json (configuration, normalization, scores).

    digitact train DATASET -o MODEL_DIR [--hidden 23 --epochs 500 …]
    digitact train DATASET --recipe recipes/paper.yaml -o MODEL_DIR
    digitact train --recipe recipes/default_model.yaml -o MODEL_DIR
    digitact train --recipe recipes/default_model.yaml --check
"""

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from digitact.commands.common import CommandError, add_workers_argument, check_workers
from digitact.learning.recipes import Recipe, build_datasets, load_recipe, train_recipe, weights_digest
from digitact.learning.training import AUGMENTATIONS, LR_SCHEDULES, TrainingConfig, fit_model
from digitact.service.config_files import ConfigFileError
from digitact.service.logs import NpzFileError, read_npz
from digitact.service.recognition.classifiers import ARCHITECTURES, CHANNEL_SETS, ClassifierConfig
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel
from digitact.service.recognition.resampling import RESAMPLING

__all__ = ["load_dataset", "recipe_from_arguments", "register", "run"]

Progress = Callable[[int, float], None]
"""``progress(epoch, loss)`` after each epoch."""

# The settings a recipe holds, as flags: (flag, its default without a recipe). With --recipe they are refused.
SETTINGS = {
    "architecture": "bilstm",
    "channels": "wrench",
    "hidden": ClassifierConfig.hidden,
    "epochs": TrainingConfig.epochs,
    "learning_rate": TrainingConfig.learning_rate,
    "lr_schedule": TrainingConfig.lr_schedule,
    "test_fraction": TrainingConfig.test_fraction,
    "batch_size": TrainingConfig.batch_size,
    "seed": TrainingConfig.seed,
    "augment": TrainingConfig.augment,
    "reversed": False,
    "rotations": "",
    "random_rotation": False,
    "rotation_range": TrainingConfig.rotation_range_deg,
    "inference_rotations": TrainingConfig.inference_rotations,
}


def register(subparsers) -> None:
    """Adds the ``train`` subcommand."""
    parser = subparsers.add_parser(
        "train", help="train a digit classifier", description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument(
        "dataset", metavar="DATASET", nargs="?", help="dataset.npz, or a folder holding one (none for a recipe's own)"
    )
    parser.add_argument("-o", "--output", metavar="MODEL_DIR", help="where the model goes (required unless --check)")
    parser.add_argument("--recipe", metavar="FILE", help="every setting from this recipe (recipes/*.yaml)")
    parser.add_argument(
        "--check",
        nargs="?",
        const=str(default_model_dir()),
        metavar="MODEL_DIR",
        help="with --recipe: train, then compare the weights with MODEL_DIR's (default: the shipped model); "
        "exit 1 if they differ",
    )
    parser.add_argument("--cache", metavar="DIR", help="with --recipe: where its datasets are cached (its cache_dir)")
    add_workers_argument(parser)
    settings = parser.add_argument_group("settings without a recipe (recipes/paper.yaml's by default)")
    settings.add_argument("--architecture", choices=ARCHITECTURES)
    settings.add_argument("--channels", choices=CHANNEL_SETS)
    settings.add_argument("--hidden", type=int, help="hidden units per direction")
    settings.add_argument("--epochs", type=int)
    settings.add_argument("--learning-rate", type=float)
    settings.add_argument("--lr-schedule", choices=LR_SCHEDULES, help="constant (the paper) or cosine decay to 0")
    settings.add_argument("--test-fraction", type=float, help="cases held out for the offline accuracy (0: none)")
    settings.add_argument("--batch-size", type=int)
    settings.add_argument("--seed", type=int)
    settings.add_argument("--augment", choices=AUGMENTATIONS, help="formulas for the copies below")
    settings.add_argument("--reversed", action="store_true", default=None, help="add reversed copies")
    settings.add_argument("--rotations", help="comma-separated angles [deg] of rotated copies, e.g. 90,-90")
    settings.add_argument(
        "--random-rotation", action="store_true", default=None, help="a fresh random angle per case and epoch"
    )
    settings.add_argument("--rotation-range", type=float, help="random angles within ± this [deg]")
    settings.add_argument(
        "--inference-rotations",
        type=int,
        help="classify at this many rotations over 360° and average (for --random-rotation models)",
    )
    parser.set_defaults(run=run)


def load_dataset(path: str) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], dict[str, np.ndarray]]:
    """(X, digit, channels, every array) of a dataset file; CommandError if it is not one."""
    file = Path(path)
    if file.is_dir():
        file = file / "dataset.npz"
    if not file.is_file():
        raise CommandError(f"{path}: no such file, nor a folder holding a dataset.npz")
    try:
        arrays = read_npz(file)
    except NpzFileError as error:
        raise CommandError(f"{error} (expected a digitact dataset)") from error
    for key in ("X", "digit", "channels"):
        if key not in arrays:
            raise CommandError(f"{file}: key '{key}' missing (not a digitact dataset)")
    X, y = arrays["X"], arrays["digit"]
    if X.ndim != 3 or X.shape[0] != y.shape[0] or X.shape[2] != arrays["channels"].shape[0]:
        raise CommandError(f"{file}: key 'X' has shape {X.shape}, expected (n, T, {arrays['channels'].shape[0]})")
    return X, y, tuple(str(c) for c in arrays["channels"]), arrays


def dataset_resampling(arrays: dict[str, np.ndarray]) -> str:
    """How the dataset's segments were resampled, as its metadata says (``unknown`` if it does not)."""
    try:
        return str(json.loads(str(arrays["metadata"]))["features"]["resampling"])
    except (KeyError, TypeError, ValueError):
        return "unknown"


def recipe_from_arguments(args: argparse.Namespace) -> Recipe:
    """The recipe the flags describe (each unset flag at its paper default); ValueError for bad values."""
    value = {
        name: default if getattr(args, name) is None else getattr(args, name) for name, default in SETTINGS.items()
    }
    rotations = [float(a) for a in value["rotations"].split(",") if a.strip()]
    if (value["reversed"] or rotations or value["random_rotation"]) and value["augment"] == "none":
        raise ValueError("--reversed, --rotations and --random-rotation need --augment paper or physical")
    classifier = ClassifierConfig(
        architecture=value["architecture"], channels=value["channels"], hidden=value["hidden"]
    )
    training = TrainingConfig(
        epochs=value["epochs"],
        learning_rate=value["learning_rate"],
        lr_schedule=value["lr_schedule"],
        test_fraction=value["test_fraction"],
        batch_size=value["batch_size"],
        seed=value["seed"],
        augment=value["augment"],
        reversed_copies=value["reversed"],
        rotation_angles_deg=rotations,
        random_rotation=value["random_rotation"],
        rotation_range_deg=value["rotation_range"],
        inference_rotations=value["inference_rotations"],
    )
    return Recipe(classifier=classifier, training=training, threads=max(1, torch.get_num_threads()))


def _recipe(args: argparse.Namespace) -> Recipe:
    """The recipe of the command line: the file's, or the flags'."""
    if args.recipe is None:
        if args.check is not None or args.cache is not None:
            raise CommandError("--check and --cache need --recipe")
        try:
            return recipe_from_arguments(args)
        except ValueError as error:
            raise CommandError(str(error)) from error
    given = [name for name in SETTINGS if getattr(args, name) is not None]
    if given:
        flags = ", ".join("--" + name.replace("_", "-") for name in given)
        raise CommandError(f"{flags}: the recipe sets these; edit a copy of {args.recipe} instead")
    try:
        return load_recipe(args.recipe)
    except ConfigFileError as error:
        raise CommandError(str(error)) from error


def _command_line_dataset(args: argparse.Namespace, recipe: Recipe) -> Callable[[Progress], DigitModel]:
    """Loads the DATASET of the command line (for a recipe without datasets); returns what trains on it."""
    X, y, channels, arrays = load_dataset(args.dataset)
    resampling = dataset_resampling(arrays)
    if resampling != RESAMPLING:
        # A model learns the inputs it is shown; the service will show it bin-mean segments.
        print(
            f"warning: {args.dataset} was resampled by '{resampling}', the service resamples by '{RESAMPLING}': "
            "make the dataset again (digitact simulate, digitact import-mat) for a model that reads live digits"
        )
    print(
        f"{len(y)} cases, channels {recipe.classifier.channels} of {len(channels)}, {recipe.classifier.architecture} "
        f"hidden {recipe.classifier.hidden}, {recipe.training.epochs} epochs"
    )

    def train(progress: Progress) -> DigitModel:
        torch.set_num_threads(recipe.threads)
        model = fit_model(
            X, y, source_channels=channels, classifier=recipe.classifier, training=recipe.training, progress=progress
        )
        model.summary["resampling"] = resampling
        return model

    return train


def _recipe_datasets(args: argparse.Namespace, recipe: Recipe) -> Callable[[Progress], DigitModel]:
    """Builds (or reuses) the recipe's datasets; returns what trains on them."""
    parts = build_datasets(recipe, cache_dir=args.cache, workers=check_workers(args.workers), progress=print)
    cases = sum(len(part["digit"]) for part in parts)
    print(f"{cases} cases of {len(parts)} datasets ({', '.join(d.name for d in recipe.datasets)})")
    return lambda progress: train_recipe(recipe, parts, progress=progress)


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input. With --check: 0 if the weights match, 1 if not."""
    recipe = _recipe(args)
    if args.output is None and args.check is None:
        raise CommandError("-o/--output MODEL_DIR is required (or --check, which trains into a scratch folder)")
    if recipe.datasets and args.dataset is not None:
        raise CommandError(f"{args.dataset}: {args.recipe} names its own datasets; give no DATASET")
    if not recipe.datasets and args.dataset is None:
        raise CommandError("DATASET is required (the recipe names no datasets)")
    output = Path(args.output) if args.output else Path("out") / "recipe_check" / Path(args.recipe).stem
    # The data first: a bad file is one error line, with no progress bar opened before it.
    train = _recipe_datasets(args, recipe) if recipe.datasets else _command_line_dataset(args, recipe)
    with tqdm(total=recipe.training.epochs, unit="epoch", dynamic_ncols=True) as bar:

        def progress(epoch: int, loss: float) -> None:
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4f}")

        try:
            model = train(progress)
        except ValueError as error:
            raise CommandError(str(error)) from error
    source = {"recipe": str(args.recipe)} if args.recipe else {}
    model.save(output, extra={"dataset": str(args.dataset or args.recipe), **source})
    s = model.summary
    offline = (
        f"offline accuracy {s['offline_test_accuracy'] * 100:.2f} % on {s['test_cases']} held-out cases"
        if s["test_cases"]
        else "no cases held out (test_fraction 0, or too few cases)"
    )
    print(f"{offline} (train {s['train_accuracy'] * 100:.2f} %), {s['training_seconds']:.0f} s")
    print(f"wrote {output}/model.json and weights.pt")
    if args.check is None:
        return 0
    return _compare_weights(output, Path(args.check))


def _compare_weights(rebuilt: Path, reference: Path) -> int:
    """Prints both weights' hashes (and, if they differ, whether the training data did): 0 if equal."""
    ours, theirs = weights_digest(rebuilt), weights_digest(reference)
    print(f"weights sha256 rebuilt   {ours}  ({rebuilt}/weights.pt)")
    print(f"weights sha256 reference {theirs}  ({reference}/weights.pt)")
    if ours == theirs:
        print("identical: the recipe rebuilds the reference bit for bit")
        return 0
    built = json.loads((rebuilt / "model.json").read_text())
    reference_doc = json.loads((reference / "model.json").read_text())
    cases = (built["summary"].get("cases"), reference_doc["summary"].get("cases"))
    if cases[0] != cases[1]:
        why = f"the training data differ ({cases[0]} cases here, {cases[1]} in the reference)"
    elif not np.array_equal(built["input_mean"], reference_doc["input_mean"]):
        why = f"as many cases ({cases[0]}) but other inputs: other data, or another split (training.seed)"
    else:
        why = "the same data (cases and input normalization equal) but other weights: the training ran otherwise"
    print(f"DIFFERENT: {why}")
    return 1
