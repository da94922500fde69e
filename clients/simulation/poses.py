"""Robot poses of the paper's experiments, solved with Drake's inverse kinematics on our model."""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from digitact.service.models import RobotModel

__all__ = [
    "HOME_FLANGE_ABC_DEG",
    "HOME_FLANGE_XYZ_M",
    "UnreachablePoseError",
    "flange_pose_from_kuka",
    "solve_flange_pose",
]

# The paper's home pose for data collection (robot base frame).
HOME_FLANGE_XYZ_M = (0.450, 0.0, 0.300)
HOME_FLANGE_ABC_DEG = (120.0, 0.0, -180.0)


class UnreachablePoseError(RuntimeError):
    """Inverse kinematics found no joint configuration for a flange pose."""


def flange_pose_from_kuka(xyz_m, abc_deg) -> RigidTransform:
    """X_WF from KUKA's position + A-B-C Euler angles (rotations about Z, then Y, then X)."""
    a, b, c = np.deg2rad(abc_deg)
    R = RotationMatrix.MakeZRotation(a) @ RotationMatrix.MakeYRotation(b) @ RotationMatrix.MakeXRotation(c)
    return RigidTransform(R, np.asarray(xyz_m, float))


@dataclass(frozen=True)
class _IkTolerance:
    position_m: float = 1e-4
    orientation_rad: float = 1e-3


def solve_flange_pose(
    model: RobotModel,
    X_WF: RigidTransform,
    *,
    q_preferred: np.ndarray | None = None,
    attempts: int = 12,
    seed: int = 0,
) -> np.ndarray:
    """Joint positions (7,) [rad] that put ``iiwa_flange`` at ``X_WF``, nearest ``q_preferred`` (default 0).

    Tries several random starts and keeps the solution closest to the
    preferred posture (the arm is redundant). Raises UnreachablePoseError.
    """
    plant = model.plant
    flange = plant.GetFrameByName("iiwa_flange")
    q_preferred = np.zeros(plant.num_positions()) if q_preferred is None else np.asarray(q_preferred, float)
    tolerance = _IkTolerance()
    rng = np.random.default_rng(seed)
    lower, upper = model.position_lower, model.position_upper
    best: np.ndarray | None = None
    for _ in range(attempts):
        ik = InverseKinematics(plant, model.create_context())
        p = X_WF.translation()
        ik.AddPositionConstraint(
            flange, np.zeros(3), plant.world_frame(), p - tolerance.position_m, p + tolerance.position_m
        )
        ik.AddOrientationConstraint(
            plant.world_frame(), X_WF.rotation(), flange, RotationMatrix(), tolerance.orientation_rad
        )
        ik.get_mutable_prog().AddQuadraticErrorCost(np.eye(len(q_preferred)), q_preferred, ik.q())
        result = Solve(ik.prog(), rng.uniform(lower, upper) * 0.5)
        if not result.is_success():
            continue
        q = result.GetSolution(ik.q())
        if best is None or np.linalg.norm(q - q_preferred) < np.linalg.norm(best - q_preferred):
            best = q
    if best is None:
        raise UnreachablePoseError(f"no joint configuration reaches flange pose {X_WF}")
    return best
