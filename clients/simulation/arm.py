"""The simulated world: iiwa + touchpad under joint impedance control, and what touches it.

Optional parts: a known force on the pad (``force_profile``, for validating
the estimator), a finger writing with real contact (``finger``), a hand
touching the arm (``arm_touches``). ``MakeArmDiagram`` assembles the Drake
diagram with loggers; ``simulate_arm`` runs it and returns a robot log (the
project's format) with the ground truth beside it.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, SceneGraph
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from digitact.clients.simulation.arm_touch import ArmTouch, ArmTouchSource, ConcatenateSpatialForces
from digitact.clients.simulation.contact_truth import PadContactMonitor
from digitact.clients.simulation.controllers import DEFAULT_STIFFNESS, JointImpedanceController
from digitact.clients.simulation.finger import AddFinger, FingerConfig, FingerController, FingerHandles, FingerScript
from digitact.clients.simulation.model_error import ApplyModelPerturbation, ModelPerturbation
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
    "FingerSetup",
    "MakeArmDiagram",
    "PrepareArmContext",
    "hold_trajectory",
    "link_side_torque",
    "reflected_inertia",
    "simulate_arm",
]


@dataclass
class ArmSimulationConfig:
    """Settings of the simulated arm."""

    time_step_s: float = 1e-3
    """Discrete time step of the plant [s]."""
    sample_rate_hz: float = 1000.0
    """Rate at which the robot's state and torques are recorded [Hz] (the sensor model resamples later)."""
    stiffness_nm_per_rad: list[float] = field(default_factory=lambda: list(DEFAULT_STIFFNESS))
    """Joint impedance stiffness [N·m/rad]."""
    damping_ratio: float = 1.0
    """Joint impedance damping ratio."""
    model: RobotModelConfig = field(default_factory=lambda: RobotModelConfig(reflected_inertia=True))
    """The robot that is simulated, its drives' rotors included (they are real). The estimator uses
    its own model (by default link-side, without them: the torque sensors do not see the rotors)."""


@dataclass
class FingerSetup:
    """A finger to add: what it draws and how it is built."""

    script: FingerScript
    config: FingerConfig = field(default_factory=FingerConfig)


@dataclass
class ArmSystems:
    """The systems AddArm added."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    controller: JointImpedanceController
    pad_force: PadForceSource | None = None
    finger: FingerHandles | None = None
    finger_controller: FingerController | None = None
    contact_monitor: PadContactMonitor | None = None
    arm_touch: ArmTouchSource | None = None


def reflected_inertia(plant: MultibodyPlant) -> np.ndarray:
    """(7,) each iiwa drive's reflected rotor inertia, gear_ratio² · rotor_inertia [kg m²] (0 without rotors)."""
    iiwa = plant.GetModelInstanceByName("iiwa")
    actuators = [plant.get_joint_actuator(index) for index in plant.GetJointActuatorIndices(iiwa)]
    return np.array([actuator.default_reflected_inertia() for actuator in actuators])


def link_side_torque(tau_drive: np.ndarray, v: np.ndarray, dt: float, reflected: np.ndarray) -> np.ndarray:
    """What link-side joint torque sensors read, (N, 7) [N·m], from the drives' torques (N, 7).

    The sensor sits between the gear and the link: it sees the drive's torque minus what
    accelerates the rotor, τ_J = τ_drive − B q̈ (no gear friction is simulated). q̈ over the
    step that starts at sample k is (v[k+1] − v[k]) / dt, exact for Drake's discrete plant when
    samples are its time steps; the last sample keeps the one before.
    """
    acceleration = np.diff(v, axis=0, append=v[-1:]) / dt
    if len(acceleration) > 1:
        acceleration[-1] = acceleration[-2]
    return tau_drive - acceleration * reflected


def hold_trajectory(q: np.ndarray) -> PiecewisePolynomial:
    """A desired-position trajectory that holds ``q`` forever."""
    return PiecewisePolynomial(np.asarray(q, float).reshape(-1, 1))


