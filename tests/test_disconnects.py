"""Disconnects: a robot cut off mid-digit, a subscriber that vanishes, one that never reads."""

import threading
import time

import grpc
import pytest
from service_helpers import EventCollector, fast_log

from digitact.clients.client import DigiTactClient, RobotSampleBatch, sample_list_to_proto
from digitact.clients.replay import log_batches
from digitact.service.api.server import DigiTactServer
from digitact.service.core.config import ServerConfig
from digitact.service.core.core import DigiTactCore
from digitact_client.events import DigitEvent, TouchEvent
from digitact_client.generated import digitact_pb2 as pb

QUEUE = 16


@pytest.fixture(scope="module")
def core(model):
    config = ServerConfig().service
    config.limits.event_queue_size = QUEUE
    return DigiTactCore(config, robot_model=model)


@pytest.fixture(scope="module")
def server(core):
    server = DigiTactServer(ServerConfig(port=0), core=core)
    server.start()
    yield server
    server.stop(0)


@pytest.fixture(scope="module")
def log(q_home):
    return fast_log(q_home, [7, 2], seed=41)


def wait_for(condition, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _contact_started(collector: EventCollector) -> bool:
    return any(isinstance(e.payload, TouchEvent) and e.payload.kind == "contact_start" for e in collector.events)


def test_a_robot_cut_off_mid_digit(server, core, log):
    with DigiTactClient(server.target) as client:
        collector = EventCollector(client, ["cut"])
        hang = threading.Event()

        def messages():
            for i, batch in enumerate(log_batches(log, 10, speed=4.0)):
                message = pb.RobotState(robot_id="cut" if i == 0 else "", reply=pb.ESTIMATE_REPLY_NONE)
                message.samples.CopyFrom(sample_list_to_proto(batch))
                yield message
                if _contact_started(collector):
                    hang.wait(30)  # the robot's process hangs mid-digit ...
                    return

        call = client.raw_stream(messages())
        outcome = {}

        def consume():
            try:
                list(call)
            except grpc.RpcError as error:
                outcome["code"] = error.code()

        consumer = threading.Thread(target=consume)
        consumer.start()
        wait_for(lambda: _contact_started(collector))
        time.sleep(0.2)
        call.cancel()  # ... and its connection is cut
        consumer.join(10)
        hang.set()
        wait_for(lambda: "cut" not in core.connected_robots())
        events = collector.finish(0.5)
        assert outcome["code"] == grpc.StatusCode.CANCELLED
        assert events[0].kind == "robot" and events[-1].kind == "robot"
        assert not events[-1].payload.connected and events[-1].payload.reason == "client went away"
        assert not any(isinstance(e.payload, DigitEvent) for e in events)  # half a digit is no digit
        # The robot can come back at once under the same id.
        assert len(list(client.stream_robot_state("cut", [next(log_batches(log, 5, speed=0))]))) == 5


def test_a_subscriber_that_vanishes_is_forgotten(server, core):
    before = core.hub.num_subscribers
    channel = grpc.insecure_channel(server.target)
    call = pb_stub(channel).SubscribeEvents(pb.SubscribeRequest())
    wait_for(lambda: core.hub.num_subscribers == before + 1)
    channel.close()  # the client process is gone
    del call
    wait_for(lambda: core.hub.num_subscribers == before)


def test_a_subscriber_that_never_reads_loses_old_events_and_blocks_nobody(server, core):
    stalled_channel = grpc.insecure_channel(server.target)
    stalled = pb_stub(stalled_channel).SubscribeEvents(pb.SubscribeRequest(robot_ids=["flood"]))
    with DigiTactClient(server.target) as client:
        reader = EventCollector(client, ["flood"], until=lambda events: events[-1].event.sequence >= 3000)
        wait_for(lambda: core.hub.num_subscribers >= 2)
        started = time.perf_counter()
        for k in range(3000):  # a robot publishing far more than anyone buffers
            core.hub.publish("flood", "s1", k + 1, "touch", TouchEvent(k, k, "arm_tap", 3))
        publishing = time.perf_counter() - started
        events = reader.wait(30)
    assert publishing < 2.0  # publish never waited for the stalled reader
    stalled_subscription = max(core.hub._subscriptions, key=lambda s: s.dropped_total)
    assert stalled_subscription.dropped_total > 1000 and len(stalled_subscription) <= QUEUE
    # The reader that keeps up may lose some under this burst too, but it is always told how many.
    assert events[-1].event.sequence == 3000
    assert sum(e.dropped_before for e in events) + len(events) == 3000
    stalled.cancel()
    stalled_channel.close()


def pb_stub(channel):
    from digitact_client.generated import digitact_pb2_grpc

    return digitact_pb2_grpc.DigiTactStub(channel)


def test_batches_of_any_size_reach_the_server(server, log):
    with DigiTactClient(server.target) as client:
        sizes = [1, 7, 50]
        batches = [RobotSampleBatch(log.t[i * 60 : i * 60 + n], log.q[i * 60 : i * 60 + n],
                                    log.v[i * 60 : i * 60 + n], log.tau_measured[i * 60 : i * 60 + n])
                   for i, n in enumerate(sizes)]  # fmt: skip
        assert len(list(client.stream_robot_state("batches", batches))) == sum(sizes)
