"""A fingertip that writes on the pad with real contact: bodies, joints and its controller.

The finger is an 8 mm sphere on three prismatic joints whose axes are the
pad surface's x, y (tangential) and z (normal) at the arm's writing pose, so
it always approaches along the pad's normal. Its controller follows a
``FingerScript``: while a stroke is on, the normal axis is driven by force
(the writer's press, plus damping) and the tangential axes by position (the
writer's path); between strokes it hovers above the pad by position. Driving
the normal by force keeps the pressure independent of contact stiffness, as
a person's does.
"""

import bisect
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import ProximityProperties, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PrismaticJoint, SpatialInertia, UnitInertia
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from digitact.clients.simulation.writers import StrokePlan

__all__ = ["AddFinger", "FingerConfig", "FingerController", "FingerHandles", "FingerScript", "finger_friction_for"]

PAD_FRICTION = 1.0  # the plate's own coefficient (drake_models/touchpad.sdf)


@dataclass
class FingerConfig:
    """The simulated fingertip and how it is driven."""

    radius_m: float = 0.008
    """Fingertip sphere radius [m]."""
    friction: float = 0.45
    """Coulomb coefficient of fingertip on acrylic (people: about 0.3–0.6)."""
    stiffness_n_per_m: float = 3000.0
    """Point-contact stiffness of the fingertip pad [N/m] (soft tissue: 5 N press ≈ 1.7 mm)."""
    dissipation_s_per_m: float = 5.0
    """Hunt–Crossley dissipation of the fingertip [s/m]."""
    mass_kg: float = 0.05
    """Mass of each of the three moving parts (carriage x, carriage y, tip) [kg]."""
    tangential_stiffness_n_per_m: float = 3000.0
    """Position gain along the pad [N/m]: friction shows as a lag of μ·Fn / this."""
    normal_damping_n_s_per_m: float = 25.0
    """Damping of the force-driven normal axis [N·s/m]."""
    hover_height_m: float = 0.02
    """Height of the fingertip's surface above the pad between strokes [m]."""
    approach_s: float = 0.15
    """Time to descend from hover to the surface before a stroke, and to rise after [s]."""
    park_height_m: float = 0.25
    """Height above the pad while parked (the arm moving) [m]."""


def finger_friction_for(pair_friction: float) -> float:
    """The fingertip's own coefficient that makes the pad–finger pair's combined coefficient ``pair_friction``.

    Drake combines two surfaces' coefficients as 2ab/(a + b).
    """
    if not 0.0 < pair_friction < 2.0 * PAD_FRICTION:
        raise ValueError(f"friction must be in (0, {2 * PAD_FRICTION}), got {pair_friction}")
    return pair_friction * PAD_FRICTION / (2.0 * PAD_FRICTION - pair_friction)


@dataclass(frozen=True)
class FingerHandles:
    """What AddFinger added."""

    instance: ModelInstanceIndex
    joints: tuple[PrismaticJoint, PrismaticJoint, PrismaticJoint]
    X_WF: RigidTransform
    """Pose of the finger's base frame (the pad surface at the writing pose) in the world."""


