"""Generalized-momentum observer: external joint torques from q, v and the measured joint torques.

Sign conventions (Drake's): the arm obeys

    M(q) v̇ + C(q, v) v = τ + τ_g(q) + τ_ext

with τ the joint torques the drives apply (what the sensors report, as
Drake's actuation input), τ_g the gravity generalized forces
(``CalcGravityGeneralizedForces``, on the right-hand side) and
τ_ext = Jᵀ F_ext the generalized force of whatever touches the robot.
"""

import math
from dataclasses import dataclass

import numpy as np

from digitact.service.models import NUM_JOINTS, RobotModel

__all__ = [
    "FilteredVelocity",
    "MomentumObserver",
    "MomentumObserverConfig",
    "momentum_innovation",
    "smoothing_factor",
]


@dataclass
class MomentumObserverConfig:
    """Settings of the momentum observer."""

    gain: float = 300.0
    """Observer gain K [1/s]: τ̂_ext follows τ_ext as a first-order lag of time constant 1/K.

    300 s⁻¹ (3.3 ms) keeps the lag error of a 2 s digit stroke near 1 %; the
    observer does not differentiate the torque signal, so a high gain adds
    little sensor noise (it passes it with the bandwidth K/2π ≈ 48 Hz).
    """
    velocity_cutoff_hz: float = 40.0
    """Cut-off of the filtered derivative of q used when a stream carries no v [Hz]."""


def smoothing_factor(rate: float, dt: float) -> float:
    """Weight of a new sample in a first-order filter of bandwidth ``rate`` [1/s] over a step ``dt`` [s].

    The exact discretization of ẏ = rate·(u − y) for u held over the step,
    stable for any step length (streams may be non-uniform or drop samples).
    """
    return 1.0 - math.exp(-rate * dt)


def momentum_innovation(
    M: np.ndarray,
    M_prev: np.ndarray,
    v: np.ndarray,
    v_prev: np.ndarray,
    h: np.ndarray,
    h_prev: np.ndarray,
    dt: float,
) -> np.ndarray:
    """The external torque implied by the momentum balance over one sample interval [N·m].

    M, M_prev: (7, 7) mass matrices at this and the previous sample [kg m²];
    v, v_prev: (7,) joint velocities [rad/s]; h = C(q, v)v − τ − τ_g at each
    sample, (7,) [N·m]; dt: the interval [s].

    The observer integrates ṗ = τ + τ_g + Cᵀ(q, v)v + τ_ext with p = M v.
    Drake has no Cᵀv, but Ṁ = C + Cᵀ gives Cᵀv = Ṁv − C(q, v)v, where
    C(q, v)v is ``CalcBiasTerm``. Over the interval we take Ṁ ≈ (M − M_prev)/dt
    with the mean velocity v̄, reusing the previous sample's M instead of an
    extra evaluation; then Δp/dt − Ṁv̄ = M̄ Δv/dt exactly, and the trapezoidal
    balance Δp/dt − (τ + τ_g + Cᵀv)‾ collapses to M̄ Δv/dt + h̄, which is what
    is computed here. No joint acceleration is measured or differentiated.
    """
    return 0.5 * ((M + M_prev) @ ((v - v_prev) / dt) + h + h_prev)


class FilteredVelocity:
    """Joint velocity estimated from positions, for streams without v (e.g. KUKA FRI).

    A backward difference (q_k − q_{k−1})/dt smoothed by a first-order filter
    of cut-off ``cutoff_hz``: encoder quantization makes the raw difference
    noisy. The estimate lags the true velocity by about 1/(2π·cutoff_hz).
    """

    def __init__(self, cutoff_hz: float) -> None:
        if not cutoff_hz > 0:
            raise ValueError(f"velocity_cutoff_hz must be positive, got {cutoff_hz}")
        self._rate = 2.0 * math.pi * cutoff_hz
        self.reset()

    def reset(self) -> None:
        """Forgets the history; the next sample starts at rest."""
        self._q_prev: np.ndarray | None = None
        self._v = np.zeros(NUM_JOINTS)

    def step(self, dt: float, q: np.ndarray) -> np.ndarray:
        """The velocity estimate [rad/s] after position sample ``q`` taken ``dt`` s after the last."""
        if self._q_prev is not None:
            self._v = self._v + smoothing_factor(self._rate, dt) * ((q - self._q_prev) / dt - self._v)
        self._q_prev = q
        return self._v


class MomentumObserver:
    """Discrete-time generalized-momentum observer (De Luca; Haddadin et al. 2017).

    ``step`` takes one sample and returns τ̂_ext, a first-order filtered copy
    of the true external torque: r_k = r_{k−1} + α_k (innovation_k − r_{k−1}),
    α_k = 1 − exp(−K·dt_k), with dt_k from the stream's own timestamps.
    """

    def __init__(self, model: RobotModel, config: MomentumObserverConfig | None = None) -> None:
        self.config = config or MomentumObserverConfig()
        if not self.config.gain > 0:
            raise ValueError(f"gain must be positive, got {self.config.gain}")
        self.model = model
        self._plant = model.plant
        self._context = model.create_context()
        self._velocity = FilteredVelocity(self.config.velocity_cutoff_hz)
        self.reset()

    @property
    def context(self):
        """The plant context at the last sample (positions and velocities set); shared with callers
        that need more of the model at the same state, so Drake's caches are reused."""
        return self._context

    def reset(self) -> None:
        """Forgets the history (e.g. after a gap in the stream); the next sample restarts at τ̂ = 0."""
        self._t_prev: float | None = None
        self._v_prev = np.zeros(NUM_JOINTS)
        self._M_prev = np.zeros((NUM_JOINTS, NUM_JOINTS))
        self._h_prev = np.zeros(NUM_JOINTS)
        self._r = np.zeros(NUM_JOINTS)
        self._velocity.reset()

    def step(self, t: float, q: np.ndarray, v: np.ndarray | None, tau_measured: np.ndarray) -> np.ndarray:
        """τ̂_ext [N·m], (7,), after the sample at time ``t`` [s].

        q [rad], v [rad/s] (None: estimated from q), tau_measured [N·m]: (7,)
        arrays in Drake's sign convention (see the module docstring). The
        arrays are kept until the next step: pass fresh ones, do not modify them.
        Raises ValueError when ``t`` does not increase.
        """
        dt = None
        if self._t_prev is not None:
            dt = t - self._t_prev
            if not dt > 0:
                raise ValueError(f"t must increase: {t!r} after {self._t_prev!r}")
        if v is None:
            v = self._velocity.step(dt or 1.0, q)  # the first sample has no interval; dt is unused
        plant, context = self._plant, self._context
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        M = plant.CalcMassMatrix(context)
        h = plant.CalcBiasTerm(context) - tau_measured - plant.CalcGravityGeneralizedForces(context)
        if dt is not None:
            innovation = momentum_innovation(M, self._M_prev, v, self._v_prev, h, self._h_prev, dt)
            self._r = self._r + smoothing_factor(self.config.gain, dt) * (innovation - self._r)
        self._t_prev, self._v_prev, self._M_prev, self._h_prev = t, v, M, h
        return self._r
