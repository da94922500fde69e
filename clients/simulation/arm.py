"""The simulated arm: iiwa + touchpad under joint impedance control, with an optional known pad force.

``MakeArmDiagram`` assembles the Drake diagram; ``simulate_arm`` runs it and
returns a robot log (the project's format) with the applied ground truth.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from digitact.clients.simulation.controllers import DEFAULT_STIFFNESS, JointImpedanceController
from digitact.clients.simulation.pad_force import PadForceProfile, PadForceSource
from digitact.service.models import (
    NUM_JOINTS,
    AddRobotModel,
    ApplyRobotModelParameters,
    RobotModel,
    RobotModelConfig,
)

__all__ = [
    "AddArm",
    "ArmDiagram",
    "ArmSimulationConfig",
    "ArmSystems",
    "MakeArmDiagram",
    "PrepareArmContext",
    "hold_trajectory",
    "simulate_arm",
]


@dataclass
class ArmSimulationConfig:
    """Settings of the simulated arm."""

    time_step_s: float = 1e-3
    """Discrete time step of the plant [s]."""
    sample_rate_hz: float = 1000.0
    """Rate at which the robot's state and torques are recorded [Hz]."""
    stiffness_nm_per_rad: list[float] = field(default_factory=lambda: list(DEFAULT_STIFFNESS))
    """Joint impedance stiffness [N·m/rad]."""
    damping_ratio: float = 1.0
    """Joint impedance damping ratio."""
    model: RobotModelConfig = field(default_factory=RobotModelConfig)
    """The robot that is simulated (the estimator may use another, to study model error)."""


@dataclass
class ArmDiagram:
    """A built arm diagram and the handles to read it."""

    diagram: Diagram
    plant: MultibodyPlant
    state_log: VectorLogSink
    torque_log: VectorLogSink
    wrench_log: VectorLogSink | None
    touch_point_log: VectorLogSink | None


def hold_trajectory(q: np.ndarray) -> PiecewisePolynomial:
    """A desired-position trajectory that holds ``q`` forever."""
    return PiecewisePolynomial(np.asarray(q, float).reshape(-1, 1))


@dataclass
class ArmSystems:
    """The systems AddArm added."""

    plant: MultibodyPlant
    controller: JointImpedanceController
    pad_force: PadForceSource | None


def AddArm(
    builder: DiagramBuilder,
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    config: ArmSimulationConfig | None = None,
) -> ArmSystems:
    """Adds plant + impedance controller tracking ``desired`` (positions; velocities are its derivative)
    + an optional PadForceSource to ``builder``, all connected."""
    config = config or ArmSimulationConfig()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=config.time_step_s, discrete_contact_approximation="lagged"), builder
    )
    plant.set_name("plant")
    AddRobotModel(plant, config=config.model)
    plant.Finalize()

    controller_model = RobotModel(config.model)
    q_nominal = desired.value(desired.start_time()).ravel()
    controller = builder.AddNamedSystem(
        "controller",
        JointImpedanceController(
            controller_model,
            q_nominal=q_nominal,
            stiffness=tuple(config.stiffness_nm_per_rad),
            damping_ratio=config.damping_ratio,
        ),
    )
    reference = builder.AddNamedSystem("reference", TrajectorySource(desired, output_derivative_order=1))
    builder.Connect(reference.get_output_port(), controller.desired_state_input)
    builder.Connect(plant.get_state_output_port(), controller.estimated_state_input)
    builder.Connect(controller.actuation_output, plant.get_actuation_input_port())
    source = None
    if force_profile is not None:
        source = builder.AddNamedSystem("pad_force", PadForceSource(plant, force_profile))
        builder.Connect(plant.get_body_poses_output_port(), source.body_poses_input)
        builder.Connect(source.spatial_force_output, plant.get_applied_spatial_force_input_port())
    return ArmSystems(plant, controller, source)


def MakeArmDiagram(
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    config: ArmSimulationConfig | None = None,
) -> ArmDiagram:
    """The arm of AddArm with loggers at the sample rate, built into a diagram."""
    config = config or ArmSimulationConfig()
    builder = DiagramBuilder()
    arm = AddArm(builder, desired=desired, force_profile=force_profile, config=config)
    period = 1.0 / config.sample_rate_hz
    state_log = LogVectorOutput(arm.plant.get_state_output_port(), builder, period)
    # The torque the drives apply is what the robot's sensors would report.
    torque_log = LogVectorOutput(arm.controller.actuation_output, builder, period)
    wrench_log = touch_point_log = None
    if arm.pad_force is not None:
        wrench_log = LogVectorOutput(arm.pad_force.wrench_output, builder, period)
        touch_point_log = LogVectorOutput(arm.pad_force.touch_point_output, builder, period)
    diagram = builder.Build()
    diagram.set_name("arm")
    return ArmDiagram(diagram, arm.plant, state_log, torque_log, wrench_log, touch_point_log)


def PrepareArmContext(
    arm_plant: MultibodyPlant, root_context, *, desired: PiecewisePolynomial, config: ArmSimulationConfig | None = None
) -> None:
    """Sets the model's mass parameters and starts the arm at rest at the desired start."""
    config = config or ArmSimulationConfig()
    plant_context = arm_plant.GetMyMutableContextFromRoot(root_context)
    ApplyRobotModelParameters(arm_plant, plant_context, config=config.model)
    start = desired.start_time()
    arm_plant.SetPositions(plant_context, desired.value(start).ravel())
    arm_plant.SetVelocities(plant_context, desired.derivative(1).value(start).ravel())


def simulate_arm(
    duration_s: float,
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    config: ArmSimulationConfig | None = None,
) -> dict[str, np.ndarray]:
    """Runs the arm for ``duration_s`` from rest at the desired start and returns a robot log.

    Keys: ``t`` (N,), ``q``, ``v``, ``tau_measured`` (N, 7) as the log format
    defines them, and when a force is applied ``wrench_true`` (N, 6) and
    ``contact_point_true`` (N, 2): what Drake applied over the step that
    starts at each sample.
    """
    arm = MakeArmDiagram(desired=desired, force_profile=force_profile, config=config)
    simulator = Simulator(arm.diagram)
    context = simulator.get_mutable_context()
    PrepareArmContext(arm.plant, context, desired=desired, config=config)
    simulator.AdvanceTo(duration_s)

    state = arm.state_log.FindLog(context)
    torque = arm.torque_log.FindLog(context)
    log = {
        "t": state.sample_times().copy(),
        "q": state.data()[:NUM_JOINTS].T.copy(),
        "v": state.data()[NUM_JOINTS:].T.copy(),
        "tau_measured": torque.data().T.copy(),
    }
    if arm.wrench_log is not None and arm.touch_point_log is not None:
        log["wrench_true"] = arm.wrench_log.FindLog(context).data().T.copy()
        log["contact_point_true"] = arm.touch_point_log.FindLog(context).data().T.copy()
    return log
