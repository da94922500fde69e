"""The estimators as Drake systems with named ports, for use inside diagrams.

The math is the plain modules' (observer, wrench, isolation); these classes
only wire it to ports and keep the observer's memory in the context's
discrete state, so a context can be cloned, saved and restored as usual.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, DiscreteValues, LeafSystem

from digitact.service.estimation.estimator import EstimatorConfig
from digitact.service.estimation.isolation import isolate_contact
from digitact.service.estimation.observer import MomentumObserverConfig, momentum_innovation, smoothing_factor
from digitact.service.estimation.split_observer import SplitObserver
from digitact.service.estimation.wrench import PadWrenchSolver, touch_point_from_wrench
from digitact.service.models import NUM_JOINTS, RobotModel

__all__ = ["AddContactEstimator", "MomentumObserverSystem", "PadWrenchSystem", "SplitObserverSystem"]

N = NUM_JOINTS
# Discrete state layout of MomentumObserverSystem.
_R = slice(0, N)  # τ̂_ext
_V = slice(N, 2 * N)  # previous v
_H = slice(2 * N, 3 * N)  # previous h = C v − τ − τ_g
_M = slice(3 * N, 3 * N + N * N)  # previous M, row-major
_STARTED = 3 * N + N * N  # 1.0 once a first sample was taken
_STATE_SIZE = _STARTED + 1


def _declare_observer_ports(system: LeafSystem, state_size: int, period_s: float) -> None:
    """The ports every observer system has (``q``, ``v``, ``tau_measured`` in; ``tau_external`` out, from
    the discrete state), its state of ``state_size`` and its periodic update (``system._update``)."""
    system.q_input = system.DeclareVectorInputPort("q", N)
    system.v_input = system.DeclareVectorInputPort("v", N)
    system.tau_measured_input = system.DeclareVectorInputPort("tau_measured", N)
    state = system.DeclareDiscreteState(state_size)
    system.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, system._update)
    system.tau_external_output = system.DeclareVectorOutputPort(
        "tau_external", N, system._calc_tau_external, prerequisites_of_calc={system.discrete_state_ticket(state)}
    )
    system._state_index = state


class MomentumObserverSystem(LeafSystem):
    """The momentum observer, sampled every ``period_s``.

    .. code-block:: yaml

        name: MomentumObserverSystem
        input_ports:
        - q              # (7,) rad
        - v              # (7,) rad/s
        - tau_measured   # (7,) N·m, Drake's actuation sign
        output_ports:
        - tau_external   # (7,) N·m, τ̂_ext = Jᵀ F_ext (from the state: no direct feedthrough)
    """

    def __init__(self, model: RobotModel, *, period_s: float, config: MomentumObserverConfig | None = None) -> None:
        super().__init__()
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        self._config = config or MomentumObserverConfig()
        self._model = model
        self._period = period_s
        # Scratch context of the estimator's own model: the observer may run
        # on another model than the simulated plant (model error studies).
        self._plant_context = model.create_context()
        _declare_observer_ports(self, _STATE_SIZE, period_s)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._state_index).get_value()
        q = self.q_input.Eval(context)
        v = self.v_input.Eval(context)
        tau = self.tau_measured_input.Eval(context)
        plant = self._model.plant
        plant.SetPositions(self._plant_context, q)
        plant.SetVelocities(self._plant_context, v)
        M = plant.CalcMassMatrix(self._plant_context)
        h = plant.CalcBiasTerm(self._plant_context) - tau - plant.CalcGravityGeneralizedForces(self._plant_context)
        new = x.copy()
        if x[_STARTED] > 0.5:
            M_prev = x[_M].reshape(N, N)
            innovation = momentum_innovation(M, M_prev, v, x[_V], h, x[_H], self._period, self._config.quadrature)
            r = x[_R]
            new[_R] = r + smoothing_factor(self._config.gain, self._period) * (innovation - r)
        new[_V], new[_H], new[_M], new[_STARTED] = v, h, M.ravel(), 1.0
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(new)

    def _calc_tau_external(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[_R])


class SplitObserverSystem(LeafSystem):
    """The split estimator (``split_observer``), sampled every ``period_s``, at a fixed bandwidth.

    .. code-block:: yaml

        name: SplitObserverSystem
        input_ports:
        - q              # (7,) rad
        - v              # (7,) rad/s: accepted for a common wiring, never read (may stay unconnected)
        - tau_measured   # (7,) N·m, Drake's actuation sign (link-side sensors: a model without rotors)
        output_ports:
        - tau_external   # (7,) N·m, τ̂_ext = Jᵀ F_ext (from the state: no direct feedthrough)

    The filters' memory lives in the context's discrete state (``SplitObserver.state_vector``), so
    contexts clone and restore as usual. Learning the bandwidth from the stream's noise and the
    ``auto`` hand-over to the momentum observer need the stream's history, which a periodic system
    does not keep: here the bandwidth is ``config.kinematic_bandwidth_hz`` throughout.
    """

    def __init__(self, model: RobotModel, *, period_s: float, config: MomentumObserverConfig | None = None) -> None:
        super().__init__()
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        config = dataclasses.replace(config or MomentumObserverConfig(), method="split", adapt_bandwidth=False)
        self._observer = SplitObserver(model, config)
        self._period = period_s
        # [state | τ̂]: the output is kept beside the memory, so evaluating it needs no Drake calls.
        self._memory_size = self._observer.state_size()
        _declare_observer_ports(self, self._memory_size + N, period_s)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._state_index).get_value()
        observer = self._observer
        observer.set_state_vector(x[: self._memory_size])
        q = np.array(self.q_input.Eval(context))
        tau = np.array(self.tau_measured_input.Eval(context))
        tau_external = observer.update(context.get_time(), q, None, tau)
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(
            np.concatenate([observer.state_vector(), tau_external])
        )

    def _calc_tau_external(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[self._memory_size :])


class PadWrenchSystem(LeafSystem):
    """Pad wrench, touch point and contact link from external torques (no state).

    .. code-block:: yaml

        name: PadWrenchSystem
        input_ports:
        - q              # (7,) rad
        - tau_external   # (7,) N·m
        output_ports:
        - F_pad          # (6,) [Fx, Fy, Fz, Mx, My, Mz] on the pad, N and N·m, in touchpad_surface
        - p_PC           # (2,) touch point (x, y) in touchpad_surface, m; NaN below the press threshold
        - fit_residual   # (1,) N·m, the part of τ_ext no pad wrench explains
        - contact_link   # (1,) -1 none, 1..7 arm link, 8 pad
    """

    def __init__(self, model: RobotModel, *, config: EstimatorConfig | None = None) -> None:
        super().__init__()
        self._config = config or EstimatorConfig()
        # Refresh the pseudo-inverse whenever q changes: outputs must be pure functions of the inputs.
        self._solver = PadWrenchSolver(model, dataclasses.replace(self._config.wrench, jacobian_refresh_rad=0.0))
        self._model = model
        self._plant_context = model.create_context()
        self.q_input = self.DeclareVectorInputPort("q", N)
        self.tau_external_input = self.DeclareVectorInputPort("tau_external", N)
        self.F_pad_output = self.DeclareVectorOutputPort("F_pad", 6, self._calc_wrench)
        self.p_PC_output = self.DeclareVectorOutputPort("p_PC", 2, self._calc_touch_point)
        self.fit_residual_output = self.DeclareVectorOutputPort("fit_residual", 1, self._calc_residual)
        self.contact_link_output = self.DeclareVectorOutputPort("contact_link", 1, self._calc_contact_link)

    def _solve(self, context: Context) -> tuple[np.ndarray, np.ndarray, float]:
        q = self.q_input.Eval(context)
        tau_ext = self.tau_external_input.Eval(context)
        wrench, residual = self._solver.solve(np.asarray(q)[None], np.asarray(tau_ext)[None])
        return tau_ext, wrench[0], float(residual[0])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._solve(context)[1])

    def _calc_touch_point(self, context: Context, output: BasicVector) -> None:
        wrench = self._solve(context)[1]
        output.SetFromVector(np.array(touch_point_from_wrench(wrench, self._config.wrench.touch_force_threshold_n)))

    def _calc_residual(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector([self._solve(context)[2]])

    def _calc_contact_link(self, context: Context, output: BasicVector) -> None:
        tau_ext, wrench, residual = self._solve(context)
        output.SetFromVector([float(isolate_contact(tau_ext, wrench, residual, self._config.isolation))])


def AddContactEstimator(
    builder: DiagramBuilder,
    model: RobotModel,
    *,
    period_s: float,
    config: EstimatorConfig | None = None,
) -> tuple[MomentumObserverSystem | SplitObserverSystem, PadWrenchSystem]:
    """Adds the observer ``config.estimator.observer.method`` names (``momentum``: a
    MomentumObserverSystem; ``split`` or ``auto``: a SplitObserverSystem) feeding a PadWrenchSystem;
    the caller connects q, v (read by the momentum observer only) and tau_measured.

    ``q`` must go to both systems' ``q`` inputs.
    """
    config = config or EstimatorConfig()
    if config.observer.method == "momentum":
        observer = builder.AddNamedSystem(
            "momentum_observer", MomentumObserverSystem(model, period_s=period_s, config=config.observer)
        )
    else:
        observer = builder.AddNamedSystem(
            "split_observer", SplitObserverSystem(model, period_s=period_s, config=config.observer)
        )
    wrench = builder.AddNamedSystem("pad_wrench", PadWrenchSystem(model, config=config))
    builder.Connect(observer.tau_external_output, wrench.tau_external_input)
    return observer, wrench