def AddArm(
    builder: DiagramBuilder,
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    finger: FingerSetup | None = None,
    arm_touches: list[ArmTouch] | None = None,
    config: ArmSimulationConfig | None = None,
    reference: LeafSystem | None = None,
) -> ArmSystems:
    """Adds the plant, the impedance controller tracking ``desired`` (positions; velocities are its
    derivative) and the optional touching parts to ``builder``, all connected.

    The finger's base is welded where the pad surface is at the start of ``desired``. A
    ``reference`` system (one [q_d; v_d] (14,) output) replaces ``desired`` as what the arm
    tracks, for motions decided while the simulation runs; ``arm_touches`` may then be an
    empty list that grows (ArmTouchSource.add).
    """
    config = config or ArmSimulationConfig()
    if force_profile is not None and finger is not None:
        raise ValueError("give either a known pad force or a finger, not both: each is the pad's ground truth")
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=config.time_step_s, discrete_contact_approximation="lagged", contact_model="point"
        ),
        builder,
    )
    plant.set_name("plant")
    instances = AddRobotModel(plant, config=config.model)
    controller_model = RobotModel(config.model)
    q_start = desired.value(desired.start_time()).ravel()
    finger_handles = None
    if finger is not None:
        context = controller_model.create_context()
        controller_model.plant.SetPositions(context, q_start)
        X_WS = controller_model.plant.CalcRelativeTransform(
            context, controller_model.world_frame, controller_model.pad_surface_frame
        )
        finger_handles = AddFinger(plant, X_WS, config=finger.config)
    plant.Finalize()

    controller = builder.AddNamedSystem(
        "controller",
        JointImpedanceController(
            controller_model,
            q_nominal=q_start,
            stiffness=tuple(config.stiffness_nm_per_rad),
            damping_ratio=config.damping_ratio,
        ),
    )
    if reference is None:
        reference = TrajectorySource(desired, output_derivative_order=1)
    builder.AddNamedSystem("reference", reference)
    builder.Connect(reference.get_output_port(), controller.desired_state_input)
    builder.Connect(plant.get_state_output_port(instances.iiwa), controller.estimated_state_input)
    builder.Connect(controller.actuation_output, plant.get_actuation_input_port(instances.iiwa))
    systems = ArmSystems(plant=plant, scene_graph=scene_graph, controller=controller, finger=finger_handles)

    force_ports = []
    if force_profile is not None:
        systems.pad_force = builder.AddNamedSystem("pad_force", PadForceSource(plant, force_profile))
        builder.Connect(plant.get_body_poses_output_port(), systems.pad_force.body_poses_input)
        force_ports.append(systems.pad_force.spatial_force_output)
    if arm_touches is not None:
        systems.arm_touch = builder.AddNamedSystem("arm_touch", ArmTouchSource(plant, arm_touches))
        builder.Connect(plant.get_body_poses_output_port(), systems.arm_touch.body_poses_input)
        force_ports.append(systems.arm_touch.spatial_force_output)
    if len(force_ports) == 1:
        builder.Connect(force_ports[0], plant.get_applied_spatial_force_input_port())
    elif force_ports:
        join = builder.AddNamedSystem("applied_forces", ConcatenateSpatialForces(len(force_ports)))
        for i, port in enumerate(force_ports):
            builder.Connect(port, join.get_input_port(i))
        builder.Connect(join.get_output_port(), plant.get_applied_spatial_force_input_port())
    if finger is not None:
        systems.finger_controller = builder.AddNamedSystem(
            "finger_controller", FingerController(plant, finger_handles, finger.script, config=finger.config)
        )
        builder.Connect(
            plant.get_state_output_port(finger_handles.instance), systems.finger_controller.finger_state_input
        )
        builder.Connect(
            systems.finger_controller.actuation_output, plant.get_actuation_input_port(finger_handles.instance)
        )
        systems.contact_monitor = builder.AddNamedSystem("pad_contact", PadContactMonitor(plant))
        builder.Connect(plant.get_contact_results_output_port(), systems.contact_monitor.contact_results_input)
        builder.Connect(plant.get_body_poses_output_port(), systems.contact_monitor.body_poses_input)
    return systems


@dataclass
class ArmDiagram:
    """A built arm diagram, its systems, and the loggers by log key."""

    diagram: Diagram
    systems: ArmSystems
    loggers: dict[str, VectorLogSink]

    @property
    def plant(self) -> MultibodyPlant:
        return self.systems.plant


