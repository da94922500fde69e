"""``digitact fruit-demo``: the fruit-delivery task client for a robot streaming to a server.

Draw 1 (apple), 2 (orange) or 3 (lemon) on the pad; the robot says the digit
and asks for a touch to confirm; then it fetches the fruit. Touching the arm
while it moves stops it; a double tap resumes. Transitions are printed as
they happen (numbered as in the paper's task state machine).
"""

import argparse

from digitact.clients.speech import Speaker
from digitact.clients.tasks.fruit_delivery import FruitDeliveryConfig
from digitact.clients.tasks.fruit_demo import FruitDemo
from digitact.commands.connection import add_connection_options, connect

__all__ = ["add_task_options", "register", "run", "task_config"]


def add_task_options(parser: argparse.ArgumentParser) -> None:
    """Options of the task itself (shared with ``digitact demo``)."""
    parser.add_argument("--confirm-window", type=float, default=8.0, metavar="S", help="wait for a confirming touch")
    parser.add_argument("--resume-window", type=float, default=10.0, metavar="S", help="wait for a double tap")
    parser.add_argument("--no-voice", action="store_true", help="print the robot's words, never speak them")


def task_config(args: argparse.Namespace, robot_id: str) -> FruitDeliveryConfig:
    """The task's configuration: the robot's delivery pose is our model's home pose."""
    from digitact.clients.simulation.scenarios import home_pose
    from digitact.service.models import RobotModel

    return FruitDeliveryConfig(
        robot_id=robot_id,
        home_q=tuple(map(float, home_pose(RobotModel()))),
        confirm_window_s=args.confirm_window,
        resume_window_s=args.resume_window,
    )


def register(subparsers) -> None:
    """Adds the ``fruit-demo`` subcommand."""
    parser = subparsers.add_parser("fruit-demo", help="the fruit-delivery task client", description=__doc__)
    add_connection_options(parser)
    parser.add_argument("--robot-id", default="sim-robot", help="default: %(default)s")
    parser.add_argument("--tasks", type=int, default=1, help="deliveries before it exits (default %(default)s)")
    parser.add_argument("--timeout", type=float, default=600.0, metavar="S", help="give up after S seconds")
    add_task_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    with connect(args) as client:
        demo = FruitDemo(client, task_config(args, args.robot_id), speaker=Speaker(voice=not args.no_voice))
        result = demo.run(tasks=args.tasks, timeout_s=args.timeout)
    print(f"fruit-demo: {result.ended_because}; delivered: {', '.join(result.finished_tasks) or 'nothing'}")
    return 0 if result.ended_because == "done" else 1
