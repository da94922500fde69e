"""The iiwa on Drake's LCM wire: the simulated arm, the bridge, the demo through it, the service going away.

In-process LCM only (memq://): never a multicast or network address.
"""

import logging
import threading
import time

import lcm
import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaStatusSender
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from service_helpers import free_port, running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.lcm_bridge import LcmBridge
from digitact.clients.lcm_robot import run_lcm_robot
from digitact.clients.lcm_wire import command_message, status_message
from digitact.clients.rate_limiter import JointLimits
from digitact.clients.scenarios import resolve_scenario
from digitact.clients.simulation.scenario_files import load_scenario
from digitact.clients.tasks.fruit_delivery import FruitDeliveryConfig
from digitact.clients.tasks.fruit_demo import FruitDemo
from digitact.service.api.server import DigiTactServer
from digitact.service.core.commands import Command
from digitact.service.core.config import ServerConfig

AWAY = np.array([0.7, 0.15, 0.0, 0.15, 0.0, -0.1, 0.0])


@pytest.fixture(scope="module")
def limits(model) -> JointLimits:
    return JointLimits.from_model(model)


def command_steps_within(q: np.ndarray, limits: JointLimits, dt: float = 0.005) -> tuple[float, float]:
    """The largest step velocity and acceleration over every command step, as shares of the limits."""
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    return float(np.max(np.abs(v) / limits.velocity)), float(np.max(np.abs(a) / limits.acceleration))