def AddFinger(plant: MultibodyPlant, X_WF: RigidTransform, *, config: FingerConfig) -> FingerHandles:
    """Adds the finger to an unfinalized ``plant``, its base welded to the world at ``X_WF``.

    Call after the plant has been registered with a SceneGraph (the tip has contact geometry).
    """
    instance = plant.AddModelInstance("finger")
    m = config.mass_kg
    small = SpatialInertia(m, np.zeros(3), UnitInertia.SolidSphere(0.01))
    base = plant.AddRigidBody("finger_base", instance, SpatialInertia(m, np.zeros(3), UnitInertia.SolidSphere(0.01)))
    carriage_x = plant.AddRigidBody("finger_carriage_x", instance, small)
    carriage_y = plant.AddRigidBody("finger_carriage_y", instance, small)
    tip = plant.AddRigidBody(
        "fingertip", instance, SpatialInertia(m, np.zeros(3), UnitInertia.SolidSphere(config.radius_m))
    )
    plant.WeldFrames(plant.world_frame(), base.body_frame(), X_WF)
    joints = []
    for name, parent, child, axis in (
        ("finger_x", base, carriage_x, [1.0, 0.0, 0.0]),
        ("finger_y", carriage_x, carriage_y, [0.0, 1.0, 0.0]),
        ("finger_z", carriage_y, tip, [0.0, 0.0, 1.0]),
    ):
        joint = plant.AddJoint(PrismaticJoint(name, parent.body_frame(), child.body_frame(), axis))
        plant.AddJointActuator(f"{name}_actuator", joint)
        joints.append(joint)
    properties = ProximityProperties()
    properties.AddProperty("material", "point_contact_stiffness", config.stiffness_n_per_m)
    properties.AddProperty("material", "hunt_crossley_dissipation", config.dissipation_s_per_m)
    mu = finger_friction_for(config.friction)
    properties.AddProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
    plant.RegisterCollisionGeometry(tip, RigidTransform(), Sphere(config.radius_m), "fingertip", properties)
    plant.RegisterVisualGeometry(tip, RigidTransform(), Sphere(config.radius_m), "fingertip", [0.95, 0.75, 0.6, 1.0])
    return FingerHandles(instance=instance, joints=tuple(joints), X_WF=X_WF)


@dataclass(frozen=True)
class _ScheduledStroke:
    start_s: float
    plan: StrokePlan

    @property
    def end_s(self) -> float:
        return self.start_s + self.plan.duration


class FingerScript:
    """When the finger draws which stroke, and when it parks well away (while the arm moves).

    Between strokes it hovers above the next start point; after a stroke it
    first rises straight up, so lift-off drags nothing across the pad.
    """

    def __init__(self, strokes: list[tuple[float, StrokePlan]] | None = None) -> None:
        self._strokes: list[_ScheduledStroke] = []
        self._parks: list[tuple[float, float]] = []
        for start, plan in strokes or []:
            self.add(start, plan)

    def add(self, start_s: float, plan: StrokePlan) -> None:
        """Schedules ``plan`` to touch down at ``start_s``; strokes come in order and may not overlap."""
        if self._strokes and start_s < self._strokes[-1].end_s:
            raise ValueError(f"stroke at {start_s:.3f} s overlaps the one ending {self._strokes[-1].end_s:.3f} s")
        self._strokes.append(_ScheduledStroke(start_s, plan))

    def park(self, start_s: float, end_s: float = float("inf")) -> None:
        """Keeps the finger parked far from the pad from ``start_s`` to ``end_s`` (open-ended: until unpark)."""
        self._parks.append((start_s, end_s))

    def unpark(self, t: float) -> None:
        """Ends every park still open at ``t``."""
        self._parks = [(start, min(end, t)) for start, end in self._parks]

    @property
    def strokes(self) -> list[tuple[float, StrokePlan]]:
        """(touch-down time, plan) of every scheduled stroke."""
        return [(s.start_s, s.plan) for s in self._strokes]

    def parked(self, t: float) -> bool:
        """Whether the finger is parked at ``t``."""
        return any(start <= t <= end for start, end in self._parks)

    def at(self, t: float):
        """(the last stroke that started at or before ``t`` or None, the next one or None)."""
        starts = [s.start_s for s in self._strokes]
        i = bisect.bisect_right(starts, t) - 1
        last = self._strokes[i] if i >= 0 else None
        following = self._strokes[i + 1] if i + 1 < len(self._strokes) else None
        return last, following


