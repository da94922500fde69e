"""The replies' flush hint: set while a touch may be ending, so a batching client sends the samples that
settle it at once (issue 19: digits within 30 ms of lift-off)."""

import numpy as np
import pytest
from service_helpers import fast_log

from digitact.clients.replay import log_batches
from digitact.service.api.hosts import LocalSessionHost
from digitact.service.core.config import ServiceConfig
from digitact.service.core.core import DigiTactCore
from digitact_client.events import DigitEvent
from digitact_client.generated import digitact_pb2 as pb
from digitact_client.samples import block_to_proto

BLOCK = 10


@pytest.fixture(scope="module")
def core(model):
    return DigiTactCore(ServiceConfig(), robot_model=model)


def _stream(core, log, robot_id: str, *, follow_hint: bool):
    """Feeds ``log`` in blocks of 10 samples (one by one after a flush hint, if ``follow_hint``); the
    (last t, flush) of every message and the digit events with the last sample time fed when each came."""
    subscription = core.subscribe([robot_id], ["digit"])
    session = core.open_session(robot_id, "last_sample", factory=LocalSessionHost(core).open)
    messages, digits = [], []
    flush = False
    try:
        for batch in log_batches(log, BLOCK, speed=0):
            parts = [batch.rows(k, k + 1) for k in range(len(batch.t))] if follow_hint and flush else [batch]
            for part in parts:
                replies = session.feed_message(pb.RobotState(block=block_to_proto(part)))
                flush = replies[-1].flush
                messages.append((float(part.t[-1]), flush))
                while (item := subscription.get(0)) is not None:
                    if isinstance(item[0].payload, DigitEvent):
                        digits.append((item[0].payload, float(part.t[-1])))
    finally:
        core.close_session(session)
        core.unsubscribe(subscription)
    return messages, digits


def test_the_hint_comes_before_each_digit_and_only_then(core, q_home):
    log = fast_log(q_home, [4, 1, 9], seed=12)
    messages, digits = _stream(core, log, "hint", follow_hint=False)
    assert [d.digit for d, _ in digits] == [4, 1, 9]
    times = np.array([t for t, _ in messages])
    flushed = np.array([f for _, f in messages])
    for digit, _ in digits:
        # The messages between the finger's last sample above the release level and the digit's end
        # being known (merge gap 10 ms later) carry the hint.
        around = (times > digit.t_end) & (times <= digit.t_end + 0.01 + BLOCK / 1000)
        assert flushed[around].any(), f"no flush hint after the digit ending at {digit.t_end:.3f} s"
    # Not a hint the client would follow all the time: a few messages per digit.
    assert flushed.sum() <= 4 * len(digits)


def test_following_the_hint_settles_digits_earlier_in_stream_time(core, q_home):
    log = fast_log(q_home, [4, 1, 9], seed=12)
    _, batched = _stream(core, log, "batched", follow_hint=False)
    _, followed = _stream(core, log, "followed", follow_hint=True)
    assert [d.digit for d, _ in followed] == [d.digit for d, _ in batched] == [4, 1, 9]
    # The stream time by which each digit was known: with the hint followed, the sample that settles it
    # goes alone instead of waiting for its block to fill.
    waits_batched = np.array([fed - d.t_end for d, fed in batched])
    waits_followed = np.array([fed - d.t_end for d, fed in followed])
    assert np.all(waits_followed <= waits_batched + 1e-9)
    assert waits_followed.mean() < waits_batched.mean()
    assert np.all(waits_followed <= 0.01 + 0.002 + 0.02)  # the merge gap and the smoothing window, not a block
