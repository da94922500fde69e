"""Robot poses of the paper's experiments, solved with Drake's inverse kinematics on our model."""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from digitact.service.models import AddRobotModel, RobotModel, RobotModelConfig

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
    # The first start is the preferred posture itself: the nearest solution is usually found from there.
    starts = [q_preferred] + [rng.uniform(lower, upper) * 0.5 for _ in range(attempts - 1)]
    for start in starts:
        ik = InverseKinematics(plant, model.create_context())
        p = X_WF.translation()
        ik.AddPositionConstraint(
            flange, np.zeros(3), plant.world_frame(), p - tolerance.position_m, p + tolerance.position_m
        )
        ik.AddOrientationConstraint(
            plant.world_frame(), X_WF.rotation(), flange, RotationMatrix(), tolerance.orientation_rad
        )
        ik.get_mutable_prog().AddQuadraticErrorCost(np.eye(len(q_preferred)), q_preferred, ik.q())
        result = Solve(ik.prog(), start)
        if not result.is_success():
            continue
        q = result.GetSolution(ik.q())
        if best is None or np.linalg.norm(q - q_preferred) < np.linalg.norm(best - q_preferred):
            best = q
    if best is None:
        raise UnreachablePoseError(f"no joint configuration reaches flange pose {X_WF}")
    return best


class PoseClearance:
    """Smallest distance between the robot's own collision shapes at a configuration (self-collision check)."""

    def __init__(self, config: RobotModelConfig | None = None) -> None:
        builder = DiagramBuilder()
        self._plant, self._scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        AddRobotModel(self._plant, config=config or RobotModelConfig())
        self._plant.Finalize()
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()

    def __call__(self, q: np.ndarray) -> float:
        """Minimum signed distance [m] between any two robot shapes that may collide (negative: penetration)."""
        plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._plant.SetPositions(plant_context, q)
        query = self._scene_graph.get_query_output_port().Eval(self._scene_graph.GetMyContextFromRoot(self._context))
        distances = [pair.distance for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.1)]
        return min(distances, default=0.1)
