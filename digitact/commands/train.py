"""``digitact train``: a digit classifier from a dataset (``digitact simulate`` or ``import-mat`` output).

The paper's settings by default: Bi-LSTM with 23 hidden units on the wrench,
Adam at 0.002, 500 epochs, 70/30 split. Writes MODEL_DIR/weights.pt and
MODEL_DIR/model.json (configuration, normalization, scores).
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from digitact.commands.common import CommandError
from digitact.service.logs import NpzFileError, read_npz
from digitact.service.recognition.classifiers import ARCHITECTURES, CHANNEL_SETS, ClassifierConfig
from digitact.service.recognition.model import AUGMENTATIONS, LR_SCHEDULES, DigitModel, TrainingConfig
from digitact.service.recognition.resampling import RESAMPLING

__all__ = ["load_dataset", "register", "run"]


def register(subparsers) -> None:
    """Adds the ``train`` subcommand."""
    parser = subparsers.add_parser("train", help="train a digit classifier", description=__doc__)
    parser.add_argument("dataset", metavar="DATASET", help="dataset.npz, or a folder holding one")
    parser.add_argument("-o", "--output", required=True, metavar="MODEL_DIR", help="where the model goes")
    parser.add_argument("--architecture", choices=ARCHITECTURES, default="bilstm")
    parser.add_argument("--channels", choices=CHANNEL_SETS, default="wrench")
    parser.add_argument("--hidden", type=int, default=ClassifierConfig.hidden, help="hidden units per direction")
    parser.add_argument("--epochs", type=int, default=TrainingConfig.epochs)
    parser.add_argument("--learning-rate", type=float, default=TrainingConfig.learning_rate)
    parser.add_argument(
        "--lr-schedule", choices=LR_SCHEDULES, default="constant", help="constant (the paper) or cosine decay to 0"
    )
    parser.add_argument(
        "--test-fraction",
        type=float,
        default=TrainingConfig.test_fraction,
        help="cases held out for the offline accuracy (0: train on all)",
    )
    parser.add_argument("--batch-size", type=int, default=TrainingConfig.batch_size)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--augment", choices=AUGMENTATIONS, default="none", help="formulas for the copies below")
    parser.add_argument("--reversed", action="store_true", help="add reversed copies")
    parser.add_argument("--rotations", default="", help="comma-separated angles [deg] of rotated copies, e.g. 90,-90")
    parser.add_argument("--random-rotation", action="store_true", help="a fresh random angle per case and epoch")
    parser.add_argument("--rotation-range", type=float, default=180.0, help="random angles within ± this [deg]")
    parser.add_argument(
        "--inference-rotations",
        type=int,
        default=1,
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


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input."""
    X, y, channels, arrays = load_dataset(args.dataset)
    resampling = dataset_resampling(arrays)
    if resampling != RESAMPLING:
        # A model learns the inputs it is shown; the service will show it bin-mean segments.
        print(
            f"warning: {args.dataset} was resampled by '{resampling}', the service resamples by '{RESAMPLING}': "
            "make the dataset again (digitact simulate, digitact import-mat) for a model that reads live digits"
        )
    try:
        rotations = [float(a) for a in args.rotations.split(",") if a.strip()]
        classifier = ClassifierConfig(architecture=args.architecture, channels=args.channels, hidden=args.hidden)
        training = TrainingConfig(
            epochs=args.epochs,
            learning_rate=args.learning_rate,
            lr_schedule=args.lr_schedule,
            test_fraction=args.test_fraction,
            batch_size=args.batch_size,
            seed=args.seed,
            augment=args.augment,
            reversed_copies=args.reversed,
            rotation_angles_deg=rotations,
            random_rotation=args.random_rotation,
            rotation_range_deg=args.rotation_range,
            inference_rotations=args.inference_rotations,
        )
        if (args.reversed or rotations or args.random_rotation) and args.augment == "none":
            raise ValueError("--reversed, --rotations and --random-rotation need --augment paper or physical")
    except ValueError as error:
        raise CommandError(str(error)) from error
    torch.set_num_threads(max(1, torch.get_num_threads()))
    print(
        f"{len(y)} cases, channels {args.channels} of {len(channels)}, {classifier.architecture} "
        f"hidden {classifier.hidden}, {training.epochs} epochs"
    )
    with tqdm(total=training.epochs, unit="epoch", dynamic_ncols=True) as bar:

        def progress(epoch: int, loss: float) -> None:
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4f}")

        try:
            model = DigitModel.fit(
                X, y, source_channels=channels, classifier=classifier, training=training, progress=progress
            )
        except ValueError as error:
            raise CommandError(str(error)) from error
    model.summary["resampling"] = resampling
    model.save(args.output, extra={"dataset": str(args.dataset)})
    s = model.summary
    offline = (
        f"offline accuracy {s['offline_test_accuracy'] * 100:.2f} % on {s['test_cases']} held-out cases"
        if s["test_cases"]
        else "no cases held out (--test-fraction 0)"
    )
    print(f"{offline} (train {s['train_accuracy'] * 100:.2f} %), {s['training_seconds']:.0f} s")
    print(f"wrote {args.output}/model.json and weights.pt")
    return 0
