"""``digitact sim-robot``: a simulated iiwa with touchpad, streaming a scenario to a DigiTact server.

The scenario (YAML; the shipped ones are in clients/scenarios/) says what the scripted user does:
draw digits, tap or push the arm, wait for the arm to move. The robot also
executes motion commands task clients send through the server. Real time by
default; --fast runs the simulation as fast as it goes.
"""

import argparse

import grpc

from digitact.clients.scenarios import builtin_scenarios, resolve_scenario
from digitact.clients.sim_robot import SimRobot
from digitact.clients.simulation.scenario_files import ScenarioError, load_scenario
from digitact.commands.common import CommandError
from digitact.commands.connection import add_connection_options, connect

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``sim-robot`` subcommand."""
    parser = subparsers.add_parser("sim-robot", help="stream a simulated robot to a server", description=__doc__)
    parser.add_argument(
        "--scenario", required=True, metavar="FILE", help=f"scenario (YAML), or one of {', '.join(builtin_scenarios())}"
    )
    add_connection_options(parser)
    parser.add_argument("--robot-id", help="overrides the scenario's robot_id")
    parser.add_argument("--fast", action="store_true", help="as fast as possible instead of real time")
    parser.add_argument("--batch", type=int, default=10, help="samples per message (default %(default)s)")
    parser.add_argument("--noise", type=float, default=0.02, metavar="NM", help="torque noise σ [N·m]")
    parser.add_argument("--meshcat", action="store_true", help="show the robot in Meshcat")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(resolve_scenario(args.scenario))
    except ScenarioError as error:
        raise CommandError(str(error)) from error
    if args.batch < 1:
        raise CommandError("--batch: must be at least 1")
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"meshcat: {meshcat.web_url()}")
    with connect(args) as client:
        robot = SimRobot(
            scenario,
            client,
            robot_id=args.robot_id,
            realtime=not args.fast,
            batch=args.batch,
            noise_nm=args.noise,
            meshcat=meshcat,
        )
        try:
            result = robot.run()
        except grpc.RpcError as error:
            raise CommandError(f"{args.server}: {error.code().name}: {error.details()}") from error
    drawn = "".join(map(str, result.digits_drawn)) or "none"
    print(
        f"sim-robot {robot.robot_id}: {result.steps_done} step(s), digits drawn [{drawn}], "
        f"{result.samples} samples, {result.sim_time_s:.1f} s simulated in {result.wall_s:.1f} s"
    )
    if result.failure:
        raise CommandError(f"scenario stopped: {result.failure}")
    return 0
