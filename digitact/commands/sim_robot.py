"""``digitact sim-robot``: a simulated iiwa with touchpad, streaming a scenario to a DigiTact server.

The scenario (YAML; the shipped ones are in clients/scenarios/) says what the scripted user does:
draw digits, tap or push the arm, wait for the arm to move. The robot also
executes motion commands task clients send through the server. Real time by
default; --fast runs the simulation as fast as it goes.

With --lcm URL it talks Drake's iiwa driver wire instead of the server's: it
publishes IIWA_STATUS (lcmt_iiwa_status) every 5 ms and follows the joint
positions of IIWA_COMMAND, as a real iiwa behind drake-iiwa-driver; run
``digitact lcm-bridge`` on the same URL to connect it to a server.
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
    parser.add_argument("--lcm", metavar="URL", help="on LCM (IIWA_STATUS/IIWA_COMMAND) instead of the server")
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
    if args.lcm:
        return _run_on_lcm(args, scenario, meshcat)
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


def _run_on_lcm(args: argparse.Namespace, scenario, meshcat) -> int:
    import lcm

    from digitact.clients.lcm_wire import LcmPump
    from digitact.clients.sim_robot_lcm import LcmSimRobot

    try:
        lc = lcm.LCM(args.lcm)
    except (OSError, RuntimeError, ValueError) as error:
        raise CommandError(f"--lcm: {args.lcm}: cannot open it ({error})") from error
    robot = LcmSimRobot(scenario, lc, realtime=not args.fast, noise_nm=args.noise, meshcat=meshcat)
    print(f"sim-robot: IIWA_STATUS every 5 ms on {args.lcm}, following IIWA_COMMAND")
    pump = LcmPump(lc).start()
    try:
        result = robot.run()
    finally:
        pump.stop()
    drawn = "".join(map(str, result.digits_drawn)) or "none"
    print(
        f"sim-robot: {result.steps_done} step(s), digits drawn [{drawn}], {robot.statuses_published} statuses, "
        f"{robot.follower.commands} commands followed, {result.sim_time_s:.1f} s simulated in {result.wall_s:.1f} s"
    )
    if result.failure:
        raise CommandError(f"scenario stopped: {result.failure}")
    return 0
