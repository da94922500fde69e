"""The README's ROS 2 node (examples/ros2_lbr_node.py) streams /lbr/state to a server and logs its digits.

No ROS install here: rclpy and lbr_fri_idl are stood in for by a node that delivers a simulated
session's LBRState messages (q, measured torque, stamps; no velocity, as lbr-stack publishes) to the
example's own callback, so what runs is the example's code from callback to logged event.
"""

import importlib.util
import re
import sys
import threading
import time
import types
from pathlib import Path

import numpy as np
import pytest
from service_helpers import running_server

from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.core.core import DigiTactCore
from digitact.service.models import RobotModel

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ros2_lbr_node.py"
T0_NS = 1_797_240_600 * 10**9


class FakeRos:
    """rclpy as far as the example uses it: one node, one subscription, spin delivers the messages."""

    def __init__(self, messages: list) -> None:
        self.messages = messages
        self.delivered = threading.Event()
        self.logged: list[str] = []
        self.callback = None

    def module(self) -> types.ModuleType:
        rclpy = types.ModuleType("rclpy")
        rclpy.init = lambda: None
        rclpy.ok = lambda: not self.delivered.is_set()
        rclpy.create_node = lambda name: self
        rclpy.spin = self.spin
        return rclpy

    # the node
    def create_subscription(self, msg_type, topic: str, callback, depth: int) -> None:
        assert topic == "/lbr/state" and msg_type.__name__ == "LBRState"
        self.callback = callback

    def get_logger(self):
        return types.SimpleNamespace(info=self.logged.append, warning=self.logged.append)

    def spin(self, node) -> None:
        time.sleep(0.5)  # the robot starts publishing once the node is up
        for msg in self.messages:
            self.callback(msg)
        self.delivered.set()


def lbr_states(log) -> list:
    stamps = T0_NS + np.round(log.t * 1e9).astype(np.int64)
    return [
        types.SimpleNamespace(
            time_stamp_sec=int(ns // 10**9),
            time_stamp_nano_sec=int(ns % 10**9),
            measured_joint_position=tuple(q),
            commanded_joint_position=tuple(log.q[0]),  # the arm is held where it started
            measured_torque=tuple(tau),
        )
        for ns, q, tau in zip(stamps, log.q, log.tau_measured, strict=True)
    ]


@pytest.fixture()
def server():
    with running_server(DigiTactCore(robot_model=RobotModel())) as server:
        yield server


def test_the_ros2_example_streams_lbr_state_and_logs_the_digits(server, monkeypatch):
    log, _ = fast_session_log(home_pose(RobotModel()), [3, 1, 4], seed=5, arm_touches=(("tap", 4),))
    ros = FakeRos(lbr_states(log))
    monkeypatch.setitem(sys.modules, "rclpy", ros.module())
    idl = types.ModuleType("lbr_fri_idl.msg")
    idl.LBRState = type("LBRState", (), {})
    monkeypatch.setitem(sys.modules, "lbr_fri_idl", types.ModuleType("lbr_fri_idl"))
    monkeypatch.setitem(sys.modules, "lbr_fri_idl.msg", idl)
    spec = importlib.util.spec_from_file_location("ros2_lbr_node", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)

    example.main(["--address", server.target, "--robot-id", "ros-iiwa"])
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and sum(line.startswith("digit:") for line in ros.logged) < 3:
        time.sleep(0.05)
    digits = [int(m) for line in ros.logged for m in re.findall(r"^digit: DigitEvent\(.*?\bdigit=(\d)", line)]
    assert digits == [3, 1, 4]
    assert any(line.startswith("touch:") and "arm_tap" in line for line in ros.logged)
