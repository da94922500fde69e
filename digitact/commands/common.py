"""What the subcommands share: the error they raise for bad input, and loading configs."""

import argparse
import os
from pathlib import Path

from digitact.service.config_files import ConfigFileError
from digitact.service.models import RobotModel, RobotModelConfig

__all__ = ["CommandError", "add_workers_argument", "check_workers", "load_robot_model"]


class CommandError(Exception):
    """Bad input to a command: printed as one line, exit code 2, no traceback."""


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
