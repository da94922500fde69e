"""Generalized-momentum observer: external joint torques from q, v and the measured joint torques.

Sign conventions (Drake's): the arm obeys

    M(q) v̇ + C(q, v) v = τ + τ_g(q) + τ_ext

with τ the joint torques the drives apply (what the sensors report, as
Drake's actuation input), τ_g the gravity generalized forces
(``CalcGravityGeneralizedForces``, on the right-hand side) and
τ_ext = Jᵀ F_ext the generalized force of whatever touches the robot.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from digitact.service.estimation.keyframes import Keyframe
from digitact.service.filters import lag_run
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.samples import SampleBatch

__all__ = [
    "OBSERVER_METHODS",
    "QUADRATURES",
    "FirstOrderFilter",
    "MomentumObserver",
    "MomentumObserverConfig",
    "momentum_innovation",
    "smoothing_factor",
]

QUADRATURES = ("hold", "trapezoid")
OBSERVER_METHODS = ("auto", "split", "momentum")


@dataclass
class MomentumObserverConfig:
    """How external joint torques are estimated from q, (v) and the measured torques."""

    method: str = "auto"
    """``auto`` (default): ``momentum`` when the stream's v is clean enough for it (learnt over
    its first ``noise_learning_s``: the momentum observer's noise from v's noise within
    ``dynamic_noise_nm``), ``split`` otherwise (noisy v, or none).
    ``split``: the static part −τ − τ_g(q) and the dynamic part M q̈ + C q̇ apart, the dynamic one
    from the positions through a 4th-order filter (``split_observer``): the joints' noise does not
    reach the estimate, with or without v in the stream.
    ``momentum``: the classic first-order generalized-momentum observer (De Luca; Haddadin et
    al. 2017) with gain K; exact with noise-free q and v, but it passes velocity noise times K·M
    (1–1.5 N·m for a controller's 5e-4 rad/s noise), so use it only with clean kinematics."""
    gain: float = 500.0
    """K [1/s]: the lag 1/K of the torque path (``split``: of the static part while the arm holds
    still; ``momentum``: of the whole observer).

    500 s⁻¹ (2 ms) keeps the lag error over a 2 s digit stroke, lift-off
    included, below 2 % (``benchmarks/estimator_accuracy.py``; 300 s⁻¹ gives
    2.6 %). It does not differentiate the torque signal, so a high gain
    passes sensor noise with bandwidth K/2π ≈ 80 Hz but does not amplify it.
    """
    kinematic_bandwidth_hz: float = 30.0
    """``split``: bandwidth of the filter H on q (and on the static part while the arm moves) [Hz],
    until the position noise is learnt (``adapt_bandwidth``), or for good. 30 Hz: 21 ms of delay and
    an acceleration noise of 0.005 rad/s² for 2 µrad encoder noise at 1 kHz (20 Hz: 32 ms, 0.002;
    45 Hz: 14 ms, 0.015; 60 Hz: 11 ms, 0.030)."""
    kinematic_lead: bool = True
    """``split``: advance H's outputs by L = n/ω − 1/K (x̂ = x_f + L ẋ_f, from the chain's next
    derivative), so the dynamic part lags the torque by the static path's 1/K, not by H's n/ω: a
    compliant arm's quick response to a press and a lift-off is not left behind. It costs noise,
    which the learnt bandwidth (``adapt_bandwidth``) pays for with a narrower filter."""
    adapt_bandwidth: bool = True
    """``split``: after ``noise_learning_s`` of a stream, set H's bandwidth from the position noise
    learnt there: the widest in ``kinematic_bandwidth_range_hz`` whose acceleration noise, times
    M(q), stays within ``dynamic_noise_nm`` on every joint. Clean encoders get a wide filter (less
    delay on a compliant arm's response to a press), noisy ones a narrow one."""
    kinematic_bandwidth_range_hz: list[float] = field(default_factory=lambda: [10.0, 100.0])
    """``split``: the range the learnt bandwidth is chosen in [Hz] (the top is capped at a quarter of
    the sample rate)."""
    dynamic_noise_nm: float = 0.03
    """``split``: the noise the dynamic part may add per joint [N·m]: about what 0.05 N·m of
    torque-sensor noise leaves after the 2 ms lag at 500 Hz (0.034 N·m), so the total grows by
    ~30 %. Chosen on the stroke benchmark (``benchmarks/estimator_noise.py``): 0.02 leaves a
    compliant arm's response to the press less well followed (force 3.0 % against 2.8 % after 20 ms
    averaging, no v), 0.05 adds noise for little gain (2.6 %, idle noise 1.6× instead of 1.3×; a swing's
    onset shows sooner, 0.50 against 0.63 N·m, but the stroke's moment error reaches 5.1 % on the worst
    of three noise seeds: the benchmark's budget rows)."""
    noise_learning_s: float = 0.25
    """``split``, ``auto``: how much of a stream's start the joints' noise is learnt from [s] (and
    at least 32 samples): long enough for a robust statistic (250 samples at 1 kHz), short enough to
    be over before anyone touches the robot."""
    kinematic_order: int = 4
    """``split``: order n of H = ωⁿ/(s + ω)ⁿ (≥ 3; with 3 the acceleration does not stay in step
    with H applied to the torques over held samples, 4 does)."""
    motion_velocity_rad_s: float = 0.03
    """``split``: the arm moves when a filtered joint speed exceeds this [rad/s] (a finger's press
    deflects a compliant arm at under 0.01 rad/s; a commanded motion is ten times faster)."""
    motion_acceleration_rad_s2: float = 0.3
    """``split``: ...or a filtered joint acceleration exceeds this [rad/s²] (a press on our
    compliant simulated arm: under 0.25; a motion from rest crosses it within ~10 ms, and until then
    its torques show, up to 0.5 N·m in ``simulate_free_motion``)."""
    motion_hold_s: float = 0.3
    """``split``: the torque path stays matched to H this long after the last motion [s]."""
    motion_fade_s: float = 0.05
    """``split``: then it returns to the fast lag with this time constant [s]."""
    ripple_harmonics: list[int] = field(default_factory=lambda: [1, 2, 3, 4])
    """``split``: the harmonics (cycles per motor turn, motor angle = gear ratio · q) of the
    transmission ripple fitted online while the arm moves and subtracted from the matched path
    (``split_observer.RippleModel``); [] for none. Default [1, 2, 3, 4]: a strain-wave gear's wave
    generator deflects it twice per motor turn, eccentricities add the first harmonic and its
    multiples; a harmonic k reaches the matched path through H (16–30 Hz) only below
    |q̇| ≈ 2π·f_H / (k · gear ratio) (0.13 rad/s for k = 5 at 16 Hz, 160:1), where a motion spends
    little time, and costs 2 coefficients per joint. Never used while the arm holds still (a still
    joint's ripple is a constant, part of the offset)."""
    ripple_prior_nm: float = 0.1
    """``split``: prior std of each ripple coefficient [N·m] (the fit starts at 0 and moves from it
    only as far as the motion's evidence carries it)."""
    ripple_noise_nm: float = 0.06
    """``split``: std of what the ripple model does not explain in the high-passed fast-path
    estimate it is fitted on [N·m]: the torque sensors' noise after the 2 ms lag (0.034 N·m for
    0.05 N·m at 500 Hz) and the remainder of the dynamic part's error; the fit's measurement noise,
    residuals beyond 3× the predicted spread clipped there. On the free swing of
    ``benchmarks/estimator_noise.py`` (6 noise seeds) 0.03 fits the ripple as well and follows the
    model's error a little more (largest |τ_ext| with model error 0.70–0.76 N·m against 0.69–0.75)."""
    ripple_highpass_hz: float = 2.0
    """``split``: the ripple fit sees the fast-path estimate and its regressors high-passed at this
    [Hz]: the model's error, the offsets and a contact change at the motion's pace (< 1 Hz), the
    ripple at 2 · gear ratio · |q̇| / 2π (50 Hz at 1 rad/s)."""
    ripple_fit_above: float = 3.0
    """``split``: a joint's ripple is fitted only while its slowest harmonic turns at least this
    many times ``ripple_highpass_hz`` (3: 6 Hz, 0.24 rad/s on a 160:1 joint for the first
    harmonic): slower, the high-passed regressors vary at the pace of the model's error and would
    take it up."""
    ripple_follow_s: float = 0.1
    """``split``: the ripple correction follows the fit's coefficients with this time constant [s],
    so what a new fit changes reaches the estimate smoothly rather than as a step (a guard: on the
    free swing of ``benchmarks/estimator_noise.py`` the figures are the same without it, 1e-4 s, but
    with a fit at every sample instead of every ``split_observer.RIPPLE_FIT_INTERVAL_S`` the first
    fit's steps started per-sample contacts there: 1 sample with the motion hint, 2–3 on 2 noise
    seeds of 6)."""
    max_gap_s: float = 0.1
    """``split``: a longer pause in the stream restarts the filters at the next sample [s]."""
    quadrature: str = "hold"
    """``momentum``: how the known forces act between two samples.

    ``hold``: each sample's torque acts until the next one (zero-order hold),
    as a torque-controlled drive applies its command over a control cycle and
    as Drake's discrete plant integrates; exact for our simulation.
    ``trapezoid``: samples are instantaneous readings of smooth signals; the
    mean of both ends acts. On a stream of the other kind either rule costs a
    delay of about half a sample.
    """
    velocity_cutoff_hz: float = 40.0
    """``momentum``: cut-off of the filtered derivative of q used when a stream carries no v [Hz]."""
    keyframe_rad: float = 1e-4
    """Reuse M(q) and τ_g(q) from the last keyframe while the joints stay within this distance of it
    (Euclidean norm of q − q_key) [rad] and the arm is still (|v| ≤ ``motion_velocity_rad_s``; for
    ``split``: the filtered joint speeds), leaving out C(q, v) v meanwhile; evaluate them exactly,
    and make a new keyframe, once q strays further or the arm moves (``keyframes``). 0: every sample
    exact.

    1e-4 rad: well above what 2 µrad encoder noise alone does to a held arm's q (it moves the
    keyframe on 10 % of samples at 1e-5, on hardly any from 1.5e-5). On a simulated stroke with the
    sensors' noise (two poses; exact, noisy or no v) at 500 Hz and 1 kHz 90–96 % of the samples then
    reuse the keyframe and the pad wrench differs from per-sample exact evaluation by 0.09–0.11 % RMS
    of the touch's (5e-5: 0.05 %, 81–92 % reused; 2e-4: 0.2 %, 95–98 %; 5e-4: 0.5 %), 0.14 % with the
    pad Jacobian's own refresh (``PadWrenchConfig.jacobian_refresh_rad``) beside; at 100 and 200 Hz
    61–82 % reuse it, within 0.27 % (2e-4: 0.56 %, beyond a budget of 0.5 %). On a free swing 99 % of
    the samples are exact and τ_ext differs by at most 0.8 mN·m.
    tests/test_keyframes.py checks these bounds."""

    def __post_init__(self) -> None:
        if self.method not in OBSERVER_METHODS:
            raise ValueError(f"method must be one of {', '.join(OBSERVER_METHODS)}; got {self.method!r}")
        if not (isinstance(self.kinematic_order, int) and self.kinematic_order >= 3):
            raise ValueError(f"kinematic_order must be an integer ≥ 3, got {self.kinematic_order!r}")
        if len(self.kinematic_bandwidth_range_hz) != 2:
            raise ValueError(
                f"kinematic_bandwidth_range_hz must be [low, high], got {self.kinematic_bandwidth_range_hz!r}"
            )
        low, high = self.kinematic_bandwidth_range_hz
        if not 0 < low <= high:
            raise ValueError(
                f"kinematic_bandwidth_range_hz must be 0 < low ≤ high, got {self.kinematic_bandwidth_range_hz!r}"
            )
        for name in (
            "kinematic_bandwidth_hz",
            "dynamic_noise_nm",
            "noise_learning_s",
            "motion_velocity_rad_s",
            "motion_acceleration_rad_s2",
            "motion_fade_s",
            "max_gap_s",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not all(isinstance(k, int) and k >= 1 for k in self.ripple_harmonics):
            raise ValueError(f"ripple_harmonics must be positive integers, got {self.ripple_harmonics!r}")
        for name in ("ripple_prior_nm", "ripple_noise_nm", "ripple_highpass_hz", "ripple_fit_above", "ripple_follow_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not self.motion_hold_s >= 0:
            raise ValueError(f"motion_hold_s must be ≥ 0, got {self.motion_hold_s!r}")
        if self.quadrature not in QUADRATURES:
            raise ValueError(f"quadrature must be one of {', '.join(QUADRATURES)}; got {self.quadrature!r}")
        if not self.gain > 0:
            raise ValueError(f"gain must be positive, got {self.gain}")
        if not self.velocity_cutoff_hz > 0:
            raise ValueError(f"velocity_cutoff_hz must be positive, got {self.velocity_cutoff_hz}")
        if not self.keyframe_rad >= 0:
            raise ValueError(f"keyframe_rad must be ≥ 0, got {self.keyframe_rad!r}")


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
    quadrature: str = "hold",
) -> np.ndarray:
    """The external torque implied by the momentum balance over one sample interval [N·m].

    M, M_prev: (7, 7) mass matrices at this and the previous sample [kg m²];
    v, v_prev: (7,) joint velocities [rad/s]; h = C(q, v)v − τ − τ_g at each
    sample, (7,) [N·m]; dt: the interval [s]; quadrature: see
    MomentumObserverConfig.

    The observer integrates ṗ = τ + τ_g + Cᵀ(q, v)v + τ_ext with p = M v.
    Drake has no Cᵀv, but Ṁ = C + Cᵀ gives Cᵀv = Ṁv − C(q, v)v, where
    C(q, v)v is ``CalcBiasTerm``. Over a sample interval the Ṁv part of the
    balance cancels against the change of M in Δp, so
    Δp/dt − (Ṁv + τ + τ_g − C v) = M Δv/dt + h: the inertial term with M taken
    where the quadrature takes the forces (start of the interval for ``hold``,
    the mean for ``trapezoid``), reusing the previous sample's M instead of an
    extra evaluation. No joint acceleration is measured.
    """
    if quadrature == "hold":
        return M_prev @ ((v - v_prev) / dt) + h_prev
    return 0.5 * ((M + M_prev) @ ((v - v_prev) / dt) + h + h_prev)


class FirstOrderFilter:
    """A vector first-order low-pass, exact for any (non-uniform) step; starts at its first input."""

    def __init__(self, cutoff_hz: float) -> None:
        self._rate = 2.0 * math.pi * cutoff_hz
        self.value: np.ndarray | None = None

    def reset(self) -> None:
        """Forgets the history; the next input becomes the output."""
        self.value = None

    def step(self, dt: float, x: np.ndarray) -> np.ndarray:
        """The filtered value after input ``x`` arrived ``dt`` s after the previous one."""
        if self.value is None:
            self.value = np.array(x, dtype=float)
        else:
            self.value = self.value + smoothing_factor(self._rate, dt) * (x - self.value)
        return self.value


class BatchObserver:
    """``estimate`` over a SampleBatch, from an observer's one-sample ``update`` and its ``motion_weight``:
    the loop every observer shares (the recursion itself is each observer's own)."""

    motion_weight = 0.0
    """How much the observer takes the arm to be moving after the last sample, 0 (still) to 1; an
    observer that does not tell motion keeps 0."""

    def update(self, t: float, q: np.ndarray, v: np.ndarray | None, tau_measured: np.ndarray) -> np.ndarray:
        """One sample's step: τ̂_ext (7,) after the sample at ``t`` [s] (each observer's own recursion)."""
        raise NotImplementedError

    def estimate(self, batch: SampleBatch, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(τ̂_ext (n, 7) [N·m] — written into ``out`` when given —, motion weights (n,)) after each of the
        batch's samples, in order (``update``; v None: estimated from q). The batch's arrays are kept
        until the next call: do not modify them. Raises ValueError when ``t`` does not increase."""
        t, q, v, tau = batch.t.tolist(), batch.q, batch.v, batch.tau_measured
        out = np.empty((len(t), NUM_JOINTS)) if out is None else out
        motion = np.empty(len(t))
        update = self.update
        for k, t_k in enumerate(t):
            out[k] = update(t_k, q[k], None if v is None else v[k], tau[k])
            motion[k] = self.motion_weight
        return out, motion


class MomentumObserver(BatchObserver):
    """Discrete-time generalized-momentum observer (De Luca; Haddadin et al. 2017).

    ``update`` takes one sample and returns τ̂_ext, a first-order filtered copy
    of the true external torque: r_k = r_{k−1} + α_k (innovation_k − r_{k−1}),
    α_k = 1 − exp(−K·dt_k), with dt_k from the stream's own timestamps.

    With v measured and the ``hold`` quadrature the innovation M_{k−1}Δv/dt + h_{k−1} is exactly
    the inverse dynamics at the previous sample for the mean acceleration Δv/dt, minus the torques
    then measured: one O(n) Newton–Euler pass (``CalcInverseDynamics``) instead of the mass matrix
    and bias term, the hot path of every robot stream.

    Streams without v (KUKA FRI sends none): v is the backward difference of q
    through a first-order filter (``velocity_cutoff_hz``), and h = Cv − τ − τ_g
    goes through the same filter. Filtering both alike keeps the balance
    M Δv/dt + h consistent (the filter commutes with it while M changes
    slowly), so a moving arm shows no false external torque; τ̂_ext then lags
    by a further 1/(2π·cutoff) (4 ms at 40 Hz).
    """

    def __init__(self, model: RobotModel, config: MomentumObserverConfig | None = None) -> None:
        self.config = config or MomentumObserverConfig()
        self.model = model
        self._plant = model.plant
        self._context = model.create_context()
        self._velocity = FirstOrderFilter(self.config.velocity_cutoff_hz)
        self._bias = FirstOrderFilter(self.config.velocity_cutoff_hz)
        self._no_forces = MultibodyForces(self._plant)  # applied forces for inverse dynamics: none
        # Reused only while |v| stays below the motion threshold: C v, left out then, is quadratic in v.
        self.keyframe = Keyframe(self.config.keyframe_rad, self.config.motion_velocity_rad_s)
        """Where the dynamics were last evaluated (``keyframes``); the context holds its positions."""
        self.reset()

    @property
    def context(self):
        """The plant context at the last sample (positions and velocities set), or at the keyframe the
        sample stayed near (``keyframe``); shared with callers that need more of the model at the
        same state, so Drake's caches are reused."""
        return self._context

    @property
    def sample_context(self):
        """``context`` if it holds the last sample's positions exactly, else None (it holds the
        keyframe's): for the wrench fit, which evaluates the pad Jacobian there."""
        return None if self._reuse else self._context

    def reset(self) -> None:
        """Forgets the history (e.g. after a gap in the stream); the next sample restarts at τ̂ = 0."""
        self._t_prev: float | None = None
        self._q_prev: np.ndarray | None = None
        self._v_prev = np.zeros(NUM_JOINTS)
        self._M_prev = np.zeros((NUM_JOINTS, NUM_JOINTS))
        self._h_prev = np.zeros(NUM_JOINTS)
        self._tau_prev = np.zeros(NUM_JOINTS)
        self._fast_path: bool | None = None  # which update ran last (they keep different history)
        self._reuse = False  # the last sample stayed near the keyframe: the context holds the keyframe's q
        self.keyframe.clear()
        self._r = np.zeros(NUM_JOINTS)
        self._velocity.reset()
        self._bias.reset()

    def update(self, t: float, q: np.ndarray, v: np.ndarray | None, tau_measured: np.ndarray) -> np.ndarray:
        """The recursion's step, one sample: τ̂_ext (7,) after the sample at ``t`` [s] (``estimate``
        runs it over a batch; ``SplitObserver`` runs it beside its own filters).

        q [rad], v [rad/s] (None: estimated from q), tau_measured [N·m]: (7,) arrays in Drake's sign
        convention (see the module docstring), kept until the next step.
        """
        dt = 0.0
        if self._t_prev is not None:
            dt = t - self._t_prev
            if not dt > 0:
                raise ValueError(f"t must increase: {t!r} after {self._t_prev!r}")
        estimate_velocity = v is None
        fast_path = not estimate_velocity and self.config.quadrature == "hold"
        if self._switched(fast_path):
            dt = 0.0
        if fast_path:
            return self._step_inverse_dynamics(t, dt, q, v, tau_measured)
        if estimate_velocity:
            difference = np.zeros(NUM_JOINTS) if self._q_prev is None else (q - self._q_prev) / dt
            v = self._velocity.step(dt, difference)
            self._q_prev = q
        plant, context, key = self._plant, self._context, self.keyframe
        self._reuse = key.near(q, v)
        if self._reuse:
            # Holding still: the keyframe's M and τ_g; C(q, v) v, quadratic in a tiny v, left out.
            M = key.mass
            h = -tau_measured - key.gravity
        else:
            plant.SetPositions(context, q)
            plant.SetVelocities(context, v)
            M = plant.CalcMassMatrix(context)
            gravity = plant.CalcGravityGeneralizedForces(context)
            h = plant.CalcBiasTerm(context) - tau_measured - gravity
            key.move_to(q, gravity, M)
        if estimate_velocity:
            h = self._bias.step(dt, h)
        if self._t_prev is not None:
            innovation = momentum_innovation(
                M, self._M_prev, v, self._v_prev, h, self._h_prev, dt, self.config.quadrature
            )
            self._r = self._r + smoothing_factor(self.config.gain, dt) * (innovation - self._r)
        self._t_prev, self._v_prev, self._M_prev, self._h_prev = t, v, M, h
        return self._r

    def hold_block(
        self, t: list[float], steps: list[float], q: np.ndarray, v: np.ndarray, tau: np.ndarray, out: np.ndarray
    ) -> int:
        """``update`` over the leading samples of a batch that hold still near the keyframe, at once:
        times ``t``, their ``steps`` from the sample before each, (n, 7) arrays, τ̂_ext into ``out``.
        Returns how many samples it took (0: none, nothing changed); the caller runs ``update`` on the
        rest. It takes samples while the one before each held near the keyframe: those near it, and
        the first that is not (which moves the keyframe, as ``update`` does).

        The numbers are ``update``'s bit for bit: the same operations on each sample, with the
        element-wise ones done for the samples together and only the recursion per sample. A stream's
        result never depends on how it was cut into batches (tests/test_one_path.py)."""
        key = self.keyframe
        if not (self._fast_path and self._reuse and self._t_prev is not None and self.config.quadrature == "hold"):
            return 0
        if not min(steps) > 0:
            return 0
        near = key.near_prefix(q, v)
        if near == 0:
            return 0  # one sample: update's own path costs no more
        n = min(near + 1, len(t))
        q, v, tau, steps = q[:n], v[:n], tau[:n], steps[:n]
        M = key.mass_matrix(self._plant, self._context)
        previous_v = np.concatenate([self._v_prev[None, :], v[:-1]])
        previous_tau = np.concatenate([self._tau_prev[None, :], tau[:-1]])
        accelerations = (v - previous_v) / np.array(steps)[:, None]
        # M Δv/dt as stacked matrix-vector products (update's numbers; a plain matrix product of the
        # batch rounds differently), then − τ_g − τ_{k−1}, in update's order.
        innovations = np.matmul(M, accelerations[:, :, None])[:, :, 0]
        innovations -= key.gravity
        innovations -= previous_tau
        lag_run(self._r, innovations, np.array(steps), self.config.gain, out[:n])  # the recursion, compiled
        self._r = out[n - 1].copy()
        key.count_near(n, min(near, n))
        self._reuse = near >= n
        if not self._reuse:
            # The last sample taken strayed from the keyframe: it becomes the keyframe (update's step).
            plant, context = self._plant, self._context
            plant.SetPositions(context, q[-1])
            plant.SetVelocities(context, v[-1])
            key.move_to(q[-1])
        self._t_prev, self._v_prev, self._tau_prev = t[n - 1], v[-1], tau[-1]
        return n

    def _switched(self, fast_path: bool) -> bool:
        """Records which update runs; a stream that starts or stops sending v restarts the observer
        (the two updates keep different history)."""
        switched = self._fast_path is not None and self._fast_path != fast_path
        if switched:
            self.reset()
        self._fast_path = fast_path
        return switched

    def _step_inverse_dynamics(
        self, t: float, dt: float, q: np.ndarray, v: np.ndarray, tau_measured: np.ndarray
    ) -> np.ndarray:
        """``update`` for measured v and the ``hold`` quadrature (the context holds the previous sample,
        or the keyframe it stayed near)."""
        plant, context, key = self._plant, self._context, self.keyframe
        if self._t_prev is not None:
            if self._reuse:
                # The previous sample held still near the keyframe: M and τ_g from there, C v left out.
                innovation = key.mass_matrix(plant, context) @ ((v - self._v_prev) / dt) - key.gravity
            else:
                # τ_ID(q_{k−1}, v_{k−1}, Δv/dt) = M Δv/dt + C v − τ_g at the previous sample.
                gravity = plant.CalcGravityGeneralizedForces(context)
                key.gravity = gravity
                innovation = plant.CalcInverseDynamics(context, (v - self._v_prev) / dt, self._no_forces) - gravity
            innovation -= self._tau_prev
            self._r = self._r + smoothing_factor(self.config.gain, dt) * (innovation - self._r)
        self._reuse = key.near(q, v)
        if not self._reuse:
            plant.SetPositions(context, q)
            plant.SetVelocities(context, v)
            key.move_to(q)  # τ_g there comes with the next sample's inverse dynamics
        self._t_prev, self._v_prev, self._tau_prev = t, v, tau_measured
        return self._r
