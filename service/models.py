"""The robot model: registers ``package://digitact_models`` and builds the iiwa + touchpad plant."""

from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (
    LoadModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import Context

from digitact.service.config_files import load_config_file

__all__ = [
    "DEFAULT_DIRECTIVES",
    "NUM_JOINTS",
    "PACKAGE_NAME",
    "PAD_SURFACE_FRAME",
    "AddRobotModel",
    "ApplyRobotModelParameters",
    "ConfigureParser",
    "PayloadConfig",
    "RobotModel",
    "RobotModelConfig",
    "RobotModelInstances",
    "models_dir",
]

PACKAGE_NAME = "digitact_models"
DEFAULT_DIRECTIVES = f"package://{PACKAGE_NAME}/iiwa14_touchpad.dmd.yaml"
NUM_JOINTS = 7
PAD_SURFACE_FRAME = "touchpad_surface"
PAD_BODY = "touchpad"
LINK_NAMES = tuple(f"iiwa_link_{i}" for i in range(NUM_JOINTS + 1))
JOINT_NAMES = tuple(f"iiwa_joint_{i}" for i in range(1, NUM_JOINTS + 1))


def models_dir() -> Path:
    """The folder holding ``package.xml`` and the model files."""
    return Path(str(files("digitact.drake_models")))


def ConfigureParser(parser: Parser) -> Parser:
    """Registers our model package with ``parser`` so ``package://digitact_models/...`` resolves.

    Returns the same parser, for chaining.
    """
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    return parser


@dataclass
class PayloadConfig:
    """A rigid payload (e.g. a gripper) welded to the flange, beside the touchpad."""

    mass_kg: float = 1.0
    """Mass [kg]."""
    com_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.06])
    """Centre of mass [m] in the ``iiwa_flange`` frame."""
    inertia_diag_kg_m2: list[float] = field(default_factory=lambda: [1e-3, 1e-3, 1e-3])
    """Principal moments about the centre of mass [kg m^2], axes along the flange frame."""


@dataclass
class RobotModelConfig:
    """What robot model to build; the same config must be used by the simulator and the estimator."""

    directives: str = DEFAULT_DIRECTIVES
    """Model directives file (a path or a ``package://`` URL)."""
    pad_mass_kg: float = 0.35
    """Mass of the touchpad assembly (plate + printed frame) [kg]."""
    payload: Optional[PayloadConfig] = None  # noqa: UP045 (Drake's YAML loader needs typing.Optional)
    """Optional payload on the flange; None for none."""
    reflected_inertia: bool = False
    """Include each drive's reflected rotor inertia (gear_ratio² · rotor_inertia) in M(q).

    False (default) for link-side torque sensors, as the iiwa's: the rotor sits
    on the other side of the sensor and is not seen in its signal. True when the
    torques are the drives' commanded torques, and for the simulated plant
    itself (its rotors are real: ``ArmSimulationConfig.model``).
    """

    @staticmethod
    def from_yaml(path: str | Path) -> "RobotModelConfig":
        """Loads a config from a YAML file, over the code defaults; ConfigFileError names a bad field."""
        return load_config_file(RobotModelConfig, path)


@dataclass(frozen=True)
class RobotModelInstances:
    """Model instances that AddRobotModel added to a plant."""

    iiwa: ModelInstanceIndex
    touchpad: ModelInstanceIndex


def _resolve(parser: Parser, url: str) -> str:
    return parser.package_map().ResolveUrl(url) if "://" in url else url


def AddRobotModel(plant: MultibodyPlant, *, config: RobotModelConfig) -> RobotModelInstances:
    """Adds the iiwa + touchpad (+ payload) to an unfinalized ``plant``.

    Mass parameters that are not defaults of the model files (pad mass) are
    Drake context parameters: apply them with ApplyRobotModelParameters.
    """
    parser = ConfigureParser(Parser(plant))
    directives = LoadModelDirectives(_resolve(parser, config.directives))
    ProcessModelDirectives(directives, plant, parser)
    iiwa = plant.GetModelInstanceByName("iiwa")
    touchpad = plant.GetModelInstanceByName("touchpad")
    if config.payload is not None:
        payload = config.payload
        if not payload.mass_kg > 0:
            raise ValueError(f"payload.mass_kg must be positive, got {payload.mass_kg}")
        inertia = SpatialInertia(
            payload.mass_kg,
            np.zeros(3),
            UnitInertia(*[m / payload.mass_kg for m in payload.inertia_diag_kg_m2]),
        )
        body = plant.AddRigidBody("payload", touchpad, inertia)
        X_FB = RigidTransform(np.asarray(payload.com_m, float))
        plant.WeldFrames(plant.GetFrameByName("iiwa_flange", iiwa), body.body_frame(), X_FB)
    if not config.reflected_inertia:
        for name in JOINT_NAMES:
            plant.GetJointActuatorByName(name, iiwa).set_default_rotor_inertia(0.0)
    return RobotModelInstances(iiwa=iiwa, touchpad=touchpad)


def ApplyRobotModelParameters(plant: MultibodyPlant, context: Context, *, config: RobotModelConfig) -> None:
    """Writes the config's mass parameters into a plant ``context`` (pad mass, keeping its COM)."""
    if not config.pad_mass_kg > 0:
        raise ValueError(f"pad_mass_kg must be positive, got {config.pad_mass_kg}")
    body = plant.GetBodyByName(PAD_BODY)
    default = body.default_spatial_inertia()
    # Same shape, other mass: the unit inertia (inertia per kg, about the body origin) stays.
    inertia = SpatialInertia(config.pad_mass_kg, default.get_com(), default.get_unit_inertia())
    body.SetSpatialInertiaInBodyFrame(context, inertia)


class RobotModel:
    """A finalized continuous-time plant of our robot, for estimation.

    Holds the handles the estimators need; ``create_context()`` gives a plant
    context with the config's parameters applied.
    """

    def __init__(self, config: RobotModelConfig | None = None) -> None:
        self.config = config or RobotModelConfig()
        self.plant = MultibodyPlant(time_step=0.0)
        self.instances = AddRobotModel(self.plant, config=self.config)
        self.plant.Finalize()
        if self.plant.num_positions() != NUM_JOINTS or self.plant.num_velocities() != NUM_JOINTS:
            raise ValueError(f"expected a {NUM_JOINTS}-joint arm, got {self.plant.num_positions()} positions")
        self.pad_surface_frame = self.plant.GetFrameByName(PAD_SURFACE_FRAME)
        self.world_frame = self.plant.world_frame()
        self.position_lower = self.plant.GetPositionLowerLimits()
        self.position_upper = self.plant.GetPositionUpperLimits()
        self.effort_limits = self.plant.GetEffortUpperLimits()

    def create_context(self) -> Context:
        """A new plant context with this model's parameters applied."""
        context = self.plant.CreateDefaultContext()
        ApplyRobotModelParameters(self.plant, context, config=self.config)
        return context
