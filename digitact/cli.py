"""The ``digitact`` command line: one subcommand per tool, each in digitact.commands."""

import argparse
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

__all__ = ["main"]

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
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one subcommand; returns the process exit code (2 for bad input, with one error line)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except CommandError as error:
        print(f"digitact {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"digitact {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
