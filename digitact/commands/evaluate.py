"""``digitact evaluate``: the paper's experiments (Tables 1–2) on simulated writers, as a markdown report.

Simulates the training and test sets (cached in OUT/data), trains the paper's networks, and writes
OUT/report.md with the two tables, extra rotation angles, the Bi-LSTM beside a 1-D CNN baseline on a writer
not in training, a confusion matrix, a t-SNE plot, the digit-4 force and moment profiles per writer, and touch
paths recovered from joint torques.
``--scale small`` (default) runs in minutes; ``--scale paper`` uses the paper's sizes and 500 epochs.

``--dataset TRAIN [--test NAME=DATASET ...]`` runs the experiments that need no simulation on given
datasets instead (imported .mat recordings, see ``digitact import-mat``): Table 2's five networks trained on
TRAIN's standard digits, scored offline and on each test set (500 epochs unless ``--epochs``).
"""

import argparse
import time

import numpy as np

from digitact.commands.common import CommandError, add_workers_argument, check_workers
from digitact.commands.train import load_dataset
from digitact.learning.evaluation.dataset_report import evaluate_datasets, write_dataset_report
from digitact.learning.evaluation.experiments import SCALES, run_experiments
from digitact.learning.evaluation.report import write_report

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``evaluate`` subcommand."""
    parser = subparsers.add_parser("evaluate", help="the paper's experiments as a report", description=__doc__)
    parser.add_argument("--scale", choices=sorted(SCALES), default="small")
    parser.add_argument("--epochs", type=int, help="override the scale's epochs")
    parser.add_argument("--seed", type=int, default=0)
    add_workers_argument(parser)
    parser.add_argument("--dataset", metavar="TRAIN", help="train on this dataset instead of simulating")
    parser.add_argument(
        "--test", action="append", default=[], metavar="NAME=DATASET", help="a test set for --dataset (repeatable)"
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="report folder")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command."""
    if args.epochs is not None and args.epochs < 1:
        raise CommandError(f"--epochs must be at least 1, got {args.epochs}")
    if args.dataset is not None:
        return run_on_datasets(args)
    if args.test:
        raise CommandError("--test needs --dataset")
    check_workers(args.workers)
    scale = SCALES[args.scale]
    if args.epochs is not None:
        scale = type(scale)(**{**scale.__dict__, "epochs": args.epochs})
    started = time.perf_counter()
    results = run_experiments(
        args.output,
        scale,
        seed=args.seed,
        workers=args.workers,
        progress=lambda text: print(f"[{time.perf_counter() - started:6.0f} s] {text}"),
    )
    path = write_report(results, args.output)
    print(f"wrote {path} ({time.perf_counter() - started:.0f} s)")
    return 0


def run_on_datasets(args: argparse.Namespace) -> int:
    """``evaluate --dataset``: Table 2's networks on given datasets."""
    sources = {"train": args.dataset}
    for item in args.test:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise CommandError(f"--test expects NAME=DATASET, got {item!r}")
        if name in sources:
            raise CommandError(f"--test: the name {name!r} is given twice")
        sources[name] = path
    data = {}
    for name, path in sources.items():
        X, y, channels, arrays = load_dataset(path)
        data[name] = {**arrays, "X": X, "digit": y, "channels": np.array(channels)}
    started = time.perf_counter()
    try:
        results = evaluate_datasets(
            data.pop("train"),
            data,
            epochs=args.epochs or 500,
            seed=args.seed,
            progress=lambda text: print(f"[{time.perf_counter() - started:6.0f} s] {text}"),
        )
    except ValueError as error:
        raise CommandError(str(error)) from error
    path = write_dataset_report(results, args.output, sources=sources)
    print(f"wrote {path} ({time.perf_counter() - started:.0f} s)")
    return 0