def test_the_simulators_status_is_byte_for_byte_what_iiwa_status_sender_publishes():
    q, v = np.linspace(-0.5, 0.5, 7), np.linspace(0.1, 0.7, 7)
    q_commanded, tau = q + 0.01, np.array([-1.5, 42.0, -3.25, -17.0, 0.5, 2.0, -0.125])
    builder = DiagramBuilder()
    sender = builder.AddSystem(IiwaStatusSender())
    bus = DrakeLcm("memq://")
    publisher = builder.AddSystem(
        LcmPublisherSystem.Make("IIWA_STATUS", lcmt_iiwa_status, bus, use_cpp_serializer=True)
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    inputs = {
        "position_commanded": q_commanded,
        "position_measured": q,
        "velocity_estimated": v,
        "torque_commanded": tau,
        "torque_measured": tau,
        "torque_external": np.zeros(7),
    }
    for name in inputs:
        builder.ExportInput(sender.GetInputPort(name), name)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    for name, value in inputs.items():
        diagram.GetInputPort(name).FixValue(context, value)
    context.SetTime(1.25)
    encoded: list[bytes] = []
    bus.Subscribe("IIWA_STATUS", encoded.append)
    diagram.ForcedPublish(context)
    bus.HandleSubscriptions(0)
    assert status_message(1_250_000, q, v, tau, q_commanded=q_commanded).encode() == encoded[0]
    command = lcmt_iiwa_command.decode(command_message(7, q).encode())
    assert command.utime == 7 and command.joint_position == tuple(q) and command.num_torques == 0


def test_the_demo_over_lcm_takes_the_same_transitions_and_commands_stay_within_the_limits(model, q_home, limits):
    server = DigiTactServer(ServerConfig(port=0))
    server.start()
    commands: list[tuple[int, tuple]] = []

    def record(bridge: LcmBridge) -> None:
        bridge.lc.subscribe("IIWA_COMMAND", lambda _, data: commands.append(_utime_q(data)))

    try:
        with DigiTactClient(server.target) as robot_client, DigiTactClient(server.target) as task_client:
            demo = FruitDemo(task_client, FruitDeliveryConfig(home_q=tuple(q_home)), printer=lambda _: None)
            outcome = {}
            task = threading.Thread(target=lambda: outcome.update(result=demo.run(timeout_s=120)))
            task.start()
            assert demo.live.wait(10)  # the task's subscription is live before the robot streams
            scenario = load_scenario(resolve_scenario("fruit_delivery"))
            on_lcm = run_lcm_robot(scenario, robot_client, realtime=False, bridge_hook=record)
            task.join(30)
    finally:
        server.stop(0.5)
    result = outcome["result"]
    assert [t.number for t in result.transitions] == [1, 3, 5, 6, 4]
    assert result.finished_tasks == ["apple"] and [d.digit for d in result.digits] == [1]
    assert [c.split(":")[0] for c in on_lcm.bridge.commands] == ["move_to", "stop", "resume", "move_to"]
    assert not on_lcm.sim.failure and on_lcm.bridge.service_losses == 0
    # One command per status, each answering its status (utime echoed), 5 ms apart.
    assert on_lcm.bridge.commands_published == on_lcm.statuses_published == len(commands)
    utimes = np.array([u for u, _ in commands])
    steps = np.diff(utimes)
    assert (steps == 5000).all(), np.unique(steps, return_counts=True)
    q = np.array([q for _, q in commands])
    assert np.abs(q[0] - q_home).max() < 1e-3  # the first command is where the arm was: no jump
    v_share, a_share = command_steps_within(q, limits)
    assert v_share <= 1 + 1e-9 and a_share <= 1 + 1e-9
    assert v_share > 0.3  # it did move
    assert np.abs(q[-1] - q_home).max() < 1e-9  # delivered: back home


def _utime_q(data: bytes) -> tuple[int, tuple]:
    msg = lcmt_iiwa_command.decode(data)
    return msg.utime, msg.joint_position


class FakeArm:
    """A perfect position-controlled arm on memq, stepped by the test: status out, the command back in."""

    def __init__(self, lc: lcm.LCM, q: np.ndarray, channel: str = "IIWA_STATUS") -> None:
        self.lc, self.q, self.channel = lc, q.copy(), channel
        self.utime = 0
        self.commands: list[np.ndarray] = []
        lc.subscribe("IIWA_COMMAND", self._on_command)

    def _on_command(self, _, data: bytes) -> None:
        self.q = np.asarray(lcmt_iiwa_command.decode(data).joint_position)
        self.commands.append(self.q)

    def run(self, seconds: float, *, wall_per_step_s: float = 0.001) -> None:
        for _ in range(round(seconds / 0.005)):
            self.utime += 5000
            self.lc.publish(self.channel, status_message(self.utime, self.q, np.zeros(7), np.zeros(7)).encode())
            while self.lc.handle_timeout(0) > 0:  # the bridge's answer, then the command itself
                pass
            time.sleep(wall_per_step_s)


def test_the_bridge_holds_the_arm_when_the_service_goes_away_and_reconnects(q_home, limits, caplog):
    caplog.set_level(logging.INFO, logger="digitact.lcm_bridge")
    port = free_port()
    server = DigiTactServer(ServerConfig(port=port))
    server.start()
    lc = lcm.LCM("memq://")
    arm = FakeArm(lc, q_home)
    client = DigiTactClient(f"127.0.0.1:{port}", timeout_s=2.0)
    bridge = LcmBridge(lc, client, "bridged", limits, lcm_url="memq://", max_backoff_s=0.5).start()
    try:
        assert bridge.connected.wait(10)
        arm.run(0.2)
        with DigiTactClient(f"127.0.0.1:{port}") as task:
            for _ in range(50):  # the bridge's command subscription opens a moment after its stream
                try:
                    task.send_command(Command("bridged", "m", "move_to", tuple(q_home + AWAY), 3.0))
                    break
                except Exception:
                    arm.run(0.05)
        arm.run(1.0)
        moving = np.abs(arm.commands[-1] - arm.commands[-2]).max() / 0.005
        assert moving > 0.05  # rad/s: mid-motion
        server.stop(0)
        arm.run(2.0)  # the bridge keeps commanding through the loss
        q = np.array(arm.commands)
        v_share, a_share = command_steps_within(q, limits)
        assert v_share <= 1 + 1e-9 and a_share <= 1 + 1e-9  # it braked within the limits, no jump
        assert np.ptp(q[-100:], axis=0).max() == 0.0  # and holds
        assert not np.allclose(q[-1], q_home + AWAY, atol=1e-3)  # where it stopped, not at the target
        assert bridge.stats.service_losses == 1 and bridge.stats.commands_published == len(q)
        assert any("lost the service at" in r.message and "holds where it is" in r.message for r in caplog.records)
        # A server again on the same port: the bridge reconnects and reports the motion failed.
        server = DigiTactServer(ServerConfig(port=port))
        server.start()
        with DigiTactClient(f"127.0.0.1:{port}") as watcher:
            statuses = []
            with watcher.subscribe(["bridged"], ["command_status"]) as events:
                # Live before the statuses flow (the arm runs): the server says so, no polling.
                assert events.wait_live(timeout_s=10)
                deadline = time.monotonic() + 15
                while not statuses and time.monotonic() < deadline:
                    arm.run(0.1)
                    while (received := events.get(timeout_s=0)) is not None:
                        statuses.append(received.payload)
        assert [(s.command_id, s.state) for s in statuses[:1]] == [("m", "failed")]
        assert "lost the service" in statuses[0].detail
        assert np.ptp(np.array(arm.commands[-100:]), axis=0).max() == 0.0  # still holding
    finally:
        bridge.close()
        client.close()
        server.stop(0)


def recorded_batches(bridge: LcmBridge) -> list:
    """The list every batch the bridge builds is appended to (what it sends, before the wire)."""
    batches = []
    build = bridge._to_batch
    bridge._to_batch = lambda messages: batches.append(build(messages)) or batches[-1]
    return batches


def bridge_a_run(server, arm_type, q_home, robot_id: str, limits, seconds: float, samples: int):
    """An ``arm_type`` driver publishing for ``seconds`` through a bridge in blocks of 10 to ``server``,
    until the server has ``samples`` samples (or 5 s): (the bridge, the batches it built)."""
    lc = lcm.LCM("memq://")
    arm = arm_type(lc, q_home)
    client = DigiTactClient(server.target, timeout_s=2.0)
    bridge = LcmBridge(lc, client, robot_id, limits, lcm_url="memq://", block=10).start()
    batches = recorded_batches(bridge)
    try:
        assert bridge.connected.wait(10)
        arm.run(seconds)
    finally:
        bridge.close()
        client.close()
    deadline = time.monotonic() + 5
    while server.metrics.samples_in < samples and time.monotonic() < deadline:
        time.sleep(0.05)
    return bridge, batches


def test_the_bridge_sends_every_status_including_the_last_partial_block(q_home, limits):
    with running_server(grace_s=0) as server:
        # 25 statuses: two full blocks and one of 5.
        bridge, sent_batches = bridge_a_run(server, FakeArm, q_home, "flushed", limits, 0.125, 25)
    assert bridge.stats.statuses == 25 and bridge.stats.samples_sent == 25
    assert server.metrics.samples_in == 25
    assert [len(b.t) for b in sent_batches] == [10, 10, 5]
    # KUKA's own external torque (joint_torque_external) goes along, for passthrough mode.
    assert all(b.tau_ext is not None and b.tau_ext.shape == (len(b.t), 7) for b in sent_batches)
    # This fake driver's joint_position_commanded is a copy of the measured position: it tells nothing.
    assert all(b.q_commanded is None for b in sent_batches)


class CommandedArm(FakeArm):
    """A driver that reports the command it follows as joint_position_commanded (drake-iiwa-driver does),
    the arm a little behind it (measured ≠ commanded)."""

    def run(self, seconds: float, *, wall_per_step_s: float = 0.001) -> None:
        for _ in range(round(seconds / 0.005)):
            self.utime += 5000
            measured = self.q - 1e-4
            msg = status_message(self.utime, measured, np.zeros(7), np.zeros(7), q_commanded=self.q)
            self.lc.publish(self.channel, msg.encode())
            while self.lc.handle_timeout(0) > 0:
                pass
            time.sleep(wall_per_step_s)


def test_the_bridge_passes_the_drivers_commanded_position(q_home, limits):
    """joint_position_commanded goes to the service as q_commanded: it reads a commanded motion from it."""
    with running_server(grace_s=0) as server:
        _, sent_batches = bridge_a_run(server, CommandedArm, q_home, "commanded", limits, 0.1, 20)
    assert server.metrics.samples_in == 20  # accepted: q_commanded passed the service's checks
    assert [len(b.t) for b in sent_batches] == [10, 10]
    for b in sent_batches:
        assert b.q_commanded is not None and np.allclose(b.q_commanded, b.q + 1e-4, rtol=0, atol=1e-12)


def test_statuses_on_another_channel_only_are_named(limits, caplog):
    lc = lcm.LCM("memq://")
    arm = FakeArm(lc, np.zeros(7), channel="IIWA_STATUS_LEFT")
    client = DigiTactClient(f"127.0.0.1:{free_port()}", timeout_s=0.5)  # nobody there: it also says so
    bridge = LcmBridge(lc, client, "nobody", limits, lcm_url="memq://", status_timeout_s=0.3).start()
    try:
        arm.run(0.6, wall_per_step_s=0.005)
        lc.publish("IIWA_STATUS", b"not a status")
        lc.handle_timeout(100)
    finally:
        bridge.close()
        client.close()
    problems = bridge.stats.problems
    assert "no lcmt_iiwa_status on channel 'IIWA_STATUS' of memq:// for 0.3 s; heard only: IIWA_STATUS_LEFT" in problems
    assert any(p.startswith("channel 'IIWA_STATUS': a message that is not an lcmt_iiwa_status") for p in problems)
    assert arm.commands == [] and bridge.stats.statuses == 0


def test_the_commands_parse_and_the_bridge_says_what_it_runs(capsys):
    from digitact.cli import main

    args = ["lcm-bridge", "--robot-id", "arm", "--lcm-url", "memq://", "--address", "127.0.0.1:1", "--duration", "0.3"]
    assert main([*args, "--no-velocity"]) == 0
    out = capsys.readouterr().out
    assert "lcm-bridge: robot arm: IIWA_STATUS on memq:// -> 127.0.0.1:1; IIWA_COMMAND at the status rate" in out
    assert "(0.5 of the model's), acceleration 2 rad/s²; velocity ignored" in out
    assert main([*args, "--velocity-scale", "2"]) == 2
    assert "--velocity-scale: velocity_scale: must be in (0, 1], got 2.0" in capsys.readouterr().err


def test_the_demo_command_over_lcm_passes(capsys):
    from digitact.cli import main

    assert main(["demo", "--lcm", "--fast", "--no-voice"]) == 0
    out = capsys.readouterr().out
    assert "sim-robot: sim-robot on LCM memq://, bridged" in out
    assert "motion commands move_to:task1-fetch stop:task1-stop resume:task1-resume move_to:task1-deliver" in out
    assert "transitions: 1 3 5 6 4 (expected 1 3 5 6 4)" in out and "demo passed" in out
