"""``digitact recognize``: digits, numbers and touch events in a robot log, as JSON.

Runs the same online chain as the service (estimate → baseline → segment →
classify at lift-off) over a robot recording (.npz, LCM log or ROS bag) and writes
``{"digits": [...], "numbers": [...], "touches": [...]}`` with times in seconds on the log's clock
(an LCM log's or bag's: from its first sample).
"""

import argparse
import json

from digitact.commands.common import (
    CommandError,
    add_recording_arguments,
    check_output_file,
    check_physical_ranges,
    load_recording_argument,
    load_robot_model,
)
from digitact.service.atomic_files import write_atomically
from digitact.service.core.motion_hint import HintedLog
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.model import DigitModel, ModelFileError
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig, recognize_log

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Adds the ``recognize`` subcommand."""
    parser = subparsers.add_parser("recognize", help="digits and touches in a robot log", description=__doc__)
    add_recording_arguments(parser)
    parser.add_argument("--model", metavar="DIR", help="digit model folder (default: the shipped model)")
    parser.add_argument("--robot-config", metavar="FILE", help="robot model config (YAML)")
    parser.add_argument("--fixed-window", type=float, metavar="S", help="the paper's fixed-window mode [s]")
    parser.add_argument("-o", "--output", required=True, metavar="EVENTS.json")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Runs the command; raises CommandError for bad input."""
    check_output_file("-o", args.output)
    log = load_recording_argument(args)
    try:
        digit_model = DigitModel.load(args.model) if args.model else load_default_model()
    except ModelFileError as error:
        raise CommandError(f"--model: {error}") from error
    model = load_robot_model(args.robot_config)
    check_physical_ranges(args, log, model)
    recognizer = DigitRecognizer(model, digit_model, RecognizerConfig(fixed_window_s=args.fixed_window))
    # A log's commanded positions tell the estimator when a commanded motion runs, as a stream's do.
    events = recognize_log(recognizer, HintedLog(log, recognizer.set_motion_hint))
    text = json.dumps(events, indent=2)
    out = write_atomically(args.output, lambda handle: handle.write(text.encode()))
    digits = "".join(str(d["digit"]) if not d["rejected"] else "?" for d in events["digits"])
    print(
        f"{len(events['digits'])} digit(s) [{digits}], {len(events['numbers'])} number(s), "
        f"{len(events['touches'])} touch event(s); wrote {out}"
    )
    return 0
