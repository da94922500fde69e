"""How often a contact's settled place (CONTACT_PLACE) is right, against the simulator's truth.

    python tools/contact_place_accuracy.py                      # 12 full-physics sessions, the default settling time
    python tools/contact_place_accuracy.py --settle 0.03 --settle 0.1 --sessions 4

Each session draws three random digits on the pad (their place is the pad) and taps three different
random arm links (their place is the link), at the home pose and random ones, through the simulator's
realistic sensors; the recognizer runs with ``report_contacts`` and every ``contact_place`` event is
matched to the simulated touch it falls in (learning/evaluation/contact_places.py).
"""

import argparse
import statistics
import sys

from digitact.learning.evaluation.contact_places import place_sessions, settled_places
from digitact.service.recognition.recognizer import RecognizerConfig


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sessions", type=int, default=12, help="simulated sessions (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    parser.add_argument("--poses", type=int, default=3, help="home + random poses, round-robin (default %(default)s)")
    parser.add_argument("--physics", choices=("full", "fast"), default="full", help="(default %(default)s)")
    parser.add_argument(
        "--settle",
        type=float,
        action="append",
        metavar="S",
        help=f"place_settle_s to try [s] (repeatable; default {RecognizerConfig().place_settle_s:g})",
    )
    args = parser.parse_args()
    sessions = place_sessions(args.sessions, seed=args.seed, poses=args.poses, physics=args.physics)
    print(
        f"{args.sessions} sessions ({args.physics} physics, {args.poses} poses, seed {args.seed}): "
        f"{sum(s.kinds.count('stroke') for s in sessions)} pad strokes, "
        f"{sum(s.kinds.count('tap') for s in sessions)} arm taps"
    )
    print(
        f"{'settle s':>8} {'median latency ms':>17} {'strokes right':>14} {'taps right':>11} {'all right':>9} spurious"
    )
    for settle_s in args.settle or [RecognizerConfig().place_settle_s]:
        tally = settled_places(sessions, settle_s=settle_s)
        strokes = f"{tally.right['stroke']}/{tally.settled['stroke']}"
        taps = f"{tally.right['tap']}/{tally.settled['tap']}"
        latency = 1e3 * statistics.median(tally.latency_s) if tally.latency_s else float("nan")
        print(f"{settle_s:8.3f} {latency:17.0f} {strokes:>14} {taps:>11} {tally.accuracy():9.1%} {tally.spurious:8d}")
        for kind, truth, settled in tally.wrong:
            print(f"{'':8} wrong: a {kind} on {truth} settled as {settled}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
