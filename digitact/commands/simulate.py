"""``digitact simulate``: simulated writers drawing digits on the pad; session logs and a segmented dataset.

Each writer draws every digit ``--per-digit`` times per variant, spread over
the poses, in sessions with idle gaps, taps on the arm and arm motion. The
full physics (default) is Drake with a fingertip in real contact; ``--physics
fast`` is the quasi-static path for bulk data. Writes DIR/sessions/*.npz
(robot logs with labels and ground truth) and DIR/dataset.npz
(``X`` (n, 100, 13): τ1..τ7, Fx, Fy, Fz, Mx, My, Mz after the online chain).
"""

import argparse
import json
import time

from tqdm import tqdm

from digitact.clients.simulation.model_error import ModelErrorConfig
from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig
from digitact.clients.simulation.writers import parse_variant
from digitact.commands.common import CommandError, add_workers_argument, check_workers
from digitact.learning.datasets import DatasetSpec, generate_dataset

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``simulate`` subcommand."""
    parser = subparsers.add_parser("simulate", help="simulate writers and build a dataset", description=__doc__)
    parser.add_argument("--users", type=int, default=3, help="number of simulated writers")
    parser.add_argument("--per-digit", type=int, default=10, help="repetitions of each digit per user and variant")
    parser.add_argument(
        "--variants",
        default="standard",
        help="comma-separated: standard, reversed, rot+90, rot-90, rot:θ (degrees), reversed+rot:θ",
    )
    parser.add_argument("--poses", default="home", help="home, or random:N poses around it (the paper's ranges)")
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random")
    parser.add_argument("--physics", choices=("full", "fast"), default="full", help="Drake contact or quasi-static")
    parser.add_argument(
        "--streams",
        default=",".join(STREAM_KINDS),
        help="kinds of joint stream the sessions take in turn: exact (q, v as simulated), noisy_v (encoder "
        "noise, a controller's noisy v: Drake's iiwa driver), no_v (encoder noise, no v: KUKA FRI)",
    )
    parser.add_argument(
        "--rates",
        default=",".join(f"{rate:g}" for rate in DatasetSpec().rates_hz),
        help="sensor sample rates drawn per session [Hz], each 100..1000",
    )
    parser.add_argument(
        "--no-model-error", action="store_true", help="simulate the exact model (no link/pad mass or COM error)"
    )
    parser.add_argument("--vendor-tau-ext", action="store_true", help="add the controller's own tau_ext channel")
    parser.add_argument("--meshcat", action="store_true", help="show it in Meshcat, in real time (full physics)")
    add_workers_argument(parser)
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    parser.set_defaults(run=run)


def _rate(text: str) -> float:
    try:
        rate = float(text)
    except ValueError:
        raise ValueError(f"--rates: {text.strip()!r} is not a number") from None
    if not 100.0 <= rate <= 1000.0:
        raise ValueError(f"--rates: each rate must be within 100..1000 Hz, got {rate:g}")
    return rate


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input."""
    try:
        variants = [parse_variant(text) for text in args.variants.split(",") if text.strip()]
        if not variants:
            raise ValueError("--variants: give at least one")
        check_workers(args.workers)
        streams = [kind.strip() for kind in args.streams.split(",") if kind.strip()]
        if not streams or any(kind not in STREAM_KINDS for kind in streams):
            raise ValueError(f"--streams: give some of {', '.join(STREAM_KINDS)}; got {args.streams!r}")
        rates = [_rate(text) for text in args.rates.split(",") if text.strip()]
        if not rates:
            raise ValueError("--rates: give at least one rate")
        spec = DatasetSpec(
            users=args.users,
            per_digit=args.per_digit,
            variants=variants,
            poses=args.poses,
            seed=args.seed,
            physics=args.physics,
            sensor=SensorConfig(vendor_tau_ext=args.vendor_tau_ext),
            streams=streams,
            rates_hz=rates,
            model_error=None if args.no_model_error else ModelErrorConfig(),
        )
    except ValueError as error:
        raise CommandError(str(error)) from error
    total = spec.users * spec.per_digit * 10 * len(variants)
    print(
        f"{spec.users} writers x 10 digits x {spec.per_digit} x {len(variants)} variant(s) "
        f"({', '.join(v.name for v in variants)}) = {total} digits, poses {spec.poses}, physics {spec.physics}"
    )
    meshcat = None
    if args.meshcat:
        if spec.physics != "full":
            raise CommandError("--meshcat shows the full physics; drop --physics fast")
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: open {meshcat.web_url()} in a browser (served locally, works offline)")
    started = time.perf_counter()
    with tqdm(total=total, unit="digit", dynamic_ncols=True) as bar:
        summary = generate_dataset(
            spec,
            args.output,
            progress=lambda done, _: bar.update(done - bar.n),
            meshcat=meshcat,
            workers=1 if meshcat is not None else args.workers,
        )
    elapsed = time.perf_counter() - started
    print(
        f"{summary['cases']} digits segmented of {summary['digits_drawn']} drawn "
        f"({summary['missed']} missed, {summary['spurious']} spurious), {summary['sessions']} sessions, "
        f"{elapsed:.1f} s ({summary['digits_drawn'] / elapsed:.1f} digits/s)"
    )
    print(
        f"hands on the arm: {summary['arm_touches_found']} of {summary['arm_touches']} found, "
        f"{summary['arm_touches_right_link']} on the right link; "
        f"{summary['digits_on_arm_or_motion']} digits during a hand on the arm or a motion"
    )
    print(f"wrote {args.output}/dataset.npz and {summary['sessions']} logs in {args.output}/sessions/")
    print(json.dumps({k: v for k, v in summary.items() if k != "spec"}))
    return 0
