"""A ROS 2 node that streams lbr_fri_ros2_stack's /lbr/state to a DigiTact server and logs its digits.

    python examples/ros2_lbr_node.py --address 127.0.0.1:50051 --robot-id iiwa-1

Needs a sourced ROS 2 install with lbr_fri_idl (lbr_fri_ros2_stack) beside the digitact package.
"""

import argparse
import queue
import threading

import grpc
import numpy as np
import rclpy
from lbr_fri_idl.msg import LBRState

from digitact.clients.client import DigiTactClient, RobotSampleBatch

BLOCK = 10  # samples per message: 10 ms at FRI's 1 ms send period


def main(argv: list[str] | None = None) -> None:
    """Subscribes to /lbr/state, streams it in blocks, logs every digit and touch event."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", default="127.0.0.1:50051")
    parser.add_argument("--robot-id", default="iiwa-1")
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("digitact_bridge")
    samples: queue.Queue = queue.Queue()

    def on_state(msg) -> None:  # LBRState carries no velocity: the service takes it from q
        t = msg.time_stamp_sec + 1e-9 * msg.time_stamp_nano_sec
        # The commanded position goes along: when it changes, the service knows a motion runs before
        # the arm shows it (no false contact at a motion's start).
        q, q_commanded = np.array(msg.measured_joint_position), np.array(msg.commanded_joint_position)
        samples.put((t, q, np.array(msg.measured_torque), q_commanded))

    def blocks():
        block = []
        while rclpy.ok() or not samples.empty():
            try:
                block.append(samples.get(timeout=0.1))
            except queue.Empty:
                continue
            if len(block) == BLOCK:
                t, q, tau, q_commanded = (np.array(column) for column in zip(*block, strict=True))
                yield RobotSampleBatch(t, q, tau_measured=tau, q_commanded=q_commanded)
                block = []

    def log_events(client: DigiTactClient) -> None:
        try:
            for event in client.events([args.robot_id], ["digit", "touch"]):
                node.get_logger().info(f"{event.kind}: {event.payload}")
        except grpc.RpcError as error:  # the server went away or the client closed
            node.get_logger().warning(f"events: {error.code().name}")

    node.create_subscription(LBRState, "/lbr/state", on_state, 1000)
    threading.Thread(target=rclpy.spin, args=(node,), daemon=True).start()
    with DigiTactClient(args.address) as client:
        threading.Thread(target=log_events, args=(client,), daemon=True).start()
        for _ in client.stream_robot_state(args.robot_id, blocks(), reply="none"):
            pass


if __name__ == "__main__":
    main()
