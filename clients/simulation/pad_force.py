"""A known force applied to the touchpad at a known, moving point (Drake's ExternallyAppliedSpatialForce).

This is the estimator's ground truth: no contact model between, the force
Drake applies is exactly the one recorded.
"""

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from digitact.service.models import PAD_SURFACE_FRAME

__all__ = ["PadForceProfile", "PadForceSource", "StrokeForceProfile"]

NAN2 = np.full(2, np.nan)


class PadForceProfile(Protocol):
    """What presses on the pad over time."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(force on the pad (3,) [N], point (x, y) (2,) [m]), both in ``touchpad_surface``; None when untouched."""
        ...


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class StrokeForceProfile:
    """A finger-like stroke: pressing 1–4 N while sliding along a closed loop, with friction drag.

    The touch point runs a Lissajous loop (``radius_m`` wide) once per
    ``duration_s``; the press rises within ``ramp_s`` of touch-down, varies
    between ``press_min_n`` and ``press_max_n``, and falls again before lift-off.
    The drag μ·Fn pulls the pad along the finger's motion.
    """

    start_s: float = 0.3
    duration_s: float = 2.0
    ramp_s: float = 0.03
    centre_m: tuple[float, float] = (0.005, -0.01)
    radius_m: tuple[float, float] = (0.035, 0.03)
    press_min_n: float = 1.0
    press_max_n: float = 4.0
    friction: float = 0.4

    def _point(self, s: float) -> np.ndarray:
        w = 2.0 * math.pi * s
        return np.array(
            [self.centre_m[0] + self.radius_m[0] * math.sin(w), self.centre_m[1] + self.radius_m[1] * math.sin(2 * w)]
        )

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        tau = t - self.start_s
        if tau < 0.0 or tau > self.duration_s:
            return None
        s = tau / self.duration_s
        envelope = _smoothstep(tau / self.ramp_s) * _smoothstep((self.duration_s - tau) / self.ramp_s)
        mid = 0.5 * (self.press_min_n + self.press_max_n)
        half = 0.5 * (self.press_max_n - self.press_min_n)
        press = envelope * (mid - half * math.cos(2.0 * math.pi * 1.5 * s))
        point = self._point(s)
        velocity = (self._point(s + 1e-4) - self._point(s - 1e-4)) / 2e-4
        speed = float(np.linalg.norm(velocity))
        drag = self.friction * press * velocity / speed if speed > 0 else np.zeros(2)
        # The finger pushes into the pad: along −z of the surface frame.
        return np.array([drag[0], drag[1], -press]), point


class PadForceSource(LeafSystem):
    """Applies a PadForceProfile to the touchpad body and reports it in our wrench convention.

    .. code-block:: yaml

        name: PadForceSource
        input_ports:
        - body_poses               # the plant's body_poses output
        output_ports:
        - applied_spatial_force    # list of ExternallyAppliedSpatialForce, to the plant
        - wrench_P                 # (6,) [F; M about the surface origin], N and N·m, in touchpad_surface
        - touch_point_P            # (2,) m in touchpad_surface, NaN when untouched
    """

    def __init__(self, plant: MultibodyPlant, profile: PadForceProfile) -> None:
        super().__init__()
        self._profile = profile
        surface = plant.GetFrameByName(PAD_SURFACE_FRAME)
        self._body = surface.body()
        self._X_BS: RigidTransform = surface.GetFixedPoseInBodyFrame()
        self.body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.spatial_force_output = self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_force,
        )
        self.wrench_output = self.DeclareVectorOutputPort("wrench_P", 6, self._calc_wrench)
        self.touch_point_output = self.DeclareVectorOutputPort("touch_point_P", 2, self._calc_touch_point)

    def _calc_spatial_force(self, context: Context, output: AbstractValue) -> None:
        sample = self._profile(context.get_time())
        if sample is None:
            output.set_value([])
            return
        f_S, p_SC = sample
        X_WB = self.body_poses_input.Eval(context)[int(self._body.index())]
        R_WS = X_WB.rotation() @ self._X_BS.rotation()
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body.index()
        force.p_BoBq_B = self._X_BS @ np.array([p_SC[0], p_SC[1], 0.0])
        force.F_Bq_W = SpatialForce(np.zeros(3), R_WS @ f_S)
        output.set_value([force])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        sample = self._profile(context.get_time())
        if sample is None:
            output.SetFromVector(np.zeros(6))
            return
        f_S, p_SC = sample
        moment = np.cross(np.array([p_SC[0], p_SC[1], 0.0]), f_S)
        output.SetFromVector(np.concatenate([f_S, moment]))

    def _calc_touch_point(self, context: Context, output: BasicVector) -> None:
        sample = self._profile(context.get_time())
        output.SetFromVector(NAN2 if sample is None else sample[1])
