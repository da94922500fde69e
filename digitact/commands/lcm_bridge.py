"""``digitact lcm-bridge``: an iiwa behind Drake's LCM driver (drake-iiwa-driver) to a DigiTact server.

Subscribes to IIWA_STATUS (lcmt_iiwa_status), streams the samples to the
server in blocks, and answers every status with an IIWA_COMMAND
(lcmt_iiwa_command, joint positions) that carries out the server's motion
commands within the joint limits: velocity a share of the model's,
acceleration as given. It holds the measured position until told to move.
If the server goes away the arm brakes to rest and holds while the bridge
reconnects. Ctrl-C ends it (the driver then holds the last command).
"""

import argparse
import logging
import threading

import lcm
import numpy as np

from digitact.clients.lcm_bridge import LcmBridge
from digitact.clients.lcm_wire import COMMAND_CHANNEL, STATUS_CHANNEL, LcmPump
from digitact.clients.rate_limiter import DEFAULT_ACCELERATION_RAD_S2, DEFAULT_VELOCITY_SCALE, JointLimits
from digitact.commands.common import CommandError, load_robot_model
from digitact.commands.connection import add_connection_options, connect

__all__ = ["DEFAULT_LCM_URL", "register", "run"]

# drake-iiwa-driver's (and LCM's) default: multicast on the local host only.
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


def register(subparsers) -> None:
    """Adds the ``lcm-bridge`` subcommand."""
    parser = subparsers.add_parser("lcm-bridge", help="bridge an iiwa on LCM to a server", description=__doc__)
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, metavar="URL", help="default: %(default)s")
    parser.add_argument("--robot-id", required=True, help="the robot's id on the server")
    add_connection_options(parser)
    # --address is the same as --server (the name for it).
    parser.add_argument("--address", dest="server", default=argparse.SUPPRESS, metavar="HOST:PORT", help="= --server")
    parser.add_argument("--no-velocity", action="store_true", help="ignore joint_velocity_estimated (noisy)")
    parser.add_argument("--block", type=int, default=10, help="statuses per message (default %(default)s: 50 ms)")
    parser.add_argument("--status-channel", default=STATUS_CHANNEL, help="default: %(default)s")
    parser.add_argument("--command-channel", default=COMMAND_CHANNEL, help="default: %(default)s")
    parser.add_argument(
        "--velocity-scale",
        type=float,
        default=DEFAULT_VELOCITY_SCALE,
        help="share of the model's joint velocity limits commands may use (default %(default)s)",
    )
    parser.add_argument(
        "--max-acceleration",
        type=float,
        default=DEFAULT_ACCELERATION_RAD_S2,
        metavar="RAD_S2",
        help="joint acceleration limit [rad/s²] (default %(default)s)",
    )
    parser.add_argument("--robot-config", metavar="FILE", help="RobotModelConfig YAML (default: the shipped model)")
    parser.add_argument("--duration", type=float, metavar="S", help=argparse.SUPPRESS)  # tests: end after S seconds
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.block < 1:
        raise CommandError("--block: must be at least 1")
    if not args.max_acceleration > 0:
        raise CommandError(f"--max-acceleration: must be positive, got {args.max_acceleration}")
    model = load_robot_model(args.robot_config)
    try:
        limits = JointLimits.from_model(model, velocity_scale=args.velocity_scale, acceleration=args.max_acceleration)
    except ValueError as error:
        raise CommandError(f"--velocity-scale: {error}") from error
    try:
        lc = lcm.LCM(args.lcm_url)
    except (OSError, RuntimeError, ValueError) as error:
        raise CommandError(f"--lcm-url: {args.lcm_url}: cannot open it ({error})") from error
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("digitact.client").setLevel(logging.WARNING)
    print(
        f"lcm-bridge: robot {args.robot_id}: {args.status_channel} on {args.lcm_url} -> {args.server}; "
        f"{args.command_channel} at the status rate"
    )
    print(
        f"lcm-bridge: limits: velocity {np.array2string(limits.velocity, precision=2)} rad/s "
        f"({args.velocity_scale:g} of the model's), acceleration {args.max_acceleration:g} rad/s²"
        f"{'; velocity ignored' if args.no_velocity else ''}"
    )
    with connect(args) as client:
        bridge = LcmBridge(
            lc,
            client,
            args.robot_id,
            limits,
            position_lower=model.position_lower,
            position_upper=model.position_upper,
            no_velocity=args.no_velocity,
            block=args.block,
            status_channel=args.status_channel,
            command_channel=args.command_channel,
            lcm_url=args.lcm_url,
        )
        pump = LcmPump(lc).start()
        bridge.start()
        try:
            threading.Event().wait(args.duration)  # until Ctrl-C (or --duration)
        finally:
            pump.stop()
            bridge.close()
    stats = bridge.stats
    print(
        f"lcm-bridge: {stats.statuses} statuses, {stats.commands_published} commands published, "
        f"{stats.samples_sent} samples sent, {len(stats.commands)} motion command(s), "
        f"{stats.service_losses} service loss(es)"
    )
    return 0
