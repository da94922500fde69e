"""A hand touching the arm: taps, double taps and sustained pushes on a chosen link.

The touch is a known force (Drake's ExternallyAppliedSpatialForce) at a point
on the link's housing, pressing into it: a short half-sine for a tap, a
plateau with soft edges for a push. Its truth (link, force) is logged beside.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.framework import BasicVector, Context, LeafSystem

__all__ = ["ArmTouch", "ArmTouchSource", "ConcatenateSpatialForces", "double_tap", "push", "tap"]

# Where a hand meets each link: a point on the housing and the inward push direction, in the link's
# frame, with a lever about the link's own joint axis (so the joint feels it).
TOUCH_SITES = {
    1: ([0.07, 0.0, 0.10], [0.0, 1.0, 0.0]),
    2: ([0.07, 0.12, 0.0], [-1.0, 0.0, 0.3]),
    3: ([0.065, 0.0, 0.12], [0.0, 1.0, -0.4]),
    4: ([0.065, 0.10, 0.0], [-1.0, 0.0, 0.2]),
    5: ([0.06, 0.0, 0.10], [0.15, 1.0, 0.0]),
    6: ([0.06, 0.03, 0.0], [0.0, 1.0, 0.3]),
    7: ([0.045, 0.0, 0.02], [0.0, 1.0, 0.0]),
}


@dataclass(frozen=True)
class ArmTouch:
    """One contact of a hand with link ``link`` (1..7): force magnitude over [start_s, start_s + duration_s]."""

    link: int
    start_s: float
    duration_s: float
    peak_n: float
    kind: str  # "tap" or "push"

    def magnitude(self, t: float) -> float:
        tau = t - self.start_s
        if tau < 0.0 or tau > self.duration_s:
            return 0.0
        if self.kind == "tap":
            return self.peak_n * math.sin(math.pi * tau / self.duration_s)
        edge = min(0.1, self.duration_s / 4)
        rise = min(tau / edge, (self.duration_s - tau) / edge, 1.0)
        return self.peak_n * rise * rise * (3 - 2 * rise)


def tap(link: int, start_s: float, *, peak_n: float = 10.0, duration_s: float = 0.08) -> list[ArmTouch]:
    """A single tap: a 80 ms half-sine of 10 N by default."""
    return [ArmTouch(link, start_s, duration_s, peak_n, "tap")]


def double_tap(link: int, start_s: float, *, gap_s: float = 0.25, **kwargs) -> list[ArmTouch]:
    """Two taps ``gap_s`` apart (start to start)."""
    return tap(link, start_s, **kwargs) + tap(link, start_s + gap_s, **kwargs)


def push(link: int, start_s: float, *, duration_s: float = 1.5, peak_n: float = 15.0) -> list[ArmTouch]:
    """A sustained push."""
    return [ArmTouch(link, start_s, duration_s, peak_n, "push")]


class ArmTouchSource(LeafSystem):
    """Applies a list of ArmTouch to the arm's links.

    .. code-block:: yaml

        name: ArmTouchSource
        input_ports:
        - body_poses               # the plant's body_poses output
        output_ports:
        - applied_spatial_force    # list of ExternallyAppliedSpatialForce
        - touch                    # (2,) [link (0 when none), force magnitude N]
    """

    def __init__(self, plant: MultibodyPlant, touches: list[ArmTouch]) -> None:
        super().__init__()
        self._touches = sorted(touches, key=lambda touch: touch.start_s)
        self._bodies = {j: plant.GetBodyByName(f"iiwa_link_{j}") for j in TOUCH_SITES}
        for touch in self._touches:
            if touch.link not in TOUCH_SITES:
                raise ValueError(f"link must be 1..7, got {touch.link}")
        self.body_poses_input = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.spatial_force_output = self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_force,
        )
        self.touch_output = self.DeclareVectorOutputPort("touch", 2, self._calc_touch)

    def add(self, touches: list[ArmTouch]) -> None:
        """Schedules more touches (between simulator steps: a scripted user reacting to the robot)."""
        for touch in touches:
            if touch.link not in TOUCH_SITES:
                raise ValueError(f"link must be 1..7, got {touch.link}")
        self._touches = sorted(self._touches + list(touches), key=lambda touch: touch.start_s)

    def _active(self, t: float) -> tuple[ArmTouch | None, float]:
        for touch in self._touches:
            magnitude = touch.magnitude(t)
            if magnitude > 0.0:
                return touch, magnitude
        return None, 0.0

    def _calc_spatial_force(self, context: Context, output: AbstractValue) -> None:
        touch, magnitude = self._active(context.get_time())
        if touch is None:
            output.set_value([])
            return
        body = self._bodies[touch.link]
        point, direction = TOUCH_SITES[touch.link]
        direction = np.asarray(direction) / np.linalg.norm(direction)
        R_WB = self.body_poses_input.Eval(context)[int(body.index())].rotation()
        force = ExternallyAppliedSpatialForce()
        force.body_index = body.index()
        force.p_BoBq_B = np.asarray(point, float)
        force.F_Bq_W = SpatialForce(np.zeros(3), R_WB @ (magnitude * direction))
        output.set_value([force])

    def _calc_touch(self, context: Context, output: BasicVector) -> None:
        touch, magnitude = self._active(context.get_time())
        output.SetFromVector([0.0, 0.0] if touch is None else [float(touch.link), magnitude])


class ConcatenateSpatialForces(LeafSystem):
    """Joins several lists of ExternallyAppliedSpatialForce into one (the plant has a single input)."""

    def __init__(self, num_inputs: int) -> None:
        super().__init__()
        model = AbstractValue.Make([ExternallyAppliedSpatialForce()])
        self._inputs = [self.DeclareAbstractInputPort(f"forces_{i}", model) for i in range(num_inputs)]
        self.DeclareAbstractOutputPort("applied_spatial_force", lambda: model.Clone(), self._calc)

    def _calc(self, context: Context, output: AbstractValue) -> None:
        output.set_value([force for port in self._inputs for force in port.Eval(context)])