def _interp_plan(plan: StrokePlan, tau: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(point (2,), velocity (2,), press) of ``plan`` at ``tau`` s after touch-down."""
    t = plan.t
    k = min(max(int(np.searchsorted(t, tau)) - 1, 0), len(t) - 2)
    w = (tau - t[k]) / (t[k + 1] - t[k])
    w = min(max(w, 0.0), 1.0)
    point = (1 - w) * plan.point[k] + w * plan.point[k + 1]
    velocity = (plan.point[k + 1] - plan.point[k]) / (t[k + 1] - t[k])
    press = (1 - w) * plan.press[k] + w * plan.press[k + 1]
    return point, velocity, float(press)


class FingerController(LeafSystem):
    """Drives the finger through its FingerScript.

    .. code-block:: yaml

        name: FingerController
        input_ports:
        - finger_state   # [x, y, z, ẋ, ẏ, ż] of the finger joints (m, m/s), in the finger base frame
        output_ports:
        - actuation      # forces on the three joints [N]
        - pressing       # (1,) 1 while a stroke is on, else 0

    Gravity on the finger is compensated exactly (its joints are fixed in the world).
    """

    def __init__(self, plant: MultibodyPlant, finger: FingerHandles, script: FingerScript, *, config: FingerConfig):
        super().__init__()
        self._script = script
        self._config = config
        # Gravity along each (world-fixed) joint axis: what the actuators must hold.
        context = plant.CreateDefaultContext()
        gravity = plant.CalcGravityGeneralizedForces(context)
        self._gravity = np.array([gravity[j.velocity_start()] for j in finger.joints])
        masses = np.array([3.0, 2.0, 1.0]) * config.mass_kg  # what each axis carries
        self._kp = config.tangential_stiffness_n_per_m
        self._kd_xy = 2.0 * np.sqrt(self._kp * masses[:2])
        self._kp_z = self._kp
        self._kd_z = 2.0 * np.sqrt(self._kp_z * masses[2])
        self.finger_state_input = self.DeclareVectorInputPort("finger_state", 6)
        self.actuation_output = self.DeclareVectorOutputPort("actuation", 3, self._calc_actuation)
        self.pressing_output = self.DeclareVectorOutputPort("pressing", 1, self._calc_pressing)

    def _hover_target(self, t: float, last, following) -> tuple[np.ndarray, float]:
        """Where to hold the tip between strokes: straight up after one, down onto the next start."""
        config = self._config
        contact_z = config.radius_m - 0.0002  # a light touch, so force control takes over in contact
        hover_z = config.radius_m + (config.park_height_m if self._script.parked(t) else config.hover_height_m)
        if last is not None and t - last.end_s < config.approach_s:
            s = _smoothstep((t - last.end_s) / config.approach_s)
            return last.plan.point[-1], contact_z + (hover_z - contact_z) * s
        if following is None:
            return np.zeros(2), hover_z
        lead = following.start_s - t
        if lead < config.approach_s:
            s = _smoothstep(1.0 - max(lead, 0.0) / config.approach_s)
            return following.plan.point[0], hover_z + (contact_z - hover_z) * s
        return following.plan.point[0], hover_z

    def _calc_actuation(self, context: Context, output: BasicVector) -> None:
        x = self.finger_state_input.Eval(context)
        t = context.get_time()
        last, following = self._script.at(t)
        u = -self._gravity.copy()
        if last is not None and t <= last.end_s:
            point, velocity, press = _interp_plan(last.plan, t - last.start_s)
            u[:2] += self._kp * (point - x[:2]) + self._kd_xy * (velocity - x[3:5])
            u[2] += -press - self._config.normal_damping_n_s_per_m * x[5]
        else:
            xy, z = self._hover_target(t, last, following)
            u[:2] += self._kp * (xy - x[:2]) - self._kd_xy * x[3:5]
            u[2] += self._kp_z * (z - x[2]) - self._kd_z * x[5]
        output.SetFromVector(u)

    def _calc_pressing(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        last, _ = self._script.at(t)
        output.SetFromVector([1.0 if last is not None and t <= last.end_s else 0.0])


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)
