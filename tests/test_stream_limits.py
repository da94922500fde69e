"""A server no number of idle clients can stall: streams hold no thread, limits answer RESOURCE_EXHAUSTED.

With one thread per stream (the server before grpc.aio), 128 idle subscriptions made health, GetInfo,
Classify and new robot streams hang. Here 1000 idle subscriptions and 32 idle robot streams are open
while health, unary calls and a new robot's digits are answered, and each kind of stream beyond its
configured limit is refused naming the limit. (How fast health answers is measured by
benchmarks/idle_streams.py, not timed here.)
"""

import threading
import time

import grpc
import numpy as np
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from service_helpers import running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.core.config import ServerConfig
from digitact.service.core.core import DigiTactCore
from digitact_client.events import DigitEvent
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.generated import digitact_pb2_grpc
from digitact_client.samples import block_to_proto

SUBSCRIBERS = 1000
IDLE_ROBOTS = 32
COMMAND_SUBSCRIPTIONS = 4


@pytest.fixture(scope="module")
def core(model):
    config = ServerConfig().service
    config.limits.max_subscribers = SUBSCRIBERS + 1  # the 1000 idle ones and the new robot's subscriber
    config.limits.max_robots = IDLE_ROBOTS + 1  # the idle ones and the new robot
    config.limits.max_command_subscriptions = COMMAND_SUBSCRIPTIONS
    return DigiTactCore(config, robot_model=model)


@pytest.fixture(scope="module")
def log(q_home):
    return fast_session_log(q_home, [3, 8], seed=5, noise_nm=0.02)[0]


def _first_block(log, n: int = 10) -> pb.SampleBlock:
    return block_to_proto(next(iter(log_batches(log, n, speed=0))))


def _wait(condition, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _code(call) -> tuple[grpc.StatusCode, str]:
    try:
        next(iter(call))
    except grpc.RpcError as error:
        return error.code(), error.details()
    raise AssertionError("the call was not refused")


def test_idle_streams_never_stall_the_server(core, log):
    hold = threading.Event()
    with running_server(core) as server:
        channel = grpc.insecure_channel(server.target)
        stub = digitact_pb2_grpc.DigiTactStub(channel)
        calls = []
        try:
            calls += [stub.SubscribeEvents(pb.SubscribeRequest()) for _ in range(SUBSCRIBERS)]
            _wait(lambda: core.hub.num_subscribers == SUBSCRIBERS)

            block = _first_block(log)

            def idle_robot(robot_id):
                message = pb.RobotState(robot_id=robot_id, reply=pb.ESTIMATE_REPLY_NONE)
                message.block.CopyFrom(block)
                yield message
                hold.wait()  # the stream stays open, sending nothing

            calls += [stub.StreamRobotState(idle_robot(f"idle-{i}")) for i in range(IDLE_ROBOTS)]
            _wait(lambda: len(core.connected_robots()) == IDLE_ROBOTS)
            calls += [stub.SubscribeCommands(pb.CommandSubscription(robot_id=f"idle-{i}")) for i in range(4)]
            _wait(lambda: len(core.commands._inboxes) == COMMAND_SUBSCRIPTIONS)

            # Health, reflection-free unary calls and Classify answer with every stream open.
            health = health_pb2_grpc.HealthStub(channel)
            for _ in range(20):
                reply = health.Check(health_pb2.HealthCheckRequest(), timeout=2.0)
                assert reply.status == health_pb2.HealthCheckResponse.SERVING
            info = stub.GetInfo(pb.GetInfoRequest(), timeout=2.0)
            assert len(info.connected_robots) == IDLE_ROBOTS
            series = np.random.default_rng(0).normal(size=(100, len(info.model.channels)))
            with DigiTactClient(server.target) as client:
                classified = client.classify(series * 0.5, list(info.model.channels))
            assert 0 <= classified.digit <= 9

            # Beyond each limit: RESOURCE_EXHAUSTED, naming the limit.
            over = stub.SubscribeCommands(pb.CommandSubscription(robot_id="one-too-many"))
            code, details = _code(over)
            assert code == grpc.StatusCode.RESOURCE_EXHAUSTED and "max_command_subscriptions" in details

            # A new robot streams and its subscriber gets its digits.
            with DigiTactClient(server.target) as client:
                digits = []

                def collect():
                    for received in client.events(["new"], stop=stop):
                        if isinstance(received.payload, DigitEvent):
                            digits.append(received.payload.digit)
                            if len(digits) == 2:
                                return

                stop = threading.Event()
                reader = threading.Thread(target=collect, daemon=True)
                reader.start()
                _wait(lambda: core.hub.num_subscribers == SUBSCRIBERS + 1)
                code, details = _code(stub.SubscribeEvents(pb.SubscribeRequest()))
                assert code == grpc.StatusCode.RESOURCE_EXHAUSTED and "max_subscribers" in details

                streamed = threading.Thread(
                    target=lambda: sum(
                        1 for _ in client.stream_robot_state("new", log_batches(log, 10, speed=0), reply="none")
                    ),
                    daemon=True,
                )
                streamed.start()
                _wait(lambda: "new" in core.connected_robots())
                refused = client.raw_stream([pb.RobotState(robot_id="one-more-robot", block=block)])
                code, details = _code(refused)
                assert code == grpc.StatusCode.RESOURCE_EXHAUSTED and "max_robots" in details
                reader.join(60)
                stop.set()
                streamed.join(30)
                assert digits == [3, 8]
        finally:
            hold.set()
            for call in calls:
                call.cancel()
            channel.close()
        _wait(lambda: core.hub.num_subscribers == 0 and not core.connected_robots())
