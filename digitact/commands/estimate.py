"""``digitact estimate``: external torques, pad wrench, touch point and contact link over a robot log."""

import argparse
import time

import numpy as np

from digitact.commands.common import (
    CommandError,
    add_recording_arguments,
    check_output_file,
    check_physical_ranges,
    load_recording_argument,
    load_robot_model,
)
from digitact.service.core.motion_hint import HintedLog
from digitact.service.estimation.estimator import (
    ESTIMATOR_MODES,
    ContactEstimator,
    EstimatorConfig,
    estimate_log,
)
from digitact.service.estimation.isolation import PAD_CONTACT
from digitact.service.estimation.observer import OBSERVER_METHODS, MomentumObserverConfig
from digitact.service.logs import save_npz_atomic

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``estimate`` subcommand."""
    parser = subparsers.add_parser("estimate", help="estimate the pad contact over a robot log", description=__doc__)
    add_recording_arguments(parser)
    parser.add_argument("-o", "--output", metavar="OUT.npz", required=True, help="where to write the estimate")
    parser.add_argument(
        "--mode",
        choices=ESTIMATOR_MODES,
        default="observer",
        help="observer: our momentum observer on tau_measured; passthrough: the log's own tau_ext",
    )
    parser.add_argument(
        "--observer",
        choices=OBSERVER_METHODS,
        default=MomentumObserverConfig.method,
        help="auto: the momentum observer if the log's v is clean, else split (q only); or either alone",
    )
    parser.add_argument(
        "--gain", type=float, default=MomentumObserverConfig.gain, help="the torque path's gain K [1/s]"
    )
    parser.add_argument("--robot-config", metavar="FILE", help="robot model config (YAML); default: iiwa14 + pad")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input."""
    if not args.gain > 0:
        raise CommandError(f"--gain must be positive, got {args.gain}")
    check_output_file("-o", args.output)
    log = load_recording_argument(args, require_tau_measured=args.mode == "observer")
    if args.mode == "passthrough" and log.tau_ext is None:
        raise CommandError(f"{args.log}: key 'tau_ext': missing, and --mode passthrough needs it")
    model = load_robot_model(args.robot_config)
    check_physical_ranges(args, log, model)
    estimator = ContactEstimator(
        model, EstimatorConfig(mode=args.mode, observer=MomentumObserverConfig(method=args.observer, gain=args.gain))
    )
    started = time.perf_counter()
    # A log's commanded positions tell the estimator when a commanded motion runs, as a stream's do.
    result = estimate_log(estimator, HintedLog(log, estimator.set_motion_hint))
    elapsed = time.perf_counter() - started
    save_npz_atomic(args.output, result)
    on_pad = result["contact_link"] == PAD_CONTACT
    rate = (log.num_samples - 1) / (log.t[-1] - log.t[0])
    observer = estimator.observer
    used = getattr(observer, "method_in_use", args.observer) if args.mode == "observer" else "passthrough"
    bandwidth = f", q filtered at {observer.kinematic_bandwidth_hz:.0f} Hz" if used == "split" else ""
    print(
        f"estimated {log.num_samples} samples ({rate:.0f} Hz, {log.t[-1] - log.t[0]:.2f} s) in {elapsed:.2f} s "
        f"({elapsed / log.num_samples * 1e6:.1f} us/sample), mode {args.mode}, estimator {used}{bandwidth}"
        f"{'' if log.v is not None else ', no v in the log'}"
        f"{', commanded motion from q_commanded' if log.q_commanded is not None else ''}"
    )
    if on_pad.any():
        force = np.linalg.norm(result["wrench"][on_pad, :3], axis=1)
        touched = result["t"][on_pad]
        print(
            f"pad contact in {int(on_pad.sum())} samples, t = {touched[0]:.3f}..{touched[-1]:.3f} s, "
            f"peak |F| {force.max():.2f} N"
        )
    else:
        print("no pad contact")
    arm = (result["contact_link"] >= 1) & (result["contact_link"] < PAD_CONTACT)
    if arm.any():
        links = sorted(set(result["contact_link"][arm].tolist()))
        print(f"arm contact in {int(arm.sum())} samples, on link(s) {', '.join(map(str, links))}")
    print(f"wrote {args.output}")
    return 0
