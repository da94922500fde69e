"""``digitact import-mat``: the published pHRI-DIGI-TACT .mat files as a dataset like ``digitact simulate``'s.

Reads MATLAB v5 and v7.3 (HDF5) files, finds the series and the digit
labels, resamples every series to 100 samples and writes a dataset file
(``X`` (n, 100, 13) or (n, 100, 6) for wrench-only files, ``digit``, ``variant`` per series:
in the Reversed and Rotated files, the recordings are told from the paper's copies of them).
When the layout cannot be understood, the error lists what the file contains.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from digitact.commands.common import CommandError
from digitact.learning.mat_import import MatImportError, import_mat
from digitact.service.logs import save_npz_atomic
from digitact.service.recognition.resampling import RESAMPLING

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``import-mat`` subcommand."""
    parser = subparsers.add_parser("import-mat", help="import a pHRI-DIGI-TACT .mat file", description=__doc__)
    parser.add_argument("mat", metavar="FILE.mat", help="one of the published .mat files")
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DATASET",
        help="output .npz file, or a folder (then DATASET/dataset.npz)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input."""
    try:
        data = import_mat(args.mat)
    except (MatImportError, ValueError) as error:
        raise CommandError(str(error)) from error
    out = Path(args.output)
    if out.suffix != ".npz":
        out = out / "dataset.npz"
    n = data.X.shape[0]
    metadata = {
        "source": str(args.mat),
        "series_variable": data.series_variable,
        "label_variable": data.label_variable,
        "cases": n,
        "variant": data.variant,
        "variants_found": data.copies_summary,
        "features": {"resampling": RESAMPLING},
    }
    save_npz_atomic(
        out,
        {
            "X": data.X,
            "digit": data.digit,
            "variant": data.case_variant,
            "reversed": data.case_variant == "reversed",
            "angle_deg": data.case_angle_deg,
            "user": np.full(n, "unknown"),
            "pose": np.full(n, "unknown"),
            "session": np.full(n, -1, dtype=np.int64),
            "channels": np.array(data.channels),
            "metadata": np.array(json.dumps(metadata)),
        },
    )
    counts = np.bincount(data.digit, minlength=10)
    print(
        f"{args.mat}: {n} series ({data.X.shape[2]} channels) from '{data.series_variable}', "
        f"labels from '{data.label_variable}', variant {data.variant}"
    )
    print("per digit: " + ", ".join(f"{d}: {c}" for d, c in enumerate(counts)))
    if data.copies_summary:
        names, sizes = np.unique(data.case_variant, return_counts=True)
        print(f"variants: {data.copies_summary}: " + ", ".join(f"{v} {c}" for v, c in zip(names, sizes, strict=True)))
    print(f"wrote {out}")
    return 0
