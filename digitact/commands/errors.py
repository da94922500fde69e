"""The error every subcommand raises for bad input (in a module of its own so that light commands,
such as ``digitact events``, need not import what the heavy ones share)."""

__all__ = ["CommandError"]


class CommandError(Exception):
    """Bad input to a command: printed as one line, exit code 2, no traceback."""
