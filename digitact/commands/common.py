"""What the subcommands share: the error they raise for bad input, loading configs and recordings."""

import argparse
import os
from pathlib import Path

from digitact.commands.errors import CommandError
from digitact.service.config_files import ConfigFileError
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.samples import PhysicalRanges, SampleBatch
from digitact.service.logs import RobotLog, RobotLogError
from digitact.service.models import RobotModel, RobotModelConfig
from digitact.service.recordings import DEFAULT_CHANNEL, DEFAULT_TOPIC, load_recording

__all__ = [
    "CommandError",
    "add_recording_arguments",
    "add_workers_argument",
    "check_output_file",
    "check_physical_ranges",
    "check_workers",
    "load_recording_argument",
    "load_robot_model",
]


def load_robot_model(config_path: str | None) -> RobotModel:
    """Our robot model, from a RobotModelConfig YAML file or the defaults."""
    if config_path is None:
        return RobotModel()
    path = Path(config_path)
    if not path.is_file():
        raise CommandError(f"--robot-config: {path}: no such file")
    try:
        config = RobotModelConfig.from_yaml(path)
    except ConfigFileError as error:
        raise CommandError(f"--robot-config: {error}") from error
    try:
        return RobotModel(config)
    except (RuntimeError, ValueError) as error:  # Drake's parser raises RuntimeError
        raise CommandError(f"--robot-config: {path}: {error}") from error


def check_output_file(option: str, path: str) -> Path:
    """``path`` as a file to write, checked before any work is done: CommandError naming ``option`` when
    it is a folder or its folder is a file (a missing folder is fine: it is made)."""
    out = Path(path)
    if out.is_dir():
        raise CommandError(f"{option}: {out} is a folder; name a file (in it, or elsewhere) to write")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise CommandError(f"{option}: {out}: {parent} is a file, not a folder")
            break
    return out


def add_workers_argument(parser: argparse.ArgumentParser) -> None:
    """``--workers N``: processes that simulate sessions side by side (default: one per core)."""
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="processes simulating sessions at once (default: one per core); the data does not depend on it",
    )


def check_workers(workers: int) -> int:
    """``workers`` if it is a usable process count, else CommandError naming --workers."""
    if workers < 1:
        raise CommandError(f"--workers must be at least 1, got {workers}")
    return workers


def add_recording_arguments(parser: argparse.ArgumentParser, *, help_text: str = "robot recording") -> None:
    """The positional ``RECORDING`` and how to read it: ``--channel``, ``--topic``, ``--no-velocity``."""
    parser.add_argument(
        "log",
        metavar="RECORDING",
        help=f"{help_text}: .npz (t, q, [v], tau_measured, [tau_ext]), LCM log or ROS bag (see --channel, --topic)",
    )
    parser.add_argument(
        "--channel", default=DEFAULT_CHANNEL, help="LCM log: the lcmt_iiwa_status channel (default %(default)s)"
    )
    parser.add_argument(
        "--topic", default=DEFAULT_TOPIC, help="ROS bag: the LBRState or JointState topic (default %(default)s)"
    )
    parser.add_argument("--no-velocity", action="store_true", help="ignore the recording's v (take it from q)")


def load_recording_argument(args: argparse.Namespace, *, require_tau_measured: bool = True) -> RobotLog:
    """The recording ``add_recording_arguments`` asked for; CommandError with one line if it is bad."""
    try:
        return load_recording(
            args.log,
            channel=args.channel,
            topic=args.topic,
            no_velocity=args.no_velocity,
            require_tau_measured=require_tau_measured,
        )
    except RobotLogError as error:
        # A file-level problem names the file already; a bad key does not.
        raise CommandError(str(error) if error.key is None else f"{args.log}: {error}") from error


def check_physical_ranges(args: argparse.Namespace, log: RobotLog, model: RobotModel) -> None:
    """CommandError naming the key, sample and joint of the first value in ``log`` that no real arm
    reports (the service's ranges, from ``model``): such values overflow the chain's arithmetic."""
    batch = SampleBatch(log.t, log.q, log.v, log.tau_measured, log.tau_ext, log.q_commanded)
    try:
        PhysicalRanges.from_model(model).check(batch, lambda key, i, j: f"key '{key}', sample {i}, joint {j + 1}")
    except InvalidArgumentError as error:
        raise CommandError(f"{args.log}: {error}") from error
