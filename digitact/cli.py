"""The ``digitact`` command line: one subcommand per tool, each in digitact.commands."""

import argparse
import logging
import sys
from collections.abc import Sequence

from digitact import __version__
from digitact.commands import (
    check_signals,
    demo,
    estimate,
    evaluate,
    events,
    fruit_demo,
    health,
    import_mat,
    lcm_bridge,
    recognize,
    replay,
    serve,
    sim_robot,
    simulate,
    stroke_demo,
    train,
)
from digitact.commands.common import CommandError
from digitact.service.api.log_format import logging_configured

__all__ = ["main"]

log = logging.getLogger("digitact.cli")

COMMANDS = (
    demo,
    serve,
    health,
    events,
    sim_robot,
    lcm_bridge,
    fruit_demo,
    replay,
    stroke_demo,
    estimate,
    check_signals,
    simulate,
    import_mat,
    train,
    recognize,
    evaluate,
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="digitact",
        description="Digits drawn on a cobot's touchpad, read through its own joint torque sensing.",
    )
    parser.add_argument("--version", action="version", version=f"digitact {__version__}")
    parser.add_argument(
        "--log-format",
        dest="cli_log_format",
        choices=("text", "json"),
        default="text",
        help="warnings and errors on stderr as text or as one JSON object per line (default: %(default)s)",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(subparsers)
    return parser


def _os_error_text(error: OSError) -> str:
    """An OSError as ``<file>: <reason>`` (the file once), e.g. an output that cannot be written."""
    names = [str(name) for name in (error.filename, error.filename2) if name is not None]
    reason = error.strerror or str(error)
    return f"{' -> '.join(names)}: {reason}" if names else reason


def _report(args: argparse.Namespace, json_lines: bool, text: str) -> None:
    """One line on stderr: the error as text, or as a JSON log record in JSON mode."""
    line = f"digitact {args.command}: {text}"
    if json_lines:
        log.error(line, extra={"command": args.command})
    else:
        print(line, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one subcommand; returns the process exit code (2 for bad input, with one error line)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    json_lines = "json" in (args.cli_log_format, getattr(args, "log_format", None))
    if not json_lines:
        return _run(args, json_lines)  # logging as each command sets it up (or Python's default)
    # Warnings and worse only: the commands' own progress is their printed output (serve sets its own).
    with logging_configured(json_lines=True, level="warning"):
        return _run(args, json_lines)


def _run(args: argparse.Namespace, json_lines: bool) -> int:
    """The command's exit code; bad input reported as one line (``_report``)."""
    try:
        return int(args.run(args) or 0)
    except CommandError as error:
        _report(args, json_lines, f"error: {error}")
        return 2
    except OSError as error:  # a file the command writes or reads that the checks before did not foresee
        _report(args, json_lines, f"error: {_os_error_text(error)}")
        return 2
    except KeyboardInterrupt:
        _report(args, json_lines, "interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
