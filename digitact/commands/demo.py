"""``digitact demo``: the whole product on this machine, end to end, on the embedded defaults.

Starts the gRPC server (loopback, a free port), the simulated robot (Drake: the
iiwa, the touchpad and a fingertip, streaming at 1 kHz) playing the
fruit_delivery scenario's scripted user, and the fruit-delivery task client. The user draws 1, confirms with a
tap, touches the arm while it moves (it stops) and double taps (it goes on);
the transitions and the recognised digit are printed as they happen.

With --lcm the simulated robot talks Drake's iiwa driver wire (IIWA_STATUS
every 5 ms, IIWA_COMMAND back) and reaches the server through the LCM bridge,
as a real iiwa behind drake-iiwa-driver would (default URL memq://: in this
process only).
"""

import argparse
import threading
import time

from digitact.clients.client import DigiTactClient
from digitact.clients.lcm_robot import run_lcm_robot
from digitact.clients.scenarios import resolve_scenario
from digitact.clients.sim_robot import SimRobot
from digitact.clients.simulation.scenario_files import load_scenario
from digitact.clients.speech import Speaker
from digitact.clients.tasks.fruit_demo import FruitDemo
from digitact.commands.fruit_demo import add_task_options, task_config
from digitact.service.api.server import DigiTactServer
from digitact.service.core.config import ServerConfig

__all__ = ["EXPECTED_TRANSITIONS", "register", "run"]

# What the scripted user's session must take the task through.
EXPECTED_TRANSITIONS = (1, 3, 5, 6, 4)


def register(subparsers) -> None:
    """Adds the ``demo`` subcommand."""
    parser = subparsers.add_parser("demo", help="server + simulated robot + fruit-delivery task", description=__doc__)
    parser.add_argument("--scenario", default="fruit_delivery", help="the scripted user (default %(default)s)")
    parser.add_argument("--fast", action="store_true", help="simulate as fast as possible, not in real time")
    parser.add_argument("--meshcat", action="store_true", help="show the robot in Meshcat (real time)")
    parser.add_argument(
        "--lcm",
        nargs="?",
        const="memq://",
        metavar="URL",
        help="the robot on LCM through the bridge (URL default %(const)s)",
    )
    add_task_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the demo; exit code 0 when the task went through the expected transitions."""
    started = time.perf_counter()
    server = DigiTactServer(ServerConfig(port=0))
    server.start()
    print(f"server: SERVING on {server.target} (digit model: {server.servicer.core.model_source})")
    scenario = load_scenario(resolve_scenario(args.scenario))
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"meshcat: {meshcat.web_url()}")
    try:
        with DigiTactClient(server.target) as robot_client, DigiTactClient(server.target) as task_client:
            demo = FruitDemo(
                task_client, task_config(args, scenario.robot_id), speaker=Speaker(voice=not args.no_voice)
            )
            realtime = not args.fast or args.meshcat
            outcome = {}
            task_thread = threading.Thread(target=lambda: outcome.update(result=demo.run()), daemon=True)
            task_thread.start()
            # The task's subscription is live before the robot's first sample (the server says so at once;
            # one that does not costs the wait).
            demo.live.wait(5.0)
            if args.lcm:
                print(f"sim-robot: {scenario.robot_id} on LCM {args.lcm}, bridged, playing {args.scenario!r}")
                on_lcm = run_lcm_robot(scenario, robot_client, url=args.lcm, realtime=realtime, meshcat=meshcat)
                sim = on_lcm.sim
                print(
                    f"lcm: {on_lcm.statuses_published} IIWA_STATUS, {on_lcm.bridge.commands_published} IIWA_COMMAND, "
                    f"motion commands {' '.join(on_lcm.bridge.commands) or 'none'}"
                )
            else:
                print(f"sim-robot: {scenario.robot_id} streaming the {args.scenario!r} scenario")
                sim = SimRobot(scenario, robot_client, realtime=realtime, meshcat=meshcat).run()
            task_thread.join(timeout=10.0)
            demo.stop.set()
            task_thread.join(timeout=2.0)
    finally:
        server.stop(1.0)
    result = outcome.get("result")
    numbers = tuple(t.number for t in result.transitions) if result else ()
    digits = [f"{d.digit} ({d.confidence:.1%})" for d in result.digits] if result else []
    print(
        f"\nsim-robot: drew [{''.join(map(str, sim.digits_drawn))}], {sim.samples} samples, "
        f"{sim.sim_time_s:.1f} s simulated in {sim.wall_s:.1f} s"
    )
    delivered = ", ".join(result.finished_tasks) if result else ""
    print(f"recognised: {', '.join(digits) or 'nothing'}; delivered: {delivered or 'nothing'}")
    print(f"transitions: {' '.join(map(str, numbers))} (expected {' '.join(map(str, EXPECTED_TRANSITIONS))})")
    # The shipped scenario must take the task through the expected transitions; another one, through some.
    ok = numbers == EXPECTED_TRANSITIONS if args.scenario == "fruit_delivery" else bool(numbers)
    print(f"demo {'passed' if ok else 'FAILED'} in {time.perf_counter() - started:.1f} s")
    return 0 if ok else 1
