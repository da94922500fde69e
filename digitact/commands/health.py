"""``digitact health``: asks a server's gRPC health service; exit code 0 only when SERVING."""

import argparse

import grpc

from digitact.commands.connection import add_connection_options, connect

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``health`` subcommand."""
    parser = subparsers.add_parser("health", help="is a server SERVING?", description=__doc__)
    add_connection_options(parser)
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S", help="default: %(default)s s")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    with connect(args, timeout_s=args.timeout) as client:
        try:
            status = client.health()
        except grpc.RpcError as error:
            print(f"{args.server}: {error.code().name} ({error.details()})")
            return 1
    print(f"{args.server}: {status}")
    return 0 if status == "SERVING" else 1
