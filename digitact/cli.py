"""The ``digitact`` command line: one subcommand per tool, each in digitact.commands."""

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from types import ModuleType

from digitact import __version__
from digitact.commands.errors import CommandError
from digitact.service.api.log_format import logging_configured

__all__ = ["main"]

log = logging.getLogger("digitact.cli")

# Each subcommand's module (in digitact.commands), in the order --help lists them. A command's
# module is imported only when it runs (all of them for the overall --help): the client commands
# (events, health) then start without importing Drake or PyTorch.
COMMANDS = (
    "demo",
    "serve",
    "health",
    "events",
    "sim-robot",
    "lcm-bridge",
    "fruit-demo",
    "replay",
    "stroke-demo",
    "estimate",
    "check-signals",
    "simulate",
    "import-mat",
    "train",
    "recognize",
    "evaluate",
)
# Options of the top-level parser that take a value (to find the command's name after them).
_VALUE_OPTIONS = ("--log-format",)


def _command_module(name: str) -> ModuleType:
    return importlib.import_module(f"digitact.commands.{name.replace('-', '_')}")


def _requested_command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names, or None (no command, an unknown one, or a top-level option such
    as --help or --version that needs every command registered)."""
    args = iter(argv)
    for arg in args:
        if arg in _VALUE_OPTIONS:
            next(args, None)
        elif arg.startswith("-"):
            if arg.split("=", 1)[0] not in _VALUE_OPTIONS:
                return None
        else:
            return arg if arg in COMMANDS else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered (or just ``only``, which imports only it)."""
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
    for name in (only,) if only else COMMANDS:
        _command_module(name).register(subparsers)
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
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_requested_command(argv))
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
