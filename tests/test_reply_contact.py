"""A stream's replies carry the online chain's contact state, not one sample's isolation.

A single sample's isolation has no baseline: with the model a little off (a steady torque offset, as a
payload 10 % off gives) it reads contact on an arm with nothing touching it. The replies must say none
until a touch is in progress, then where the touch is: the pad for a stroke, the link for a tap.
"""

import numpy as np

from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.core.core import DigiTactCore
from digitact.service.estimation.estimator import ContactEstimator
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT
from digitact.service.models import RobotModel
from digitact.service.samples import SampleBatch
from digitact_client.samples import RobotSampleBatch, block_to_proto

OFFSET_NM = np.array([0.4, -0.3, 0.2, 0.5, 0.0, 0.1, 0.0])


def test_replies_say_none_until_a_touch_then_where_it_is(q_home):
    log, labels = fast_session_log(q_home, [3], seed=7, arm_touches=(("tap", 4),))
    tau = log.tau_measured + OFFSET_NM
    core = DigiTactCore(robot_model=RobotModel())
    session = core.open_session("contact-state")
    t_reply, links = [], []
    for k in range(0, log.num_samples - 9, 10):
        part = slice(k, k + 10)
        batch = RobotSampleBatch(log.t[part], log.q[part], log.v[part], tau[part])
        for estimate in session.feed(block=block_to_proto(batch)):
            t_reply.append(estimate.t)
            links.append(estimate.contact_link)
    t_reply, links = np.array(t_reply), np.array(links)
    start, end = labels["label_t_start"][0], labels["label_t_end"][0]
    tap_start, tap_end = labels["touch_t_start"][0], labels["touch_t_end"][0]

    idle = (t_reply > 0.6) & (t_reply < start - 0.2) | (t_reply > tap_end + 0.3)
    assert idle.sum() > 500 and (links[idle] == NO_CONTACT).all()
    # What one sample's isolation says of the same idle samples: contact (the reason for this test).
    estimator = ContactEstimator(RobotModel())
    block = estimator.estimate(SampleBatch(log.t, log.q, log.v, tau))
    raw = np.array([block.estimate(k).contact_link for k in range(len(block))])[np.searchsorted(log.t, t_reply[idle])]
    assert (raw != NO_CONTACT).mean() > 0.5

    stroke = (t_reply > start + 0.2) & (t_reply < end - 0.2)
    assert (links[stroke] == PAD_CONTACT).mean() > 0.9
    tap = (t_reply >= tap_start) & (t_reply <= tap_end + 0.05)
    assert (links[tap] == 4).any() and not (links[tap] == PAD_CONTACT).any()
