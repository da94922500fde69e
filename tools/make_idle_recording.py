"""A simulated idle recording (the arm holding the home pose, nothing touching it) as a robot would stream it,
for trying ``digitact check-signals`` without a robot:

    python tools/make_idle_recording.py --stream noisy_v --rate 500 -o out/idle.npz
    digitact check-signals out/idle.npz
"""

import argparse

from digitact.clients.simulation.arm import hold_trajectory, simulate_arm
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig, SensorModel, stream_sensor
from digitact.service.logs import save_npz_atomic
from digitact.service.models import RobotModel

LOG_KEYS = ("t", "q", "v", "tau_measured")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stream", choices=STREAM_KINDS, default="noisy_v", help="kind of joint stream")
    parser.add_argument("--rate", type=float, default=500.0, help="sample rate [Hz]")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("-o", "--output", required=True, metavar="IDLE.npz")
    args = parser.parse_args()
    clean = simulate_arm(args.seconds, desired=hold_trajectory(home_pose(RobotModel())))
    streamed = SensorModel(stream_sensor(SensorConfig(), args.stream, args.rate), seed=args.seed).apply(clean)
    path = save_npz_atomic(args.output, {key: streamed[key] for key in LOG_KEYS if key in streamed})
    print(f"wrote {path}: {args.seconds:g} s idle, {args.stream} stream at {args.rate:g} Hz")


if __name__ == "__main__":
    main()
