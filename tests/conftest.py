"""Shared fixtures: the robot model, the home pose and simulated logs (built once per session)."""

import os

import numpy as np
import pytest
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import MultibodyForces

from digitact.clients.simulation.pad_force import StrokeForceProfile
from digitact.clients.simulation.scenarios import home_pose, simulate_free_motion, simulate_pad_stroke
from digitact.service.models import RobotModel

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="session")
def q_home(model) -> np.ndarray:
    return home_pose(model)


@pytest.fixture(scope="session")
def stroke_profile() -> StrokeForceProfile:
    return StrokeForceProfile()


@pytest.fixture(scope="session")
def stroke_log(q_home, stroke_profile) -> dict:
    return simulate_pad_stroke(q_home, stroke_profile)


@pytest.fixture(scope="session")
def free_motion_log(q_home) -> dict:
    return simulate_free_motion(q_home)


def drake_generalized_force(model: RobotModel, q, body_name: str, p_BoBq_B, f, *, in_body_frame=False) -> np.ndarray:
    """Jᵀ F as Drake computes it: the generalized force of force ``f`` at a point of a body.

    ``p_BoBq_B``: the point in the body frame [m]; ``f`` [N] in world (or the body frame if ``in_body_frame``).
    """
    plant = model.plant
    context = model.create_context()
    plant.SetPositions(context, q)
    forces = MultibodyForces(plant)
    body = plant.GetBodyByName(body_name)
    # AddInForce wants the point's offset from the body origin expressed in the force's frame (world).
    R_WB = body.EvalPoseInWorld(context).rotation()
    f_W = R_WB @ np.asarray(f, float) if in_body_frame else np.asarray(f, float)
    body.AddInForce(
        context, R_WB @ np.asarray(p_BoBq_B, float), SpatialForce(np.zeros(3), f_W), plant.world_frame(), forces
    )
    return plant.CalcGeneralizedForces(context, forces)
