"""``digitact replay``: streams a robot recording (.npz, LCM log or ROS bag) to a server, at its own pace or faster.

Subscribe with ``digitact events`` (or any client) to see the digits and touches it produces.
"""

import argparse

import grpc

from digitact.clients.replay import replay_log
from digitact.commands.common import CommandError, add_recording_arguments, load_recording_argument
from digitact.commands.connection import add_connection_options, connect

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``replay`` subcommand."""
    parser = subparsers.add_parser("replay", help="stream a robot log to a server", description=__doc__)
    add_recording_arguments(parser)
    add_connection_options(parser)
    parser.add_argument("--robot-id", default="replay", help="default: %(default)s")
    parser.add_argument("--speed", type=float, default=1.0, help="× real time; 0: as fast as possible (default 1)")
    parser.add_argument("--batch", type=int, default=10, help="samples per message (default %(default)s)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    log = load_recording_argument(args, require_tau_measured=False)
    if args.batch < 1:
        raise CommandError("--batch: must be at least 1")
    with connect(args) as client:
        try:
            result = replay_log(client, args.robot_id, log, batch=args.batch, speed=args.speed)
        except grpc.RpcError as error:
            raise CommandError(f"{args.server}: {error.code().name}: {error.details()}") from error
    duration = float(log.t[-1] - log.t[0])
    print(
        f"replayed {result.samples} samples ({duration:.1f} s of log) in {result.messages} messages "
        f"as {args.robot_id!r} in {result.wall_s:.1f} s"
    )
    return 0
