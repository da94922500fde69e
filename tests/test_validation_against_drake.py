"""The estimator against what Drake actually applied (issue 2, section 5).

a. The arm holds a pose under joint impedance + gravity compensation while a
   known force (1–4 N press, friction drag, moving point) acts on the pad
   through ExternallyAppliedSpatialForce: wrench within 3 % RMS, touch point
   within 2 mm once the observer has settled (50 ms after touch-down).
b. The arm moves with nothing touching it: |τ_ext| < 0.1 N·m, no contact.
"""

import numpy as np
import pytest
from conftest import drake_generalized_force

from digitact.clients.simulation.scenarios import contact_window, offset_pose, simulate_pad_stroke
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import ContactEstimator, EstimatorConfig, estimate_log
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.logs import validate_robot_log


def judge(model, log, profile, **config):
    result = estimate_log(ContactEstimator(model, EstimatorConfig(**config)), validate_robot_log(log))
    window = contact_window(result["t"], profile)
    accuracy = wrench_accuracy(
        result["wrench"], result["contact_point"], log["wrench_true"], log["contact_point_true"], window
    )
    return result, window, accuracy


@pytest.fixture(scope="module")
def offset_stroke_log(model, stroke_profile):
    return simulate_pad_stroke(offset_pose(model, [0.15, -0.2, 0.1]), stroke_profile)


@pytest.mark.parametrize("pose", ["home", "offset"])
def test_stroke_on_the_pad_is_recovered(model, stroke_log, offset_stroke_log, stroke_profile, pose):
    log = stroke_log if pose == "home" else offset_stroke_log
    result, window, accuracy = judge(model, log, stroke_profile)
    assert accuracy.samples > 1900
    assert accuracy.force_relative < 0.03, accuracy
    assert accuracy.moment_relative < 0.03, accuracy
    assert accuracy.touch_point_max_error_mm < 2.0, accuracy
    pressed = window & (np.abs(log["wrench_true"][:, 2]) > 1.0)
    assert (result["contact_link"][pressed] == PAD_CONTACT).all()
    before = result["t"] < stroke_profile.start_s
    assert (result["contact_link"][before] == NO_CONTACT).all()


def test_stroke_is_recovered_from_positions_alone(model, stroke_log, stroke_profile):
    """No v in the stream (KUKA FRI): the split estimator's dynamic part comes from q through a filter.

    The compliant arm's quick rebound at lift-off is followed a few ms late there, which is where
    the touch point errs most (~11 mm as the press falls through 1–2 N); elsewhere it is sub-mm."""
    log = {k: v for k, v in stroke_log.items() if k != "v"}
    _, _, accuracy = judge(model, log, stroke_profile)
    assert accuracy.force_relative < 0.03, accuracy
    assert accuracy.moment_relative < 0.03, accuracy
    assert accuracy.touch_point_rms_error_mm < 1.0, accuracy
    assert accuracy.touch_point_max_error_mm < 15.0, accuracy


def test_observer_torques_match_drakes_generalized_forces(model, stroke_log, stroke_profile):
    """τ̂_ext against Jᵀ F computed by Drake from the applied force, sample by sample."""
    result, window, _ = judge(model, stroke_log, stroke_profile)
    surface = model.pad_surface_frame
    X_BS = surface.GetFixedPoseInBodyFrame()
    errors, norms = [], []
    for k in np.flatnonzero(window)[::25]:
        q = stroke_log["q"][k]
        context = model.create_context()
        model.plant.SetPositions(context, q)
        R_WS = model.plant.CalcRelativeTransform(context, model.world_frame, surface).rotation()
        # The force over the step that ends at sample k is the one recorded at k − 1.
        f_S = stroke_log["wrench_true"][k - 1, :3]
        x, y = stroke_log["contact_point_true"][k - 1]
        truth = drake_generalized_force(model, q, "touchpad", X_BS @ np.array([x, y, 0.0]), R_WS @ f_S)
        errors.append(np.linalg.norm(result["tau_ext"][k] - truth))
        norms.append(np.linalg.norm(truth))
    assert np.sqrt(np.mean(np.square(errors))) < 0.03 * np.sqrt(np.mean(np.square(norms)))


def test_a_slow_observer_lags_the_stroke(model, stroke_log, stroke_profile):
    """The default gain matters: at 20 s⁻¹ the same stroke is off by far more than 3 %."""
    _, _, accuracy = judge(model, stroke_log, stroke_profile, observer=MomentumObserverConfig(gain=20.0))
    assert accuracy.force_relative > 0.1


@pytest.mark.parametrize("with_v", [True, False], ids=["v", "no v"])
def test_free_motion_shows_no_external_torque(model, free_motion_log, with_v):
    """The arm swings from rest at the stream's first sample. With v (exact here) the momentum
    observer takes over within 4 samples; without, the split estimator shows the start of the
    motion until its filtered kinematics see it (~10 ms), then nothing."""
    log = free_motion_log if with_v else {k: v for k, v in free_motion_log.items() if k != "v"}
    assert np.abs(free_motion_log["v"]).max() > 0.5  # the arm really moves
    estimator = ContactEstimator(model)
    result = estimate_log(estimator, validate_robot_log(log))
    started = result["t"] >= (0.005 if with_v else 0.05)
    assert np.abs(result["tau_ext"][started]).max() < 0.02
    assert (result["contact_link"][started] == NO_CONTACT).all()
    assert np.abs(result["tau_ext"]).max() < (0.3 if with_v else 0.6)
    assert estimator.observer.method_in_use == ("momentum" if with_v else "split")


def test_free_motion_with_the_wrong_quadrature_shows_its_error(model, free_motion_log):
    """The trapezoid rule on a zero-order-hold stream errs by about half a sample of torque change."""
    result = estimate_log(
        ContactEstimator(
            model, EstimatorConfig(observer=MomentumObserverConfig(method="momentum", quadrature="trapezoid"))
        ),
        validate_robot_log(free_motion_log),
    )
    worst = np.abs(result["tau_ext"]).max()
    assert 0.02 < worst < 0.5
