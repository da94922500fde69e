"""Ground truth from Drake's contact results: the finger's force on the pad and where it touches."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from digitact.service.models import PAD_SURFACE_FRAME

__all__ = ["PadContactMonitor"]


class PadContactMonitor(LeafSystem):
    """Sums the point contacts on the pad into our wrench convention.

    .. code-block:: yaml

        name: PadContactMonitor
        input_ports:
        - contact_results   # the plant's contact_results output
        - body_poses        # the plant's body_poses output
        output_ports:
        - wrench_P          # (6,) [F; M about the surface origin] on the pad, N and N·m, in touchpad_surface
        - touch_point_P     # (2,) the contact point in touchpad_surface [m]; NaN without contact

    The plant's contact results are those of the step that ended at the
    current time (sampled output ports), so the truth logged at a sample
    matches the torques the observer has seen by then.
    """

    def __init__(self, plant: MultibodyPlant) -> None:
        super().__init__()
        surface = plant.GetFrameByName(PAD_SURFACE_FRAME)
        self._pad_index = surface.body().index()
        self._X_BS: RigidTransform = surface.GetFixedPoseInBodyFrame()
        self.contact_results_input = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self.body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.wrench_output = self.DeclareVectorOutputPort("wrench_P", 6, self._calc_wrench)
        self.touch_point_output = self.DeclareVectorOutputPort("touch_point_P", 2, self._calc_touch_point)
        self._memo = None

    def _pad_contacts(self, context: Context) -> tuple[np.ndarray, np.ndarray | None]:
        # Both outputs are read at the same instant; compute once per (context, time).
        key = (id(context), context.get_time())
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1]
        result = self._sum_pad_contacts(context)
        self._memo = (key, result)
        return result

    def _sum_pad_contacts(self, context: Context) -> tuple[np.ndarray, np.ndarray | None]:
        results = self.contact_results_input.Eval(context)
        X_WS = self.body_poses_input.Eval(context)[int(self._pad_index)] @ self._X_BS
        X_SW = X_WS.inverse()
        wrench = np.zeros(6)
        weighted_point, total_normal = np.zeros(2), 0.0
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == self._pad_index:
                f_W = info.contact_force()  # the force on body B
            elif info.bodyA_index() == self._pad_index:
                f_W = -info.contact_force()
            else:
                continue
            f_S = X_SW.rotation() @ f_W
            p_S = X_SW @ info.contact_point()
            wrench[:3] += f_S
            wrench[3:] += (  # p_S × f_S, written out (np.cross costs tens of µs)
                p_S[1] * f_S[2] - p_S[2] * f_S[1],
                p_S[2] * f_S[0] - p_S[0] * f_S[2],
                p_S[0] * f_S[1] - p_S[1] * f_S[0],
            )
            weighted_point += abs(f_S[2]) * p_S[:2]
            total_normal += abs(f_S[2])
        point = weighted_point / total_normal if total_normal > 0 else None
        return wrench, point

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._pad_contacts(context)[0])

    def _calc_touch_point(self, context: Context, output: BasicVector) -> None:
        point = self._pad_contacts(context)[1]
        output.SetFromVector(np.full(2, np.nan) if point is None else point)
