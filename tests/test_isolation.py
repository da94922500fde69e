"""Contact isolation on Drake's own Jᵀ F: pad touches against arm taps on every link."""

import numpy as np
import pytest
from conftest import drake_generalized_force
from test_wrench_fit import pad_press

from digitact.clients.simulation.arm_touch import TOUCH_SITES
from digitact.service.estimation.isolation import (
    NO_CONTACT,
    PAD_CONTACT,
    ContactIsolationConfig,
    isolate_contact,
)
from digitact.service.estimation.wrench import PadWrenchSolver

CONFIG = ContactIsolationConfig()

# The simulator's touch sites: a point on each link's housing and an inward push with a lever about the
# link's own joint axis (z), in the link's frame; 6 N along it.
ARM_TAPS = {
    link: (point, 6.0 * np.asarray(direction) / np.linalg.norm(direction))
    for link, (point, direction) in TOUCH_SITES.items()
}


def classify(model, q, tau):
    wrench, residual = PadWrenchSolver(model).solve(np.asarray(q)[None], np.asarray(tau)[None])
    wrench, residual = wrench[0], float(residual[0])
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