def MakeArmDiagram(
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    finger: FingerSetup | None = None,
    arm_touches: list[ArmTouch] | None = None,
    config: ArmSimulationConfig | None = None,
    meshcat: Meshcat | None = None,
) -> ArmDiagram:
    """The world of AddArm with loggers at the sample rate (and a Meshcat view if given), built."""
    config = config or ArmSimulationConfig()
    builder = DiagramBuilder()
    systems = AddArm(
        builder, desired=desired, force_profile=force_profile, finger=finger, arm_touches=arm_touches, config=config
    )
    period = 1.0 / config.sample_rate_hz
    plant = systems.plant
    iiwa = plant.GetModelInstanceByName("iiwa")
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(iiwa), builder, period),
        # The torque the drives apply; the link-side sensors' reading is worked out from it.
        "tau_drive": LogVectorOutput(systems.controller.actuation_output, builder, period),
    }
    truth = systems.pad_force or systems.contact_monitor
    if truth is not None:
        loggers["wrench_true"] = LogVectorOutput(truth.wrench_output, builder, period)
        loggers["contact_point_true"] = LogVectorOutput(truth.touch_point_output, builder, period)
    if systems.finger_controller is not None:
        loggers["pressing"] = LogVectorOutput(systems.finger_controller.pressing_output, builder, period)
    if systems.arm_touch is not None:
        loggers["arm_touch_true"] = LogVectorOutput(systems.arm_touch.touch_output, builder, period)
    if meshcat is not None:
        from digitact.clients.simulation.view import AddTouchView  # only when a view is asked for

        AddTouchView(builder, systems, meshcat)
    diagram = builder.Build()
    diagram.set_name("arm")
    return ArmDiagram(diagram, systems, loggers)


def PrepareArmContext(
    arm_plant: MultibodyPlant,
    root_context,
    *,
    desired: PiecewisePolynomial,
    config: ArmSimulationConfig | None = None,
    perturbation: ModelPerturbation | None = None,
) -> None:
    """Sets the model's mass parameters (and a model error, if given) and starts the arm at rest at
    the desired start (finger hovering)."""
    config = config or ArmSimulationConfig()
    plant_context = arm_plant.GetMyMutableContextFromRoot(root_context)
    ApplyRobotModelParameters(arm_plant, plant_context, config=config.model)
    if perturbation is not None:
        ApplyModelPerturbation(arm_plant, plant_context, perturbation)
    iiwa = arm_plant.GetModelInstanceByName("iiwa")
    start = desired.start_time()
    arm_plant.SetPositions(plant_context, iiwa, desired.value(start).ravel())
    arm_plant.SetVelocities(plant_context, iiwa, desired.derivative(1).value(start).ravel())
    if arm_plant.HasModelInstanceNamed("finger"):
        finger = arm_plant.GetModelInstanceByName("finger")
        arm_plant.SetPositions(plant_context, finger, [0.0, 0.0, FingerConfig().park_height_m])


def simulate_arm(
    duration_s: float,
    *,
    desired: PiecewisePolynomial,
    force_profile: PadForceProfile | None = None,
    finger: FingerSetup | None = None,
    arm_touches: list[ArmTouch] | None = None,
    config: ArmSimulationConfig | None = None,
    meshcat: Meshcat | None = None,
    realtime_rate: float = 0.0,
    perturbation: ModelPerturbation | None = None,
) -> dict[str, np.ndarray]:
    """Runs the world for ``duration_s`` and returns a robot log at the sample rate.

    ``perturbation``: the simulated robot's masses differ from the model's by this (model error;
    the controller keeps the nominal model, as a real arm's does).

    Keys: ``t`` (N,), ``q``, ``v``, ``tau_measured`` (N, 7) as the log format
    defines them (``tau_measured``: what the iiwa's link-side torque sensors read, without the
    rotors' inertia), ``tau_drive`` (N, 7) the drives' torques (rotors included); with a pad
    force or a finger ``wrench_true`` (N, 6) and
    ``contact_point_true`` (N, 2) (for a known force: what is applied over the
    step starting at each sample; for the finger: Drake's contact results of
    the step ending there); with a finger ``pressing`` (N,); with arm touches
    ``arm_touch_true`` (N, 2) [link, force N].
    """
    arm = MakeArmDiagram(
        desired=desired,
        force_profile=force_profile,
        finger=finger,
        arm_touches=arm_touches,
        config=config,
        meshcat=meshcat,
    )
    simulator = Simulator(arm.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    PrepareArmContext(arm.plant, context, desired=desired, config=config, perturbation=perturbation)
    if meshcat is not None:
        arm.diagram.ForcedPublish(context)
    simulator.AdvanceTo(duration_s)

    logs = {key: logger.FindLog(context) for key, logger in arm.loggers.items()}
    state = logs.pop("state")
    out = {
        "t": state.sample_times().copy(),
        "q": state.data()[:NUM_JOINTS].T.copy(),
        "v": state.data()[NUM_JOINTS:].T.copy(),
    }
    for key, log in logs.items():
        data = log.data().T.copy()
        out[key] = data[:, 0] if data.shape[1] == 1 else data
    period = 1.0 / (config or ArmSimulationConfig()).sample_rate_hz
    out["tau_measured"] = link_side_torque(out["tau_drive"], out["v"], period, reflected_inertia(arm.plant))
    return out
