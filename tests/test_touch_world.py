"""The Drake touch world against itself: a finger in real contact, taps, motion, and the fast path.

Ground truth is Drake's contact results (the finger) and the applied forces (a hand on the arm).
"""

import numpy as np
import pytest

from digitact.clients.simulation.arm import FingerSetup, hold_trajectory, simulate_arm
from digitact.clients.simulation.arm_touch import double_tap, tap
from digitact.clients.simulation.finger import FingerConfig, FingerScript, finger_friction_for
from digitact.clients.simulation.sessions import SessionConfig, plan_session, simulate_session
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import ContactEstimator, estimate_log
from digitact.service.estimation.isolation import PAD_CONTACT
from digitact.service.logs import validate_robot_log
from digitact.service.recognition.online import touches_in_log

START = 0.5


@pytest.fixture(scope="module")
def drawn(q_home):
    """The digit 3 drawn once by one writer, in the full world, clean 1 kHz signals."""
    rng = np.random.default_rng(11)
    plan = Writer.random("w", rng).plan(3, Variant(), rng)
    log = simulate_arm(
        START + plan.duration + 0.3, desired=hold_trajectory(q_home), finger=FingerSetup(FingerScript([(START, plan)]))
    )
    return plan, log


def test_the_finger_presses_as_the_writer_intends(drawn):
    plan, log = drawn
    t = log["t"]
    inside = (t > START + 0.1) & (t < START + plan.duration - 0.1)
    intended = np.interp(t[inside] - START, plan.t, plan.press)
    applied = -log["wrench_true"][inside, 2]
    assert np.sqrt(np.mean((applied - intended) ** 2)) < 0.05 * np.sqrt(np.mean(intended**2))
    assert np.isfinite(log["contact_point_true"][inside]).all()  # never lost contact
    sliding = np.linalg.norm(np.gradient(log["contact_point_true"][inside], t[inside], axis=0), axis=1) > 0.02
    ratio = np.linalg.norm(log["wrench_true"][inside][sliding, :2], axis=1) / applied[sliding]
    assert np.median(ratio) == pytest.approx(FingerConfig().friction, rel=0.1)  # Coulomb while sliding


def test_estimated_pad_wrench_matches_drakes_contact_results(model, drawn):
    plan, log = drawn
    result = estimate_log(ContactEstimator(model), validate_robot_log(log))
    t = result["t"]
    window = (t >= START + 0.05) & (t <= START + plan.duration)
    accuracy = wrench_accuracy(
        result["wrench"], result["contact_point"], log["wrench_true"], log["contact_point_true"], window
    )
    assert accuracy.force_relative < 0.03, accuracy
    assert accuracy.moment_relative < 0.03, accuracy
    assert accuracy.touch_point_max_error_mm < 2.0, accuracy
    pressed = window & (np.abs(log["wrench_true"][:, 2]) > 1.0)
    assert (result["contact_link"][pressed] == PAD_CONTACT).mean() > 0.99


@pytest.mark.parametrize("link", [4, 1, 6])
def test_a_tap_on_a_link_is_isolated_to_that_link(model, q_home, link):
    log = simulate_arm(1.6, desired=hold_trajectory(q_home), arm_touches=double_tap(link, 1.0))
    touches = touches_in_log(model, validate_robot_log(log))
    assert [touch.contact_link for touch in touches] == [link, link]
    assert not any(touch.is_digit for touch in touches)


def test_free_motion_produces_no_touch(model, q_home):
    rng = np.random.default_rng(5)
    plan = plan_session(Writer.random("w", rng), [], q_home, rng, config=SessionConfig(taps=0, motions=0))
    plan.duration_s = 4.5
    from digitact.clients.simulation.sessions import MotionEvent

    plan.motions.append(MotionEvent(1.0, 3.5))
    plan.motion_directions.append(np.array([0.15, -0.12, 0.1, 0.15, -0.1, 0.12, 0.15]))
    log = simulate_session(plan)
    assert np.abs(log["v"]).max() > 0.15  # it moves
    assert touches_in_log(model, validate_robot_log(log)) == []


def test_the_fast_path_is_close_to_the_full_simulation(q_home):
    """Same strokes both ways. Normal force and touch point agree closely; the fast path's friction
    (μ·Fn along the finger's velocity, no stiction, no tracking lag) is an idealization, reported here."""
    rng = np.random.default_rng(3)
    plan = plan_session(
        Writer.random("w", rng), [(2, Variant()), (8, Variant())], q_home, rng, config=SessionConfig(taps=0, motions=0)
    )
    full, fast = simulate_session(plan), simulate_session(plan, fast=True)
    n = min(full["t"].size, fast["t"].size)
    inside = np.zeros(n, bool)
    for digit in plan.digits:
        inside |= (full["t"][:n] > digit.start_s + 0.05) & (full["t"][:n] < digit.end_s - 0.05)

    def rel(key, columns):
        a, b = full[key][:n][inside][:, columns], fast[key][:n][inside][:, columns]
        return np.sqrt(np.mean(np.sum((a - b) ** 2, 1))) / np.sqrt(np.mean(np.sum(a**2, 1)))

    assert rel("wrench_true", [2]) < 0.03  # normal force
    assert rel("wrench_true", [0, 1]) < 0.6  # friction: see above
    assert rel("wrench_true", [3, 4, 5]) < 0.2  # moments
    point = np.linalg.norm(full["contact_point_true"][:n][inside] - fast["contact_point_true"][:n][inside], axis=1)
    assert np.sqrt(np.mean(point**2)) < 0.002
    # The joint torques differ by what the friction difference does through the arm's levers.
    tau = np.sqrt(np.mean((full["tau_measured"][:n][inside] - fast["tau_measured"][:n][inside]) ** 2, axis=0))
    assert tau.max() < 0.5


def test_friction_coefficient_of_the_pair_is_what_was_asked():
    for mu in (0.3, 0.45, 0.6):
        own = finger_friction_for(mu)
        assert 2 * own * 1.0 / (own + 1.0) == pytest.approx(mu)
    with pytest.raises(ValueError):
        finger_friction_for(2.5)


def test_a_single_tap_is_short_and_sharp():
    touch = tap(4, 1.0)[0]
    assert touch.magnitude(1.04) == pytest.approx(10.0)
    assert touch.magnitude(0.99) == 0 == touch.magnitude(1.09)


def test_meshcat_view_draws_the_touch_path(q_home):
    from pydrake.geometry import Meshcat

    rng = np.random.default_rng(2)
    plan = Writer.random("w", rng).plan(7, Variant(), rng)
    meshcat = Meshcat()  # served on localhost only
    simulate_arm(
        0.5 + 0.6, desired=hold_trajectory(q_home), finger=FingerSetup(FingerScript([(0.5, plan)])), meshcat=meshcat
    )
    assert meshcat.HasPath("/touch_path")
    assert meshcat.HasPath("/drake/illustration")
