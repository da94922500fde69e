"""Ready-made simulated scenes: a finger-like stroke on the pad, the arm moving freely."""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from digitact.clients.simulation.arm import ArmSimulationConfig, hold_trajectory, simulate_arm
from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.poses import (
    HOME_FLANGE_ABC_DEG,
    HOME_FLANGE_XYZ_M,
    flange_pose_from_kuka,
    solve_flange_pose,
)
from digitact.service.models import RobotModel

__all__ = [
    "contact_window",
    "home_pose",
    "offset_pose",
    "simulate_free_motion",
    "simulate_hold_then_swing",
    "simulate_pad_stroke",
]


def home_pose(model: RobotModel) -> np.ndarray:
    """Joint positions of the paper's home pose (flange at (450, 0, 300) mm, A-B-C (120, 0, −180)°)."""
    return solve_flange_pose(model, flange_pose_from_kuka(HOME_FLANGE_XYZ_M, HOME_FLANGE_ABC_DEG))


def offset_pose(model: RobotModel, offset_m) -> np.ndarray:
    """The home orientation with the flange moved by ``offset_m`` (3,) [m] (the paper's random test poses)."""
    X_WF = flange_pose_from_kuka(HOME_FLANGE_XYZ_M, HOME_FLANGE_ABC_DEG)
    moved = RigidTransform(X_WF.rotation(), X_WF.translation() + np.asarray(offset_m, float))
    return solve_flange_pose(model, moved, q_preferred=home_pose(model))


def simulate_pad_stroke(
    q: np.ndarray,
    profile: StrokeForceProfile | None = None,
    *,
    tail_s: float = 0.3,
    config: ArmSimulationConfig | None = None,
) -> dict[str, np.ndarray]:
    """The arm holding ``q`` while ``profile`` presses and slides on the pad; a robot log with ground truth."""
    profile = profile or StrokeForceProfile()
    duration = profile.start_s + profile.duration_s + tail_s
    return simulate_arm(duration, desired=hold_trajectory(q), force_profile=profile, config=config)


def contact_window(t: np.ndarray, profile: StrokeForceProfile, *, settle_s: float = 0.05) -> np.ndarray:
    """Samples from ``settle_s`` after touch-down to lift-off: where an estimate is judged."""
    return (t >= profile.start_s + settle_s) & (t <= profile.start_s + profile.duration_s)


def simulate_free_motion(
    q_centre: np.ndarray,
    *,
    amplitude_rad: float = 0.25,
    period_s: float = 3.0,
    duration_s: float = 3.0,
    config: ArmSimulationConfig | None = None,
) -> dict[str, np.ndarray]:
    """The arm swinging every joint smoothly about ``q_centre`` with nothing touching it.

    Each joint follows amplitude·(1 − cos) at its own rate (no velocity jump
    at the start), away from its nearer limit, so the whole arm moves and
    every inertial term shows.
    """
    config = config or ArmSimulationConfig()
    model = RobotModel(config.model)
    times = np.linspace(0.0, duration_s, int(duration_s * 50) + 1)
    rates = 2.0 * np.pi / period_s * (1.0 + 0.15 * np.arange(len(q_centre)))
    signs = np.where(q_centre - model.position_lower < model.position_upper - q_centre, 1.0, -1.0)
    positions = q_centre[:, None] + (signs * amplitude_rad)[:, None] * (1.0 - np.cos(np.outer(rates, times)))
    velocities_end = signs * amplitude_rad * rates * np.sin(rates * duration_s)
    desired = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, positions, np.zeros(len(q_centre)), velocities_end
    )
    return simulate_arm(duration_s, desired=desired, config=config)


def simulate_hold_then_swing(q: np.ndarray, **kwargs) -> dict[str, np.ndarray]:
    """1 s holding ``q``, then 2 s swinging every joint as ``simulate_free_motion`` does (up to 1 rad/s
    and 4 rad/s²): a motion that starts from rest. ``kwargs`` go to ``simulate_arm``. The log's
    ``q_commanded`` (N, 7) is the swing's reference at each sample (where the controller is commanded
    to, as a real robot streams it beside the measured q)."""
    times = np.linspace(0.0, 3.0, 151)
    rates = 2.0 * np.pi / 3.0 * (1.0 + 0.15 * np.arange(7))
    swing = 0.25 * (1.0 - np.cos(np.outer(rates, np.clip(times - 1.0, 0.0, None))))
    desired = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, q[:, None] + swing, np.zeros(7), 0.25 * rates * np.sin(rates * 2.0)
    )
    log = simulate_arm(3.0, desired=desired, **kwargs)
    log["q_commanded"] = np.array([desired.value(t).ravel() for t in log["t"]])
    return log
