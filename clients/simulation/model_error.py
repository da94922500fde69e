"""Model error: the simulated robot is not quite the robot the estimator believes in.

A real arm's masses are known to a few percent and a touchpad assembly's to
less; the estimator keeps the nominal model (``RobotModel()``), the simulated
plant gets a ``ModelPerturbation`` drawn from a ``ModelErrorConfig``: every
link's mass scaled, the pad's mass scaled and its centre of mass moved.
At a held pose this is a constant torque offset (the baseline's job); while
the arm moves it is a slowly changing error that no estimator can remove.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Context

from digitact.service.models import NUM_JOINTS, PAD_BODY

__all__ = ["ApplyModelPerturbation", "ModelErrorConfig", "ModelPerturbation", "draw_perturbation"]


@dataclass
class ModelErrorConfig:
    """How far the simulated robot is from the nominal model; each draw is uniform within ±."""

    link_mass_fraction: float = 0.03
    """Each link's mass (and inertia) is scaled by 1 ± up to this [-]: a manufacturer's CAD masses
    against the real arm (identification papers find errors of a few percent)."""
    pad_mass_fraction: float = 0.10
    """The touchpad assembly's mass is scaled by 1 ± up to this [-]: plate, printed frame and
    screws are weighed roughly, if at all."""
    pad_com_m: float = 0.005
    """The pad's centre of mass moves by up to this along each axis [m] (an off-centre frame)."""

    def __post_init__(self) -> None:
        for name in ("link_mass_fraction", "pad_mass_fraction", "pad_com_m"):
            value = getattr(self, name)
            if not 0 <= value < (1.0 if name.endswith("fraction") else 0.05):
                raise ValueError(f"{name} must be ≥ 0 and small, got {value!r}")


@dataclass(frozen=True)
class ModelPerturbation:
    """One draw: what the simulated plant differs by."""

    link_mass_scale: tuple[float, ...] = field(default_factory=lambda: (1.0,) * NUM_JOINTS)
    """Scale of iiwa_link_1..7's spatial inertia."""
    pad_mass_scale: float = 1.0
    """Scale of the pad's mass (its inertia about its centre of mass scales with it)."""
    pad_com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Shift of the pad's centre of mass, in the pad's body frame [m]."""

    def as_array(self) -> np.ndarray:
        """(11,) [7 link scales, pad mass scale, 3 com offsets], for a log file."""
        return np.array([*self.link_mass_scale, self.pad_mass_scale, *self.pad_com_offset_m])


def draw_perturbation(config: ModelErrorConfig, rng: np.random.Generator) -> ModelPerturbation:
    """A random perturbation within ``config``'s bounds (uniform), from ``rng``."""
    links = 1.0 + rng.uniform(-1.0, 1.0, size=NUM_JOINTS) * config.link_mass_fraction
    pad = 1.0 + rng.uniform(-1.0, 1.0) * config.pad_mass_fraction
    com = rng.uniform(-1.0, 1.0, size=3) * config.pad_com_m
    return ModelPerturbation(tuple(map(float, links)), float(pad), tuple(map(float, com)))


def ApplyModelPerturbation(plant: MultibodyPlant, context: Context, perturbation: ModelPerturbation) -> None:
    """Writes ``perturbation`` over the spatial inertias in a plant ``context`` (after
    ``ApplyRobotModelParameters``, which sets the nominal pad mass)."""
    for j, scale in enumerate(perturbation.link_mass_scale, start=1):
        body = plant.GetBodyByName(f"iiwa_link_{j}")
        inertia = body.CalcSpatialInertiaInBodyFrame(context)
        body.SetSpatialInertiaInBodyFrame(
            context, SpatialInertia(scale * inertia.get_mass(), inertia.get_com(), inertia.get_unit_inertia())
        )
    pad = plant.GetBodyByName(PAD_BODY)
    inertia = pad.CalcSpatialInertiaInBodyFrame(context)
    mass, com = inertia.get_mass(), inertia.get_com()
    # The inertia about the centre of mass keeps its shape and scales with the mass; then it moves.
    central = inertia.Shift(com).CalcRotationalInertia()
    new_mass = perturbation.pad_mass_scale * mass
    pad.SetSpatialInertiaInBodyFrame(
        context,
        SpatialInertia.MakeFromCentralInertia(
            new_mass, com + np.asarray(perturbation.pad_com_offset_m), central * perturbation.pad_mass_scale
        ),
    )
