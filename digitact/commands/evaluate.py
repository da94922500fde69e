"""``digitact evaluate``: the paper's experiments (Tables 1–2) on simulated writers, as a markdown report.

Simulates the training and test sets (cached in OUT/data), trains the paper's networks, and writes
OUT/report.md with the two tables, extra rotation angles, the Bi-LSTM beside a 1-D CNN baseline on a writer
not in training, a confusion matrix, a t-SNE plot, the digit-4 force and moment profiles per writer, and touch
paths recovered from joint torques.
``--scale small`` (default) runs in minutes; ``--scale paper`` uses the paper's sizes and 500 epochs.
"""

import argparse
import time

from digitact.commands.common import CommandError
from digitact.evaluation.experiments import SCALES, run_experiments
from digitact.evaluation.report import write_report

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``evaluate`` subcommand."""
    parser = subparsers.add_parser("evaluate", help="the paper's experiments as a report", description=__doc__)
    parser.add_argument("--scale", choices=sorted(SCALES), default="small")
    parser.add_argument("--epochs", type=int, help="override the scale's epochs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="report folder")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command."""
    scale = SCALES[args.scale]
    if args.epochs is not None:
        if args.epochs < 1:
            raise CommandError(f"--epochs must be at least 1, got {args.epochs}")
        scale = type(scale)(**{**scale.__dict__, "epochs": args.epochs})
    started = time.perf_counter()
    results = run_experiments(
        args.output,
        scale,
        seed=args.seed,
        progress=lambda text: print(f"[{time.perf_counter() - started:6.0f} s] {text}"),
    )
    path = write_report(results, args.output)
    print(f"wrote {path} ({time.perf_counter() - started:.0f} s)")
    return 0
