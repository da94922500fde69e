"""The model-error envelope (``service/recognition/model_error.py``): a moving arm whose masses are off
the model by the simulator's largest model error reports no contact, while hands on that moving arm are
still found; the still arm's chain is untouched by it.

Ground truth is Drake's: the arm is simulated with its links and pad heavier (or lighter) than the
model the estimator uses, and the hands' forces are what Drake applied (``arm_touch_true``).
"""

import numpy as np
import pytest
from service_helpers import EventCollector, running_server

from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.clients.simulation.arm_touch import ArmTouch, tap
from digitact.clients.simulation.model_error import ModelPerturbation
from digitact.clients.simulation.scenarios import simulate_hold_then_swing
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.service.core.config import ServiceConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.logs import validate_robot_log
from digitact.service.recognition.baseline import BaselineConfig, SlidingBaseline
from digitact.service.recognition.online import OnlinePipeline, PipelineConfig

RATE_HZ = 500.0
SWING_START_S = 1.0  # simulate_hold_then_swing holds for 1 s


def _corner(sign: float) -> ModelPerturbation:
    """The simulator's largest model error (ModelErrorConfig's bounds), every part the same way."""
    return ModelPerturbation((1.0 + 0.03 * sign,) * 7, 1.0 + 0.10 * sign, (0.005 * sign,) * 3)


def _run(model, log: dict, *, envelope: bool = True):
    """(t, the reported contact per sample, the touches) of ``log`` through the online chain."""
    config = PipelineConfig(model_error_envelope=envelope)
    pipeline = OnlinePipeline(model, config)
    robot_log = validate_robot_log(log)
    times, contact, touches = [], [], []
    for batch in robot_log.batches():
        block = pipeline.estimate(batch)
        for _, t, touch in pipeline.advance(block, batch.q):
            times.append(t)
            contact.append(pipeline.segmenter.in_contact)
            if touch is not None:
                touches.append(touch)
    return np.array(times), np.array(contact), touches


def _stream(clean: dict, kind: str) -> dict:
    return SensorModel(stream_sensor(SensorConfig(), kind, RATE_HZ), seed=3).apply(clean)


# --- the baseline it rests on ---------------------------------------------------------------------


def test_a_filled_baseline_averages_over_the_same_samples():
    config = BaselineConfig(window_s=0.05, guard_s=0.01)
    signal = SlidingBaseline(2, config)
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.0005, 0.0015, 400))
    for t in times[:100]:
        signal.step(t, rng.normal(size=2), frozen=False)
    other = signal.filled_like(np.array([3.0]))
    assert other.ready == signal.ready and np.array_equal(other.value, [3.0])
    # Against a baseline that saw the value 3 at every sample from the start: the same at every step.
    reference = SlidingBaseline(1, config)
    for t in times[:100]:
        reference.step(t, np.array([3.0]), frozen=False)
    for k, t in enumerate(times[100:]):
        x = np.array([float(k)])
        frozen = 120 <= k < 150
        np.testing.assert_allclose(other.step(t, x, frozen=frozen), reference.step(t, x, frozen=frozen), atol=1e-9)


# --- a moving arm off its model ---------------------------------------------------------------------


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["heavier", "lighter"])
def test_a_swing_off_the_model_reports_no_contact(model, q_home, sign):
    clean = simulate_hold_then_swing(q_home, perturbation=_corner(sign))
    for kind in ("exact", "noisy_v"):
        t, contact, touches = _run(model, _stream(clean, kind))
        swinging = t >= SWING_START_S
        assert not contact[swinging].any(), kind
        assert touches == [], kind
        # Without the envelope the same swing reads as a press that never ends: it is what holds.
        t, contact, _ = _run(model, _stream(clean, kind), envelope=False)
        assert contact[t >= SWING_START_S].mean() > 0.2, kind


def test_hands_on_a_moving_arm_off_its_model_are_found(model, q_home):
    hands = [*tap(4, 1.5), *tap(6, 2.0), ArmTouch(3, 2.5, 0.3, 20.0, "push")]
    clean = simulate_hold_then_swing(q_home, perturbation=_corner(1.0), arm_touches=hands)
    # Drake applied each hand's force over its own span, and nothing else.
    pushed = clean["t"][clean["arm_touch_true"][:, 1] > 0.0]
    for hand in hands:
        inside = pushed[(pushed >= hand.start_s - 0.01) & (pushed <= hand.start_s + hand.duration_s + 0.01)]
        assert inside.size and inside.min() >= hand.start_s and inside.max() <= hand.start_s + hand.duration_s
    t, contact, touches = _run(model, _stream(clean, "no_v"))
    # Each hand is one touch over its own span, and nothing else is touched (a touch ends once its
    # signals have been below the release level for the segmenter's merge gap: 0.1 s allowed).
    assert len(touches) == len(hands)
    near_a_hand = np.zeros(len(t), bool)
    for hand, touch in zip(hands, touches, strict=True):
        end = hand.start_s + hand.duration_s
        assert hand.start_s <= touch.segment.t_start <= end
        assert touch.segment.t_end <= end + 0.1
        near_a_hand |= (t >= hand.start_s) & (t <= end + 0.1)
    assert not contact[(t >= SWING_START_S) & ~near_a_hand].any()


def test_the_still_arm_is_untouched_by_it(model, stroke_log):
    """A stroke on the pad of a still arm: the same touches, sample for sample, with the envelope off."""
    log = _stream(stroke_log, "noisy_v")
    _, contact_on, touches_on = _run(model, log)
    _, contact_off, touches_off = _run(model, log, envelope=False)
    assert np.array_equal(contact_on, contact_off) and contact_on.any()
    assert [(x.segment.t_start, x.segment.t_end) for x in touches_on] == [
        (x.segment.t_start, x.segment.t_end) for x in touches_off
    ]
    assert all(np.array_equal(a.channels, b.channels) for a, b in zip(touches_on, touches_off, strict=True))


# --- through the server: what a client that stops the arm on contact sees ------------------------------


def _touch_events(model, log: dict, config: ServiceConfig) -> list:
    """The touch events (contact start and end, taps, pushes) a subscriber gets while ``log`` streams."""
    with (
        running_server(DigiTactCore(config, robot_model=model), grace_s=0) as server,
        DigiTactClient(server.target) as client,
    ):
        collector = EventCollector(client, ["swing"], ["touch"])
        n = len(log["t"])
        batches = [
            RobotSampleBatch(log["t"][k : k + 10], log["q"][k : k + 10], tau_measured=log["tau_measured"][k : k + 10])
            for k in range(0, n, 10)
        ]
        for _ in client.stream_robot_state("swing", batches):
            pass
        return collector.finish()


def test_a_swing_off_the_model_sends_no_contact_start_through_the_server(model, q_home):
    log = _stream(simulate_hold_then_swing(q_home, perturbation=_corner(1.0)), "no_v")
    assert _touch_events(model, log, ServiceConfig()) == []
    # The same stream to a server without the envelope: a contact start a client would stop the arm on.
    off = ServiceConfig()
    off.recognizer.pipeline.model_error_envelope = False
    events = _touch_events(model, log, off)
    assert any(getattr(e.payload, "kind", None) == "contact_start" for e in events), events


def test_its_share_is_checked():
    with pytest.raises(ValueError, match="model_error_share"):
        PipelineConfig(model_error_share=1.5)
