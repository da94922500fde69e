"""Where a robot's message is fed: small ones on the event loop (no thread hop), big ones in a chain thread.

The hop to a chain thread and back costs more than a block of 10 samples' chain (docs/benchmarks.md), so
messages of at most ``inline_samples`` samples are fed on the loop; a big block goes to the threads, where
it cannot hold up the other streams. The split is asserted on the thread each message was fed in.
"""

import threading

import pytest
from service_helpers import running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.api import hosts
from digitact.service.core.core import DigiTactCore
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.samples import block_to_proto


@pytest.fixture(scope="module")
def log(q_home):
    return fast_session_log(q_home, [3], seed=7, noise_nm=0.02)[0]


def _threads_fed(monkeypatch, core, log, inline_samples: int, sizes: list[int]) -> list[tuple[int, str]]:
    """(samples, thread name) for each message of ``sizes`` samples streamed to a server."""
    fed: list[tuple[int, str]] = []
    original = hosts.LocalSession.feed_message

    def recording(self, message):
        fed.append((len(message.block.t), threading.current_thread().name))
        return original(self, message)

    monkeypatch.setattr(hosts.LocalSession, "feed_message", recording)
    whole = next(iter(log_batches(log, sum(sizes), speed=0)))
    messages, start = [], 0
    for size in sizes:
        block = block_to_proto(whole.rows(start, start + size))
        messages.append(pb.RobotState(robot_id="inline-robot", reply=pb.ESTIMATE_REPLY_NONE, block=block))
        start += size
    with running_server(core, inline_samples=inline_samples) as server:
        with DigiTactClient(f"127.0.0.1:{server.port}") as client:
            for _ in client.raw_stream(messages):
                pass
    return fed


def test_small_messages_are_fed_on_the_loop_and_big_ones_in_a_chain_thread(monkeypatch, model, log):
    core = DigiTactCore(robot_model=model)
    fed = _threads_fed(monkeypatch, core, log, 50, [10, 50, 51, 200, 10])
    assert [size for size, _ in fed] == [10, 50, 51, 200, 10]  # in order, each once
    on_loop = [name == "digitact-grpc" for _, name in fed]
    assert on_loop == [True, True, False, False, True]
    assert all(name.startswith("digitact-chain") for _, name in fed if name != "digitact-grpc")


def test_inline_samples_0_sends_every_message_to_the_chain_threads(monkeypatch, model, log):
    core = DigiTactCore(robot_model=model)
    fed = _threads_fed(monkeypatch, core, log, 0, [1, 10])
    assert [name.startswith("digitact-chain") for _, name in fed] == [True, True]
