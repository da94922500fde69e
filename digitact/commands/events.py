"""``digitact events``: prints a server's events as JSON lines (digits, numbers, touches, commands, robots)."""

import argparse
import json
import sys
import threading
from dataclasses import asdict

import grpc

from digitact.commands.connection import add_connection_options, connect
from digitact.commands.errors import CommandError
from digitact_client.events import EVENT_KINDS

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``events`` subcommand."""
    parser = subparsers.add_parser("events", help="print a server's events", description=__doc__)
    add_connection_options(parser)
    parser.add_argument("--robot-id", action="append", default=[], help="only this robot (repeatable)")
    parser.add_argument("--kind", action="append", default=[], choices=EVENT_KINDS, help="only this kind (repeatable)")
    parser.add_argument("--max-events", type=int, metavar="N", help="stop after N events")
    parser.add_argument("--timeout", type=float, metavar="S", help="stop after S seconds (exit code 1 if short)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    stop = threading.Event()
    timer = threading.Timer(args.timeout, stop.set) if args.timeout else None
    if timer:
        timer.daemon = True
        timer.start()
    count = 0
    with connect(args) as client:
        try:
            for received in client.events(args.robot_id, args.kind, stop=stop):
                event = received.event
                line = {
                    "robot_id": event.robot_id,
                    "sequence": event.sequence,
                    "kind": event.kind,
                    "dropped_before": received.dropped_before,
                    # as_dict where a payload has one: a touch's place by name, not only its link number
                    **(event.payload.as_dict() if hasattr(event.payload, "as_dict") else asdict(event.payload)),
                }
                print(json.dumps(line), flush=True)
                count += 1
                if args.max_events and count >= args.max_events:
                    break
        except grpc.RpcError as error:
            raise CommandError(f"{args.server}: {error.code().name}: {error.details()}") from error
    if args.max_events and count < args.max_events:
        print(f"digitact events: {count} of {args.max_events} event(s) before the timeout", file=sys.stderr)
        return 1
    return 0
