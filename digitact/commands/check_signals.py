"""``digitact check-signals``: is a robot's stream good enough? Run it on a first idle log (~10 s, arm
still, nothing touching it) before anything else.

Prints the stream's timing, each joint's noise, the idle external-torque offset and drift, what the
estimator will do with the stream, the noise floor that results, and one warning per problem saying
what to change. Exit code 0 when the stream is good enough (τ_measured's sign right, a press seen
from 0.8 N, a rate within 100..1000 Hz, the arm still), 1 when not, 2 for a bad or unreadable log.
"""

import argparse
import json
from dataclasses import asdict

from digitact.commands.common import (
    CommandError,
    add_recording_arguments,
    check_physical_ranges,
    load_recording_argument,
    load_robot_model,
)
from digitact.service.estimation.signal_check import SignalReport, check_signals

__all__ = ["format_report", "register", "run"]


def register(subparsers) -> None:
    """Adds the ``check-signals`` subcommand."""
    parser = subparsers.add_parser(
        "check-signals",
        help="check a first idle robot log: noise, offsets, what the estimator makes of it",
        description=__doc__,
    )
    add_recording_arguments(parser, help_text="an idle recording (about 10 s, the arm still, nothing touching)")
    parser.add_argument("--robot-config", metavar="FILE", help="robot model config (YAML); default: iiwa14 + pad")
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command: 0 good enough, 1 not; raises CommandError for bad input."""
    log = load_recording_argument(args)
    model = load_robot_model(args.robot_config)
    check_physical_ranges(args, log, model)
    try:
        report = check_signals(model, log)
    except ValueError as error:  # too short to check
        raise CommandError(f"{args.log}: {error}") from error
    if args.json:
        print(json.dumps(asdict(report)))
    else:
        print(format_report(report))
    return 0 if report.ok else 1


def estimator_summary(report: SignalReport) -> str:
    """What the estimator settled on, and why, in one line."""
    dynamic = (
        f"the dynamic part comes from q through a {report.kinematic_bandwidth_hz:.0f} Hz filter "
        f"with {1e3 * report.lead_s:.0f} ms lead"
    )
    if report.method == "momentum":
        return (
            f"estimator: momentum (v is clean: the momentum observer makes {report.momentum_noise_nm:.3f} N·m "
            f"of its noise, within {report.momentum_budget_nm:g} N·m)"
        )
    if report.has_v and report.momentum_noise_nm is not None:
        why = f"v is too noisy for the momentum observer: its noise would be {report.momentum_noise_nm:.2f} N·m"
    else:
        why = "the stream has no v"
    return f"estimator: {report.method} ({why}; {dynamic})"


def _per_joint_table(report: SignalReport) -> list[str]:
    v_noise = report.v_noise_rad_s
    header = (
        f"{'joint':>5} {'q [µrad]':>9} {'v [rad/s]':>10} {'τ_meas [N·m]':>13} "
        f"{'offset [N·m]':>13} {'drift [N·m/min]':>16} {'τ_ext [N·m]':>12}"
    )
    lines = ["noise per joint (white-noise std), idle τ_ext offset and drift, estimated τ_ext noise:", header]
    for j in range(7):
        v = "-" if v_noise is None else f"{v_noise[j]:.1e}"
        lines.append(
            f"{j + 1:>5} {1e6 * report.q_noise_rad[j]:>9.2f} {v:>10} {report.tau_measured_noise_nm[j]:>13.3f} "
            f"{report.offset_nm[j]:>+13.3f} {report.drift_nm_per_min[j]:>+16.3f} {report.tau_ext_noise_nm[j]:>12.3f}"
        )
    return lines


def format_report(report: SignalReport) -> str:
    """The report as text, for a person."""
    present = ", ".join(
        f"{name} {'present' if there else 'absent'}"
        for name, there in (("v", report.has_v), ("tau_ext", report.has_tau_ext))
    )
    lines = [
        f"stream: {report.samples} samples, {report.duration_s:.2f} s, {report.rate_hz:.1f} Hz (median), "
        f"jitter {1e3 * report.jitter_s:.3f} ms, {report.dropped} dropped; {present}",
        *_per_joint_table(report),
        estimator_summary(report),
        f"noise floor: Fz {report.fz_noise_n:.3f} N per sample, {report.fz_detection_noise_n:.3f} N over the "
        f"segmenter's window; a 1 N press's touch point scatters ±{report.touch_scatter_mm[0]:.0f} mm (x) "
        f"±{report.touch_scatter_mm[1]:.0f} mm (y)",
        f"a press is seen from {report.detection_threshold_n:.2f} N (segmenter: max({report.k_sigma:g} × "
        f"{report.fz_detection_noise_n:.3f} N, floor {report.fz_floor_n:g} N))",
    ]
    if report.warnings:
        lines.append("warnings:")
        lines.extend(f"  - {warning}" for warning in report.warnings)
    lines.append("good enough" if report.ok else "not good enough: see the warnings")
    return "\n".join(lines)
