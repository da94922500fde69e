"""Joint impedance control with gravity compensation: what holds or moves the simulated arm."""

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from digitact.service.models import NUM_JOINTS, RobotModel

__all__ = ["JointImpedanceController"]

DEFAULT_STIFFNESS = (1000.0, 1000.0, 800.0, 800.0, 300.0, 200.0, 100.0)  # N·m/rad


class JointImpedanceController(LeafSystem):
    """τ = K (q_d − q) + D (v_d − v) − τ_g(q), with τ_g from the same robot model.

    .. code-block:: yaml

        name: JointImpedanceController
        input_ports:
        - estimated_state   # [q; v] (14,) rad, rad/s
        - desired_state     # [q_d; v_d] (14,)
        output_ports:
        - actuation         # τ (7,) N·m, Drake's actuation sign

    D is set per joint from ``damping_ratio`` and the mass matrix diagonal at
    ``q_nominal`` (which includes the drives' reflected inertia).
    """

    def __init__(
        self,
        model: RobotModel,
        *,
        q_nominal: np.ndarray,
        stiffness: tuple[float, ...] = DEFAULT_STIFFNESS,
        damping_ratio: float = 1.0,
    ) -> None:
        super().__init__()
        self._model = model
        # A scratch context of the controller's own model (not the simulated plant's).
        self._context = model.create_context()
        model.plant.SetPositions(self._context, q_nominal)
        inertia = np.diag(model.plant.CalcMassMatrix(self._context))
        self._stiffness = np.asarray(stiffness, float)
        self._damping = 2.0 * damping_ratio * np.sqrt(self._stiffness * inertia)
        n = NUM_JOINTS
        self.estimated_state_input = self.DeclareVectorInputPort("estimated_state", 2 * n)
        self.desired_state_input = self.DeclareVectorInputPort("desired_state", 2 * n)
        self.actuation_output = self.DeclareVectorOutputPort("actuation", n, self._calc_actuation)

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        x = self.estimated_state_input.Eval(context)
        x_d = self.desired_state_input.Eval(context)
        n = NUM_JOINTS
        q, v = x[:n], x[n:]
        plant = self._model.plant
        plant.SetPositions(self._context, q)
        gravity = plant.CalcGravityGeneralizedForces(self._context)
        output.SetFromVector(self._stiffness * (x_d[:n] - q) + self._damping * (x_d[n:] - v) - gravity)
