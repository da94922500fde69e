"""The full Drake touch world, stepped a little at a time while a scripted user and commands act on it.

``LiveArm`` builds the arm + pad + finger world with a MotionPlanner as the
arm's reference, an arm-touch source that takes new touches as it runs, and a
recorder that collects the robot's samples at the sample rate. ``advance``
runs it to a time and hands back the samples recorded on the way; between
calls the caller may schedule strokes (``draw``), hand touches (``touch``) and
motions (``planner``).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, LeafSystem

from digitact.clients.simulation.arm import (
    AddArm,
    ArmSimulationConfig,
    FingerSetup,
    PrepareArmContext,
    hold_trajectory,
    reflected_inertia,
)
from digitact.clients.simulation.arm_touch import ArmTouch
from digitact.clients.simulation.finger import FingerConfig, FingerScript
from digitact.clients.simulation.motion import MotionPlanner, MotionReference
from digitact.clients.simulation.writers import StrokePlan
from digitact.service.models import NUM_JOINTS

__all__ = ["LiveArm", "LiveSamples"]

# Before a motion starts the finger rises out of the pad's way [s].
PARK_LEAD_S = 0.4


@dataclass(frozen=True)
class LiveSamples:
    """Samples recorded by one ``advance``: t (n,), q, v, tau_measured (n, 7)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau_measured: np.ndarray


class SampleRecorder(LeafSystem):
    """Keeps the arm's state and link-side joint torques at the sample rate until ``drain`` takes them.

    .. code-block:: yaml

        name: SampleRecorder
        input_ports:
        - state          # [q; v] (14,)
        - tau_drive      # (7,) N·m, the drives' torques
        - acceleration   # (7,) rad/s², the plant's generalized acceleration (of the step just ended)

    The link-side sensors read τ_drive − B q̈ (``arm.link_side_torque``), and the acceleration of
    the step that starts at a sample is known one sample later: each sample is handed out once the
    next one is recorded (1 ms later at 1 kHz). Samples must be the plant's time steps.
    """

    def __init__(self, rate_hz: float, reflected: np.ndarray) -> None:
        super().__init__()
        self.state_input = self.DeclareVectorInputPort("state", 2 * NUM_JOINTS)
        self.tau_input = self.DeclareVectorInputPort("tau_drive", NUM_JOINTS)
        self.acceleration_input = self.DeclareVectorInputPort("acceleration", NUM_JOINTS)
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._record)
        self._reflected = np.asarray(reflected, float)
        self._pending: np.ndarray | None = None  # the last sample, waiting for its step's acceleration
        self._rows: list[np.ndarray] = []

    def _record(self, context: Context) -> EventStatus:
        row = np.concatenate([[context.get_time()], self.state_input.Eval(context), self.tau_input.Eval(context)])
        if self._pending is not None:
            # The acceleration now on the port is that of the step from the pending sample to this one.
            self._pending[1 + 2 * NUM_JOINTS :] -= self._reflected * self.acceleration_input.Eval(context)
            self._rows.append(self._pending)
        self._pending = row
        return EventStatus.Succeeded()

    def drain(self) -> LiveSamples:
        rows = np.asarray(self._rows).reshape(-1, 1 + 3 * NUM_JOINTS)
        self._rows = []
        n = NUM_JOINTS
        return LiveSamples(rows[:, 0], rows[:, 1 : 1 + n], rows[:, 1 + n : 1 + 2 * n], rows[:, 1 + 2 * n :])


class LiveArm:
    """The touch world run step by step; see the module docstring."""

    def __init__(
        self,
        q_start: np.ndarray,
        *,
        config: ArmSimulationConfig | None = None,
        finger_config: FingerConfig | None = None,
        meshcat=None,
        realtime_rate: float = 0.0,
        planner=None,
    ) -> None:
        """``planner``: what the arm's controller tracks, anything with ``desired(t) -> (q_d, v_d)``
        (default: a MotionPlanner holding ``q_start``)."""
        self.config = config or ArmSimulationConfig()
        desired = hold_trajectory(q_start)
        self.planner = planner if planner is not None else MotionPlanner(q_start)
        self.script = FingerScript()
        builder = DiagramBuilder()
        self.systems = AddArm(
            builder,
            desired=desired,
            finger=FingerSetup(self.script, finger_config or FingerConfig()),
            arm_touches=[],
            config=self.config,
            reference=MotionReference(self.planner),
        )
        plant = self.systems.plant
        if abs(self.config.sample_rate_hz * self.config.time_step_s - 1.0) > 1e-9:
            raise ValueError("LiveArm records one sample per plant step: sample_rate_hz must be 1 / time_step_s")
        self.recorder = builder.AddNamedSystem(
            "recorder", SampleRecorder(self.config.sample_rate_hz, reflected_inertia(plant))
        )
        iiwa = plant.GetModelInstanceByName("iiwa")
        builder.Connect(plant.get_state_output_port(iiwa), self.recorder.state_input)
        builder.Connect(self.systems.controller.actuation_output, self.recorder.tau_input)
        builder.Connect(plant.get_generalized_acceleration_output_port(iiwa), self.recorder.acceleration_input)
        if meshcat is not None:
            from digitact.clients.simulation.view import AddTouchView  # only when a view is asked for

            AddTouchView(builder, self.systems, meshcat)
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.set_target_realtime_rate(realtime_rate)
        self.context = self.simulator.get_mutable_context()
        PrepareArmContext(plant, self.context, desired=desired, config=self.config)
        self.simulator.Initialize()

    @property
    def time(self) -> float:
        return self.context.get_time()

    def advance(self, t: float) -> LiveSamples:
        """Runs to ``t`` [s]; returns the samples recorded since the last call."""
        self.simulator.AdvanceTo(t)
        return self.recorder.drain()

    def draw(self, plan: StrokePlan, start_s: float) -> float:
        """Schedules a stroke to touch down at ``start_s``; returns when it lifts off."""
        self.script.add(start_s, plan)
        return start_s + plan.duration

    def touch(self, touches: list[ArmTouch]) -> float:
        """Schedules hand touches on the arm; returns when the last ends."""
        self.systems.arm_touch.add(touches)
        return max(touch.start_s + touch.duration_s for touch in touches)

    def park_finger(self, t: float) -> None:
        """The finger leaves the pad for far above (the arm is about to move)."""
        self.script.park(t)

    def unpark_finger(self, t: float) -> None:
        self.script.unpark(t)
