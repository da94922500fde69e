"""Subcommands of the ``digitact`` command line; each module has ``register(subparsers)``."""
