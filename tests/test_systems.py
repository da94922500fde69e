"""The estimators as Drake systems: fixed-input checks, then a diagram with the simulated arm."""

import numpy as np
import pytest
from conftest import drake_generalized_force
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput
from test_wrench_fit import pad_press

from digitact.clients.simulation.arm import AddArm, PrepareArmContext, hold_trajectory
from digitact.clients.simulation.scenarios import contact_window
from digitact.service.estimation.accuracy import wrench_accuracy
from digitact.service.estimation.estimator import EstimatorConfig
from digitact.service.estimation.isolation import PAD_CONTACT
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.estimation.split_observer import SplitObserver
from digitact.service.estimation.systems import (
    AddContactEstimator,
    MomentumObserverSystem,
    PadWrenchSystem,
    SplitObserverSystem,
)
from digitact.service.models import RobotModel, RobotModelConfig

Q = np.array([0.2, 0.5, -0.2, -1.5, 0.2, 0.7, 0.9])


def test_ports_are_named(model):
    observer = MomentumObserverSystem(model, period_s=1e-3)
    assert [observer.get_input_port(i).get_name() for i in range(3)] == ["q", "v", "tau_measured"]
    assert observer.get_output_port(0).get_name() == "tau_external"
    wrench = PadWrenchSystem(model)
    assert [wrench.get_output_port(i).get_name() for i in range(4)] == ["F_pad", "p_PC", "fit_residual", "contact_link"]


def test_observer_system_converges_to_a_static_load(model):
    tau_ext = drake_generalized_force(model, Q, "touchpad", [0.01, 0.0, 0.02], [0.0, 1.0, 3.0])
    context_plant = model.create_context()
    model.plant.SetPositions(context_plant, Q)
    tau = -model.plant.CalcGravityGeneralizedForces(context_plant) - tau_ext
    system = MomentumObserverSystem(model, period_s=1e-3)
    context = system.CreateDefaultContext()
    system.q_input.FixValue(context, Q)
    system.v_input.FixValue(context, np.zeros(7))
    system.tau_measured_input.FixValue(context, tau)
    np.testing.assert_allclose(system.tau_external_output.Eval(context), 0.0)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.1)
    np.testing.assert_allclose(system.tau_external_output.Eval(context), tau_ext, rtol=1e-6, atol=1e-9)


def test_pad_wrench_system_with_fixed_inputs(model):
    force = np.array([0.4, -0.3, -2.5])
    tau, wrench_true, _ = pad_press(model, Q, (0.03, -0.01), force)
    system = PadWrenchSystem(model)
    context = system.CreateDefaultContext()
    system.q_input.FixValue(context, Q)
    system.tau_external_input.FixValue(context, tau)
    np.testing.assert_allclose(system.F_pad_output.Eval(context), wrench_true, atol=1e-9)
    np.testing.assert_allclose(system.p_PC_output.Eval(context), [0.03, -0.01], atol=1e-9)
    assert system.fit_residual_output.Eval(context)[0] < 1e-9
    assert system.contact_link_output.Eval(context)[0] == PAD_CONTACT


@pytest.mark.parametrize(("method", "bound"), [("momentum", 0.03), ("split", 0.05)])
def test_estimator_systems_in_a_diagram_with_the_simulated_arm(q_home, stroke_profile, method, bound):
    """The drives' torques go straight in, so the estimator's model has the rotors too. The split
    system keeps its configured 30 Hz (no learning in a periodic system): a little more lag."""
    model = RobotModel(RobotModelConfig(reflected_inertia=True))
    builder = DiagramBuilder()
    desired = hold_trajectory(q_home)
    arm = AddArm(builder, desired=desired, force_profile=stroke_profile)
    config = EstimatorConfig(observer=MomentumObserverConfig(method=method))
    observer, wrench = AddContactEstimator(builder, model, period_s=1e-3, config=config)
    assert isinstance(observer, MomentumObserverSystem if method == "momentum" else SplitObserverSystem)
    split = builder.AddSystem(Demultiplexer([7, 7]))
    builder.Connect(arm.plant.get_state_output_port(), split.get_input_port())
    builder.Connect(split.get_output_port(0), observer.q_input)
    builder.Connect(split.get_output_port(0), wrench.q_input)
    builder.Connect(split.get_output_port(1), observer.v_input)
    builder.Connect(arm.controller.actuation_output, observer.tau_measured_input)
    estimate_log = LogVectorOutput(wrench.F_pad_output, builder, 1e-3)
    point_log = LogVectorOutput(wrench.p_PC_output, builder, 1e-3)
    truth_log = LogVectorOutput(arm.pad_force.wrench_output, builder, 1e-3)
    truth_point_log = LogVectorOutput(arm.pad_force.touch_point_output, builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    PrepareArmContext(arm.plant, simulator.get_mutable_context(), desired=desired)
    simulator.AdvanceTo(stroke_profile.start_s + stroke_profile.duration_s + 0.1)
    context = simulator.get_context()
    t = estimate_log.FindLog(context).sample_times()
    accuracy = wrench_accuracy(
        estimate_log.FindLog(context).data().T,
        point_log.FindLog(context).data().T,
        truth_log.FindLog(context).data().T,
        truth_point_log.FindLog(context).data().T,
        contact_window(t, stroke_profile),
    )
    assert accuracy.force_relative < bound, accuracy
    assert accuracy.moment_relative < bound, accuracy
    assert accuracy.touch_point_rms_error_mm < 2.0, accuracy


def test_split_system_is_the_plain_estimator_sample_by_sample(model, stroke_log):
    """The system only keeps the plain SplitObserver's memory in its context: same numbers."""
    config = MomentumObserverConfig(method="split", adapt_bandwidth=False)
    system = SplitObserverSystem(model, period_s=1e-3, config=config)
    context = system.CreateDefaultContext()
    plain = SplitObserver(model, config)
    n = 600
    outputs, expected = [], []
    for k in range(n):
        context.SetTime(stroke_log["t"][k])
        system.q_input.FixValue(context, stroke_log["q"][k])
        system.tau_measured_input.FixValue(context, stroke_log["tau_measured"][k])
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update.get_vector().get_value())
        outputs.append(system.tau_external_output.Eval(context).copy())
        expected.append(plain.update(stroke_log["t"][k], stroke_log["q"][k], None, stroke_log["tau_measured"][k]))
    np.testing.assert_allclose(np.array(outputs), np.array(expected), rtol=1e-12, atol=1e-12)
    assert np.abs(np.array(expected)[350:]).max() > 0.5  # the stroke is on by then
