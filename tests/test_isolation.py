"""Contact isolation on Drake's own Jᵀ F: pad touches against arm taps on every link."""

import numpy as np
import pytest
from conftest import drake_generalized_force
from test_wrench_fit import pad_press

from digitact.service.estimation.isolation import (
    NO_CONTACT,
    PAD_CONTACT,
    ContactIsolationConfig,
    isolate_contact,
)
from digitact.service.estimation.wrench import PadWrenchSolver

CONFIG = ContactIsolationConfig()

# A point on each link's housing and a push on it, both in the link's frame (m, N), with a lever about
# the link's own joint axis (z): a tap the joint feels.
ARM_TAPS = {
    1: ([0.07, 0.0, 0.10], [0.0, 5.0, 0.0]),
    2: ([0.07, 0.12, 0.0], [-6.0, 0.0, 2.0]),
    3: ([0.065, 0.0, 0.12], [0.0, 5.0, -2.0]),
    4: ([0.065, 0.10, 0.0], [-6.0, 0.0, 1.0]),
    5: ([0.06, 0.0, 0.10], [1.0, 6.0, 0.0]),
    6: ([0.06, 0.03, 0.0], [0.0, 6.0, 2.0]),
    7: ([0.045, 0.0, 0.02], [0.0, 6.0, 0.0]),
}


def classify(model, q, tau):
    context = model.create_context()
    model.plant.SetPositions(context, q)
    wrench, residual = PadWrenchSolver(model).solve(q, tau, context)
    return isolate_contact(tau, wrench, residual, CONFIG)


def test_nothing_is_no_contact(model, q_home):
    assert classify(model, q_home, np.zeros(7)) == NO_CONTACT
    assert classify(model, q_home, np.full(7, 0.02)) == NO_CONTACT  # noise-sized


@pytest.mark.parametrize("point", [(0.0, 0.0), (0.05, 0.05), (-0.05, 0.03), (0.02, -0.055)])
@pytest.mark.parametrize("press", [0.8, 4.0])
def test_finger_presses_anywhere_on_the_pad_are_pad_touches(model, q_home, point, press):
    force = np.array([0.3 * press, -0.2 * press, -press])
    tau, _, _ = pad_press(model, q_home, point, force)
    assert classify(model, q_home, tau) == PAD_CONTACT


@pytest.mark.parametrize("link", sorted(ARM_TAPS))
def test_taps_on_the_arm_name_their_link(model, q_home, link):
    point, force = ARM_TAPS[link]
    tau = drake_generalized_force(model, q_home, f"iiwa_link_{link}", point, force, in_body_frame=True)
    assert classify(model, q_home, tau) == link


def test_pulling_on_the_pad_is_not_a_finger_touch(model, q_home):
    tau, _, _ = pad_press(model, q_home, (0.0, 0.0), np.array([0.0, 0.0, 3.0]))
    assert classify(model, q_home, tau) not in (PAD_CONTACT, NO_CONTACT)


def test_a_push_from_outside_the_friction_cone_is_not_a_finger_touch(model, q_home):
    tau, _, _ = pad_press(model, q_home, (0.0, 0.0), np.array([5.0, 0.0, -1.0]))
    assert classify(model, q_home, tau) != PAD_CONTACT
