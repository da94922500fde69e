"""External joint torques that survive noisy joint readings: the static and the dynamic part apart.

The arm's balance (Drake's signs, see ``observer``) splits into

    τ_ext = s + d,   s = −τ_measured − τ_g(q)   (static: torques and positions only)
                     d = M(q) q̈ + C(q, q̇) q̇       (dynamic: needs velocity and acceleration)

s is as clean as the torque sensors: the encoders' noise reaches it only
through ∂τ_g/∂q (~60 N·m/rad × 2 µrad ≈ 1e-4 N·m). d is where a momentum
observer turns joint noise into torque noise: its M Δv/dt passes velocity
noise times K·M (1–1.5 N·m at K = 500 s⁻¹ with a controller's 5e-4 rad/s
velocity noise). So the two parts are estimated apart (``method: split``):

- d from the positions alone, through a 4th-order critically damped chain H
  (``ChainFilter``): q_f, v_f, a_f = H[q], H[q̇], H[q̈], advanced by the lead
  L = n/ω − 1/K from the chain's next derivative (so d̂ lags by the static
  path's 1/K, not H's n/ω), and d̂ = M(q_f) a_f + C(q_f, v_f) v_f by inverse
  dynamics. H's bandwidth is learnt from the stream's first
  ``noise_learning_s``: the widest whose noise, times M, stays within
  ``dynamic_noise_nm`` (``choose_kinematic_bandwidth``). The streamed v is not
  used: the derivative of q through H is less noisy than a controller's
  velocity estimate, and streams without v (KUKA FRI) get the same estimate.
- s through a fast first-order lag (gain K, 2 ms) while the arm holds still,
  so a finger's force reaches the pad wrench with a small lag; and through
  the same plain H as d (no lead) while the arm moves, so that the large
  static and dynamic torques of a swinging arm (±8 N·m) cancel in step
  instead of leaving their lag difference behind. The switch is a weight β:
  1 as soon as the kinematics show motion (or the robot says a command runs,
  ``set_motion_hint``), back to 0 with a short fade once the arm has held
  still for ``motion_hold_s``.

``method: auto`` (the default) runs the classic momentum observer beside the
split estimator while the noise is learnt, and hands over to it for good if
the stream's v proves clean enough (its noise through the momentum observer
within ``dynamic_noise_nm``): exact for clean kinematics, as our simulator's.

While the arm moves, the gear's transmission ripple (periodic in the motor
angle) is fitted online and taken out of the matched path (``RippleModel``,
``ripple_harmonics``); never while it holds still.

What the split estimator cannot do: a motion from rest shows its inertial
torque until the filtered kinematics reveal it (~15 ms; 0.6 N·m on a
vigorous swing), a trajectory whose acceleration jumps more so. A faster
motion test would fire on writing: a finger's stroke on the compliant arm
drives the filtered acceleration to 0.27–0.49 rad/s², the threshold's 0.3.
Weighting it by the inertia does not separate them either: |M â| reaches
0.7 N·m on a stroke (the proximal joints' deflection under the finger) and
0.2 N·m 12 ms into the swing (noisy joints, 500 Hz). A robot that streams
its commanded position tells the motion before it shows (``motion_hint``).
"""

import bisect
import itertools
import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from digitact.service.estimation.chain_filter import ChainFilter, readout_noise_gain
from digitact.service.estimation.keyframes import Keyframe
from digitact.service.estimation.observer import BatchObserver, MomentumObserver, MomentumObserverConfig
from digitact.service.filters import lag_run
from digitact.service.models import JOINT_NAMES, NUM_JOINTS, RobotModel
from digitact.service.samples import SampleBatch

__all__ = [
    "RippleModel",
    "RunningPositionNoise",
    "SplitObserver",
    "choose_kinematic_bandwidth",
    "make_observer",
    "momentum_noise",
    "position_noise",
]

# Third differences of white noise of std σ have std √20·σ; of a smooth motion, jerk·dt³ (≈ 0).
_THIRD_DIFFERENCE_GAIN = math.sqrt(20.0)
# Standard deviation from the median absolute deviation, for normally distributed samples.
_MAD_TO_STD = 1.4826


def position_noise(q: np.ndarray) -> np.ndarray:
    """(7,) the white noise of each joint's position stream [rad], from (m, 7) samples (m ≥ 4).

    The median of the third differences' absolute values: a smooth motion leaves jerk·dt³ there,
    far below an encoder's noise, so the estimate holds whether the arm stands or moves; the median
    shrugs off a few outliers (a step, a dropped sample).
    """
    third = np.diff(np.asarray(q, float), n=3, axis=0)
    return _MAD_TO_STD * np.median(np.abs(third), axis=0) / _THIRD_DIFFERENCE_GAIN


class RunningPositionNoise:
    """``position_noise`` of a growing series, bit for bit, kept up sample by sample instead of sorted anew
    at every query.

    The ``auto`` estimator asks for v's noise every few samples of its learning window; recomputing
    the median of every third difference each time made the window O(n²) (~10 % of a short stream's
    server time). This keeps the third differences' absolute values sorted per joint instead, computed
    in ``np.diff``'s order of operations, so the figure is the same number ``position_noise`` gives.
    """

    __slots__ = ("_count", "_last", "_nan", "_sorted")

    def __init__(self) -> None:
        self._count = 0
        self._last: list[np.ndarray] = []  # the newest value, first and second differences
        self._sorted: list[list[float]] = [[] for _ in range(NUM_JOINTS)]
        self._nan = False

    def add(self, x: np.ndarray) -> None:
        """Appends one (7,) sample (copied: callers' block views may be reused)."""
        x = np.array(x, dtype=float)
        last = self._last
        self._count += 1
        if not last:
            last.append(x)
            return
        first = x - last[0]
        last[0] = x
        if len(last) == 1:
            last.append(first)
            return
        second = first - last[1]
        last[1] = first
        if len(last) == 2:
            last.append(second)
            return
        third = np.abs(second - last[2])
        last[2] = second
        for values, value in zip(self._sorted, third.tolist(), strict=True):
            if value != value:  # NaN: np.median's answer is NaN from here on
                self._nan = True
            else:
                bisect.insort(values, value)

    def noise(self) -> np.ndarray:
        """(7,) what ``position_noise`` gives for the samples so far (needs 4 or more)."""
        if self._count < 4:
            raise ValueError(f"needs at least 4 samples, has {self._count}")
        if self._nan:
            return np.full(NUM_JOINTS, np.nan)
        n = self._count - 3
        middle = n // 2
        if n % 2:
            medians = [values[middle] for values in self._sorted]
        else:
            medians = [(values[middle - 1] + values[middle]) / 2.0 for values in self._sorted]
        return _MAD_TO_STD * np.array(medians) / _THIRD_DIFFERENCE_GAIN


MIN_LEARNING_SAMPLES = 32
"""Noise is learnt from at least this many samples (0.32 s at 100 Hz), however short the window."""

POSITION_NOISE_FLOOR_RAD = 5e-7
"""The least position noise assumed [rad]: a still arm's quantized readings repeat exactly (no third
differences at all), yet once it moves, a 1 µrad resolution errs by up to ±0.5 µrad (std 0.29 µrad)."""


def momentum_noise(mass_matrix: np.ndarray, velocity_noise: np.ndarray, dt: float, gain: float) -> float:
    """The largest joint noise [N·m] the momentum observer makes of white velocity noise (7,) [rad/s].

    Its innovation M Δv/dt carries √2 σ_v/dt through M; the first-order filter of weight α = 1 −
    e^{−K dt} keeps √(α / (2 − α)) of white noise.
    """
    alpha = -math.expm1(-gain * dt)
    per_joint = np.sqrt((mass_matrix**2) @ (np.asarray(velocity_noise, float) ** 2))
    return float(per_joint.max() * math.sqrt(2.0) / dt * math.sqrt(alpha / (2.0 - alpha)))


def readout_matrix(chain: ChainFilter, lead_s: float) -> np.ndarray:
    """(6, order): rows reading q̂, v̂, â advanced by ``lead_s`` [s] (x + L ẋ: for the arm holding
    still), then the plain H[q], H[q̇], H[q̈] (for the arm moving, when the static part goes through
    the same plain H, and for telling motion: the lead's extra noise is not wanted there)."""
    D = chain.difference_matrix
    return np.vstack([D[0:3] + lead_s * D[1:4], D[0:3]])


def lead_for(order: int, bandwidth_hz: float, gain: float) -> float:
    """The lead [s] that brings H's delay n/ω down to the static path's 1/K (never below 0)."""
    return max(order / (2.0 * math.pi * bandwidth_hz) - 1.0 / gain, 0.0)


def choose_kinematic_bandwidth(
    noise_rad: np.ndarray,
    mass_matrix: np.ndarray,
    dt: float,
    *,
    order: int,
    budget_nm: float,
    range_hz,
    lead_of=lambda hz: 0.0,
) -> float:
    """The widest bandwidth [Hz] in ``range_hz`` whose acceleration noise, times M, stays within budget.

    noise_rad: (7,) position noise per joint; mass_matrix: (7, 7) [kg m²] at the pose; dt: the
    stream's sample step [s]. The dynamic part's noise on joint i is
    g(ω)·√Σ_j M_ij² σ_j², with g the chain's acceleration noise gain (exact for the discretized
    filter, with the lead ``lead_of(hz)`` [s] the observer applies at that bandwidth); g grows
    with ω, so the widest bandwidth within budget is found by bisection. The top of the range is
    capped at a quarter of the sample rate.
    """
    low, high = float(range_hz[0]), min(float(range_hz[1]), 0.25 / dt)
    if high <= low:
        return low
    torque_per_gain = float(np.sqrt((mass_matrix**2) @ (np.asarray(noise_rad, float) ** 2)).max())

    def noise(hz: float) -> float:
        chain = ChainFilter(order, hz)
        row = readout_matrix(chain, lead_of(hz))[2]
        return torque_per_gain * readout_noise_gain(order, chain.omega, dt, row)

    if noise(high) <= budget_nm:
        return high
    if noise(low) >= budget_nm:
        return low
    for _ in range(30):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if noise(middle) <= budget_nm else (low, middle)
    return low


RIPPLE_FIT_INTERVAL_S = 0.004
"""The ripple fit samples the motion at most this often [s] (every 2nd sample at 500 Hz, every 4th
at 1 kHz): its evidence accumulates over seconds, and each instant costs an inverse dynamics and a
least-squares step."""


class RippleModel:
    """The transmission ripple of each joint, fitted online while the arm moves (``ripple_harmonics``).

    A strain-wave gear's torque ripple is periodic in its motor angle θ = gear_ratio · q (Chawda &
    Niemeyer 2017 saw it on the iiwa), so per joint r(θ) = Σₖ aₖ sin kθ + bₖ cos kθ over the
    configured harmonics k (cycles per motor turn): a still joint shows a constant r(θ₀), which the
    chain's baseline takes as part of the offset; a moving one a ripple at k · gear_ratio · |q̇| / 2π
    (25–100 Hz at 1 rad/s), which the matched path passes through H where it is slow (|q̇| ≲ 0.3
    rad/s) and averages to 0 where it is fast, leaving −r(θ₀) against the baseline.

    The fit: the fast-path estimate (static part through the lag K, dynamic part with the lead)
    carries r(θ) almost unfiltered, at every speed; it and the regressors φ = [sin kθ, cos kθ]
    (through the same lag) are high-passed at ``ripple_highpass_hz``, which removes what is slow in
    time (the model's error, offsets, the dynamic part's remainder: none periodic in θ), and the
    coefficients follow by recursive least squares, per joint, while the joint's slowest harmonic
    runs above ``ripple_fit_above`` times that cut-off (from three time constants of the high-pass
    after the motion's start, once the stream's noise is learnt: the onset's transient is no
    ripple), at most every ``RIPPLE_FIT_INTERVAL_S``. Each coefficient starts at 0 with the prior
    std ``ripple_prior_nm``; a residual beyond 3 σ counts only as 3 σ (a contact during the motion
    cannot drag the fit far). The correction, subtracted from the matched path only (never while
    the arm holds still), is the ripple's change since the motion began as H carries it,
    x·(H[φ] − φ₀), with H's chain on φ started at rest where the motion starts: the baseline learnt
    on the still arm stays valid through the motion. Its coefficients follow the fit's with the
    time constant ``ripple_follow_s`` (a new fit's change arrives smoothly, not as a step).
    """

    def __init__(self, gear_ratios: np.ndarray, config: MomentumObserverConfig) -> None:
        self.harmonics = np.asarray(config.ripple_harmonics, float)
        self.gear_ratios = np.asarray(gear_ratios, float)
        self._prior = config.ripple_prior_nm
        self._noise2 = config.ripple_noise_nm**2
        self._highpass = 2.0 * math.pi * config.ripple_highpass_hz
        self._gain = config.gain
        # The slowest harmonic's cycles per joint radian, and the least rate [rad/s] it must turn at.
        self._lowest_cycles = min(config.ripple_harmonics) * self.gear_ratios
        self._fit_rate = config.ripple_fit_above * self._highpass
        size = 2 * len(self.harmonics)
        self.size = size
        self.coefficients = np.zeros((NUM_JOINTS, size))
        """(7, 2h) per joint [a₁ … a_h, b₁ … b_h] [N·m] of sin kθ, cos kθ."""
        self.covariance = np.tile(np.eye(size) * self._prior**2, (NUM_JOINTS, 1, 1))
        self.applied = np.zeros((NUM_JOINTS, size))
        """(7, 2h) the coefficients the correction uses: the fit's, followed with ``ripple_follow_s``."""
        self._follow = config.ripple_follow_s
        self._chain: ChainFilter | None = None
        self._start: np.ndarray | None = None
        self._elapsed = 0.0  # since the motion began [s]
        self._since_fit = 0.0  # since the fit's last instant [s]

    def regressors(self, q: np.ndarray) -> np.ndarray:
        """(7 · 2h,) φ at joint positions ``q``: [sin kθ | cos kθ] per joint, joint-major."""
        angle = np.outer(self.gear_ratios * np.asarray(q, float), self.harmonics)
        return np.concatenate([np.sin(angle), np.cos(angle)], axis=1).ravel()

    def clear(self) -> None:
        """Forgets the fit (a new stream: perhaps another robot's gears)."""
        self.coefficients[:] = 0.0
        self.applied[:] = 0.0
        self.covariance[:] = np.eye(self.size) * self._prior**2
        self.stop()

    def stop(self) -> None:
        """The motion is over (or the stream restarts): the next one starts its chain afresh."""
        self._chain = None

    def step(
        self,
        chain: ChainFilter,
        dt: float | None,
        q: np.ndarray,
        joint_speed: np.ndarray,
        fast_estimate: Callable[[], np.ndarray],
        learn: bool,
    ) -> np.ndarray:
        """The ripple's change since the motion began, as the matched path carries it (7,) [N·m].

        ``chain``: the estimator's H (its bandwidth); ``dt``: the step [s] (None at the motion's first
        sample: the filters start at rest there); ``joint_speed``: the filtered joint speeds (7,)
        [rad/s]; ``fast_estimate``: gives τ̂ of the fast path (the static part through the lag K and
        the dynamic part with the lead) (7,), on which the fit learns, called at the fit's instants
        (every ``RIPPLE_FIT_INTERVAL_S``); ``learn``: whether the estimator lets it fit (fully
        moving, its noise learnt); it does so from three time constants of the high-pass after the
        motion began."""
        phi = self.regressors(q)
        if self._chain is None or dt is None:
            self._chain = ChainFilter(chain.order, chain.omega / (2.0 * math.pi))
            self._chain.reset(phi)
            self._start = phi.reshape(NUM_JOINTS, self.size)
            self._lagged = phi.copy()
            self._low_estimate = np.array(fast_estimate(), dtype=float)
            self._low_regressors = phi.copy()
            self._elapsed = self._since_fit = 0.0
            return np.zeros(NUM_JOINTS)
        self._elapsed += dt
        self._since_fit += dt
        filtered = self._chain.step(dt, phi)[-1].reshape(NUM_JOINTS, self.size)
        self._lagged += -math.expm1(-self._gain * dt) * (phi - self._lagged)
        if self._since_fit >= RIPPLE_FIT_INTERVAL_S:
            # Both sides of the fit, sampled at the same instants, through the same high-pass.
            weight = -math.expm1(-self._highpass * self._since_fit)
            self._since_fit = 0.0
            estimate = fast_estimate()
            self._low_estimate += weight * (estimate - self._low_estimate)
            self._low_regressors += weight * (self._lagged - self._low_regressors)
            # Not before the high-pass has settled from the motion's onset (three of its time
            # constants; the onset's inertial torque passes it meanwhile). Per joint, only while
            # its slowest harmonic runs well above the high-pass: slower, the regressors vary at
            # the pace of the model's error and would take it up.
            fitted = self._lowest_cycles * np.abs(joint_speed) >= self._fit_rate
            if learn and self._elapsed >= 3.0 / self._highpass and fitted.any():
                y = estimate - self._low_estimate
                h = (self._lagged - self._low_regressors).reshape(NUM_JOINTS, self.size)
                self._fit(None if fitted.all() else np.flatnonzero(fitted), y, h)
        # A new fit's change reaches the estimate smoothly, not as a step of a sample.
        self.applied += -math.expm1(-dt / self._follow) * (self.coefficients - self.applied)
        return (self.applied * (filtered - self._start)).sum(axis=1)

    def _fit(self, joints: np.ndarray | None, y: np.ndarray, h: np.ndarray) -> None:
        """One recursive least-squares step for ``joints`` (indices; None: all): y (7,) ≈ hᵀ x per
        joint, h (7, 2h)."""
        if joints is not None:
            y, h = y[joints], h[joints]
            P, x = self.covariance[joints], self.coefficients[joints]
        else:
            P, x = self.covariance, self.coefficients
        Ph = (P @ h[:, :, None])[:, :, 0]
        variance = (h * Ph).sum(axis=1) + self._noise2
        residual = y - (h * x).sum(axis=1)
        bound = 3.0 * np.sqrt(variance)
        gain = Ph / variance[:, None]
        x = x + gain * np.clip(residual, -bound, bound)[:, None]
        P = P - gain[:, :, None] * Ph[:, None, :]
        if joints is None:
            self.coefficients, self.covariance = x, P
        else:
            self.coefficients[joints], self.covariance[joints] = x, P


class SplitObserver(BatchObserver):
    """τ̂_ext from q and the measured torques, sample by sample (one instance per robot stream).

    The same interface as ``MomentumObserver``: ``estimate``, ``update``, ``reset`` and ``context``;
    ``config`` is a ``MomentumObserverConfig`` with ``method`` ``split`` or ``auto`` (see the module
    docstring).
    """

    def __init__(self, model: RobotModel, config: MomentumObserverConfig) -> None:
        self.config = config
        self.model = model
        self._plant = model.plant
        self._context = model.create_context()  # at the keyframe's raw q: gravity, M, the wrench fit's Jacobian
        self._filtered_context = model.create_context()  # at (q_f, v_f): the dynamic part
        self._no_forces = MultibodyForces(self._plant)
        self.keyframe = Keyframe(config.keyframe_rad)
        """Where τ_g (and M) were last evaluated (``keyframes``); ``_context`` holds its positions."""
        self._reuse = False  # the last sample stayed near the keyframe
        self.position_noise_rad: np.ndarray | None = None
        """(7,) the joints' position noise learnt at the stream's start [rad] (None: not yet)."""
        self.velocity_noise_rad_s: np.ndarray | None = None
        """(7,) the streamed v's noise learnt there [rad/s] (None: not yet, or no v)."""
        # ``auto``: the classic observer runs beside while the noise is learnt, and takes over if v
        # turns out clean enough for it.
        self._momentum = (
            MomentumObserver(model, replace(config, method="momentum")) if config.method == "auto" else None
        )
        self._motion_hint = False  # the robot's word: it outlives a reset of the filters
        gear_ratios = [self._plant.GetJointActuatorByName(name).default_gear_ratio() for name in JOINT_NAMES]
        self.ripple = RippleModel(np.array(gear_ratios), config) if config.ripple_harmonics else None
        """The transmission ripple fitted while the arm moves (None without ``ripple_harmonics``)."""
        self._inverse_velocity = 1.0 / config.motion_velocity_rad_s
        self._inverse_acceleration = 1.0 / config.motion_acceleration_rad_s2
        self.reset()

    @property
    def context(self):
        """The plant context at the last sample's raw positions, or at the keyframe it stayed near."""
        return self._momentum.context if self._use_momentum else self._context

    @property
    def sample_context(self):
        """``context`` if it holds the last sample's raw positions exactly, else None (it holds the
        keyframe's): for the wrench fit, which evaluates the pad Jacobian there."""
        if self._use_momentum:
            return self._momentum.sample_context
        return None if self._reuse else self._context

    @property
    def keyframes(self) -> list[Keyframe]:
        """The keyframes of the estimators in use (this one's, and the momentum observer's beside it)."""
        return [self.keyframe] if self._momentum is None else [self.keyframe, self._momentum.keyframe]

    @property
    def method_in_use(self) -> str:
        """``learning`` (the stream's first ``noise_learning_s``), then ``split`` or ``momentum``."""
        if self._use_momentum:
            return "momentum"
        return "learning" if self._learning is not None else "split"

    @property
    def kinematic_bandwidth_hz(self) -> float:
        """The bandwidth of H in use [Hz] (the configured one until the position noise is learnt)."""
        return self._chain.omega / (2.0 * math.pi)

    @property
    def motion_weight(self) -> float:
        """β after the last sample: 0 while the arm holds still, 1 while it moves."""
        return self._beta

    def set_motion_hint(self, moving: bool) -> None:
        """A commanded motion runs (True) or has ended (False), as the robot reports it.

        While it runs, the torques go through the matched path whatever the kinematics show yet:
        the start of a motion, before the filtered kinematics reveal it (~10 ms), is where the split
        estimator otherwise shows the arm's inertial torques. After it ends, the usual hold and fade
        follow, from the kinematics."""
        self._motion_hint = bool(moving)
        if moving:
            self._beta = 1.0

    def reset(self) -> None:
        """Forgets the history; the next sample starts the filters at rest there."""
        self._t_prev: float | None = None
        self._v_prev: np.ndarray | None = None  # the momentum observer's stream: for telling motion
        self._fast: np.ndarray | None = None
        self._beta = 0.0
        self._slow = True  # the last sample's filtered joint speeds within motion_velocity_rad_s
        self._last_motion_t = -math.inf
        self._set_chain(ChainFilter(self.config.kinematic_order, self.config.kinematic_bandwidth_hz))
        self._use_momentum = False
        self._momentum_provisional = False
        self.keyframe.clear()
        self._reuse = False
        if self._momentum is not None:
            self._momentum.reset()
        if self.ripple is not None:
            self.ripple.clear()
        self._learning: list[tuple[float, np.ndarray, np.ndarray]] | None = None
        self._learning_v: RunningPositionNoise | None = None

    def _set_chain(self, chain: ChainFilter) -> None:
        """Uses ``chain``, on [q (7) | s (7)]: the kinematics and the static torque through the same H."""
        self._chain = chain
        lead = (
            lead_for(chain.order, self.kinematic_bandwidth_hz, self.config.gain) if self.config.kinematic_lead else 0.0
        )
        self.lead_s = lead
        """The lead applied to H's outputs [s] (0 without ``kinematic_lead``)."""
        self._readout = readout_matrix(chain, lead)
        if self.ripple is not None:
            self.ripple.stop()  # its chain is H's, at the new bandwidth from the next sample

    def _restart(self, t: float, q: np.ndarray, s: np.ndarray, v: np.ndarray | None) -> None:
        if self._momentum is not None:
            self._momentum.reset()
        self._chain.reset(np.concatenate([q, s]))
        self._fast = s.copy()
        if self.ripple is not None:
            self.ripple.stop()
        self._beta = 0.0
        self._slow = True
        self._last_motion_t = -math.inf
        self._learning = [(t, q, s, v)] if self.config.adapt_bandwidth or self._momentum is not None else None
        self._learning_v = None
        if self._momentum is not None and v is not None:
            self._learning_v = RunningPositionNoise()  # v's noise, while every sample carries v
            self._learning_v.add(v)

    def _velocity_is_clean(self, mass_matrix: np.ndarray, dt: float) -> bool:
        """Whether every sample so far carried v and the momentum observer would make its noise
        small enough (``momentum_noise`` within ``dynamic_noise_nm``); records the noise."""
        if self._learning_v is None:
            self.velocity_noise_rad_s = None
            return False
        # The same third-difference statistic as for q: white noise on v, not the arm's motion.
        self.velocity_noise_rad_s = self._learning_v.noise()
        noise = momentum_noise(mass_matrix, self.velocity_noise_rad_s, dt, self.config.gain)
        return noise <= self.config.dynamic_noise_nm

    def _learn_noise(self, t: float, q: np.ndarray, s: np.ndarray, v: np.ndarray | None) -> None:
        """Collects the stream's first ``noise_learning_s``; then sets H's bandwidth from the position
        noise and, for ``auto``, hands over to the momentum observer if v is clean enough.

        With ``auto`` a provisional verdict on v, every 4 samples from the 4th on, lets a clean
        stream use the momentum observer within milliseconds of its start (a noisy v is plain from
        a single third difference: ~1e-3 rad/s against ~1e-9 for an exact one)."""
        learning = self._learning
        learning.append((t, q, s, v))
        if self._learning_v is not None:
            if v is None:
                self._learning_v = None  # a sample without v: v cannot be used for this stream
            else:
                self._learning_v.add(v)
        config = self.config
        done = t - learning[0][0] >= config.noise_learning_s and len(learning) >= MIN_LEARNING_SAMPLES
        if self._momentum is not None and not done and len(learning) % 4 == 0:
            times = np.array([learning[0][0], learning[-1][0]])
            dt = float(np.diff(times)[0]) / (len(learning) - 1)
            self._momentum_provisional = self._velocity_is_clean(
                self.keyframe.mass_matrix(self._plant, self._context), dt
            )
        if not done:
            return
        self._learning = None
        self._momentum_provisional = False
        times = np.array([sample[0] for sample in learning])
        dt = float(np.median(np.diff(times)))
        mass_matrix = self.keyframe.mass_matrix(self._plant, self._context)
        self.position_noise_rad = np.maximum(
            position_noise(np.array([sample[1] for sample in learning])), POSITION_NOISE_FLOOR_RAD
        )
        clean = self._momentum is not None and self._velocity_is_clean(mass_matrix, dt)
        self._learning_v = None
        if clean:
            self._use_momentum = True  # it has run on every sample since the start: no jump
            return
        if not config.adapt_bandwidth:
            return
        bandwidth = choose_kinematic_bandwidth(
            self.position_noise_rad,
            mass_matrix,
            dt,
            order=config.kinematic_order,
            budget_nm=config.dynamic_noise_nm,
            range_hz=config.kinematic_bandwidth_range_hz,
            lead_of=(lambda hz: lead_for(config.kinematic_order, hz, config.gain))
            if config.kinematic_lead
            else (lambda hz: 0.0),
        )
        if abs(bandwidth - self.kinematic_bandwidth_hz) > 0.02 * bandwidth:
            # Run the new filter over the whole window from the stream's start, as if it had been
            # there all along: its state is then consistent with the motion (a filter started at
            # rest mid-motion would ring at ω² times the lag it finds, tens of N·m at 100 Hz).
            chain = ChainFilter(config.kinematic_order, bandwidth)
            chain.reset(np.concatenate(learning[0][1:3]))
            for k in range(1, len(learning)):
                chain.step(learning[k][0] - learning[k - 1][0], np.concatenate(learning[k][1:3]))
            self._set_chain(chain)

    def update(self, t: float, q: np.ndarray, v: np.ndarray | None, tau_measured: np.ndarray) -> np.ndarray:
        """The filters' step, one sample: τ̂_ext [N·m], (7,), after the sample at time ``t`` [s]
        (``estimate`` runs it over a batch).

        q [rad] and tau_measured [N·m] are (7,) arrays in Drake's sign convention; v [rad/s] is used
        only by ``auto`` once it has been found clean (see the module docstring). Raises ValueError
        when ``t`` does not increase.
        """
        config = self.config
        t_prev = self._t_prev
        if t_prev is not None and not t > t_prev:
            raise ValueError(f"t must increase: {t!r} after {t_prev!r}")
        if self._use_momentum:
            if v is not None and t - t_prev <= config.max_gap_s:
                self._t_prev = t
                self._motion_from_velocity(t, t - t_prev, v)
                return self._momentum.update(t, q, v, tau_measured)
            t_prev = None  # v stopped coming, or a gap: learn the stream again
            self.reset()
        self._t_prev = t
        key = self.keyframe
        # Reused only while the last sample's filtered speeds were below the motion threshold: C v is
        # left out then. Not β: it stays up for motion_hold_s after a motion, while the arm is still.
        self._reuse = reuse = key.near(q, still=self._slow)
        if reuse:
            gravity = key.gravity  # holding still: the keyframe's (the context stays there)
        else:
            plant, context = self._plant, self._context
            plant.SetPositions(context, q)
            gravity = plant.CalcGravityGeneralizedForces(context)
            key.move_to(q, gravity)
        s = -tau_measured - gravity
        restart = t_prev is None or t - t_prev > config.max_gap_s
        dt = None
        if restart:
            # Stream start or a gap the filters should not bridge: start at rest at this sample.
            self._restart(t, q, s, v)
        else:
            dt = t - t_prev
            self._chain.step(dt, np.concatenate([q, s]))
            self._fast += (1.0 - math.exp(-config.gain * dt)) * (s - self._fast)
            self._update_motion_weight(t, dt)
        if self._learning is not None:
            momentum = None
            if self._momentum is not None:
                # Beside, in case v proves clean; a stream that leaves v out once cannot use it.
                momentum = None if v is None else self._momentum.update(t, q, v, tau_measured)
                if v is None:
                    self._momentum.reset()
            if not restart:
                self._learn_noise(t, q, s, v)
                if self._use_momentum or (self._momentum_provisional and momentum is not None):
                    return momentum
        out = self._readout @ self._chain.state
        beta = self._beta
        # Holding still: the fast static path and the dynamic part with the lead. Moving: both
        # through the plain H, in step. Between (a fade after a motion): the blend of the two.
        dynamic = self._dynamic(out[0:3, :NUM_JOINTS]) if beta < 1.0 else 0.0
        if beta == 0.0:
            if self.ripple is not None:
                self.ripple.stop()
            return self._fast + dynamic
        matched = out[3, NUM_JOINTS:] + self._dynamic(out[3:6, :NUM_JOINTS])
        if self.ripple is not None:
            # The gear's ripple through H, as fitted so far (learnt only while fully moving).
            def fast() -> np.ndarray:  # the fast path's τ̂, which the fit learns on (when it does)
                return self._fast + (dynamic if beta < 1.0 else self._dynamic(out[0:3, :NUM_JOINTS]))

            correction = self.ripple.step(
                self._chain, dt, q, out[4, :NUM_JOINTS], fast, learn=beta == 1.0 and self._learning is None
            )
            matched = matched - correction
        return (1.0 - beta) * (self._fast + dynamic) + beta * matched

    def estimate(self, batch: SampleBatch, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``BatchObserver.estimate``, with shortcuts that keep its numbers bit for bit: the leading
        samples of a batch that hold still near the keyframe are computed at once (a clean-v stream's
        by ``MomentumObserver.hold_block``, the split estimator's by ``_held_split_samples``), and a
        jittery stream's filter coefficients for the batch's steps together (``ChainFilter.prepare``)."""
        if len(batch) == 1 or self._t_prev is None:  # one sample per message, or the stream's start
            return super().estimate(batch, out)
        out = np.empty((len(batch), NUM_JOINTS)) if out is None else out
        motion = np.empty(len(batch))
        t = batch.t.tolist()
        steps = [t[0] - self._t_prev] + [b - a for a, b in itertools.pairwise(t)]  # from the sample before each
        if self._use_momentum:
            done = self._held_samples(batch, t, steps, out, motion)
        else:
            done = self._held_split_samples(batch, t, steps, out, motion)
            if done < len(batch):  # the coefficients of the steps update takes (the held run needs none)
                self._chain.prepare([dt for dt in steps[done:] if dt <= self.config.max_gap_s])
        if done == len(batch):
            return out, motion
        rest = batch[done:] if done else batch
        _, motion[done:] = super().estimate(rest, out[done:])
        return out, motion

    def _held_split_samples(
        self, batch: SampleBatch, t: list[float], steps: list[float], out: np.ndarray, motion: np.ndarray
    ) -> int:
        """How many leading samples of the batch the split estimator took at once, their τ̂_ext and
        motion weights (0) written into ``out`` and ``motion``: those that hold still near the keyframe
        while β stays 0 (the fast static path, nothing moving). ``update``'s numbers bit for bit: the
        filters' recursions run sample by sample as there (the chain's compiled: ``ChainFilter.run``),
        the read-outs and M(q_key) â for the samples together as stacked products (rounded as one
        product each). A sample that shows motion ends the run; the filters are set back to the sample
        before it, which ``update`` then takes."""
        key, config = self.keyframe, self.config
        if (
            self._learning is not None
            or self._beta != 0.0
            or self._motion_hint
            or not self._slow
            or not (min(steps) > 0 and max(steps) <= config.max_gap_s)
        ):
            return 0
        n = key.near_prefix(batch.q)
        if n == 0:
            return 0
        chain, gain = self._chain, config.gain
        start_state, start_input, fast = chain.state, chain.last_input, self._fast
        # The static torque and the filters' input, as update forms them (held near the keyframe: its τ_g).
        inputs = np.concatenate([batch.q[:n], -batch.tau_measured[:n] - key.gravity], axis=1)
        held_steps = np.array(steps[:n])
        stacked = chain.run(held_steps, inputs)  # (n, order, 14): the state after each sample
        # The fast path's lag, compiled: 1 − e^{−gain·dt} per step, as update's.
        fasts = np.empty((n, NUM_JOINTS))
        lag_run(fast, inputs[:, NUM_JOINTS:], held_steps, gain, fasts)
        # Motion as _update_motion_weight tells it: v̂ and â with the lead, their largest joint.
        plain = np.abs(np.matmul(self._readout[1:3], stacked[:, :, :NUM_JOINTS])).max(axis=2).tolist()
        taken = n
        for k, (speed, acceleration) in enumerate(plain):
            if self._shows_motion(speed, acceleration):
                taken = k
                break
        if taken < n:  # the filters back to the last sample taken (update takes the moving one)
            if taken == 0:
                chain.state, chain.last_input = start_state, start_input
                return 0
            chain.state, chain.last_input = stacked[taken - 1].copy(), inputs[taken - 1].copy()
        kinematics = np.matmul(self._readout, stacked[:taken])[:, 2, :NUM_JOINTS]
        dynamic = np.matmul(key.mass_matrix(self._plant, self._context), kinematics[:, :, None])[:, :, 0]
        out[:taken] = fasts[:taken] + dynamic
        motion[:taken] = 0.0
        self._fast = fasts[taken - 1].copy()
        key.count_near(taken, taken)
        self._reuse = True
        self._t_prev = t[taken - 1]
        if self.ripple is not None:
            self.ripple.stop()
        return taken

    def _held_samples(
        self, batch: SampleBatch, t: list[float], steps: list[float], out: np.ndarray, motion: np.ndarray
    ) -> int:
        """How many leading samples of the batch the momentum observer took at once (``hold_block``),
        their τ̂_ext and motion weights written into ``out`` and ``motion``; 0 (nothing changed) unless
        it runs on a clean v."""
        v = batch.v
        if v is None or self._v_prev is None:
            return 0
        if max(steps) > self.config.max_gap_s:
            return 0
        n = self._momentum.hold_block(t, steps, batch.q, v, batch.tau_measured, out)
        if n == 0:
            return 0
        # β sample by sample, as _motion_from_velocity tells it (its comparisons, for the samples at once).
        config, v = self.config, v[:n]
        previous_v = np.concatenate([self._v_prev[None, :], v[:-1]])
        moving = (np.abs(v).max(axis=1) > config.motion_velocity_rad_s) | (
            np.abs(v - previous_v).max(axis=1) > config.motion_acceleration_rad_s2 * np.array(steps[:n])
        )
        if self._beta == 0.0 and not self._motion_hint and not moving.any():
            motion[:n] = 0.0  # still, and faded out: _set_motion would change nothing
        else:
            for k, (t_k, dt_k, moving_k) in enumerate(zip(t[:n], steps[:n], moving.tolist(), strict=True)):
                self._set_motion(t_k, dt_k, moving_k)
                motion[k] = self._beta
        self._t_prev, self._v_prev = t[n - 1], v[-1]
        return n

    def _dynamic(self, kinematics: np.ndarray) -> np.ndarray:
        """M(q̂) â + C(q̂, v̂) v̂ by inverse dynamics with no applied forces; ``kinematics`` (3, 7).

        While the sample holds still near the keyframe: M(q_key) â, with C v̂ (quadratic in a tiny v̂)
        left out."""
        if self._reuse:
            return self.keyframe.mass_matrix(self._plant, self._context) @ kinematics[2]
        plant, filtered = self._plant, self._filtered_context
        plant.SetPositions(filtered, kinematics[0])
        plant.SetVelocities(filtered, kinematics[1])
        return plant.CalcInverseDynamics(filtered, kinematics[2], self._no_forces)

    def _motion_from_velocity(self, t: float, dt: float, v: np.ndarray) -> None:
        """β for the momentum observer's stream: its v is clean, so speed and Δv/dt tell motion."""
        v_prev = self._v_prev if self._v_prev is not None else v
        self._v_prev = v
        # Compared in v's own units (no divisions): this runs on every sample of a clean-v stream.
        config = self.config
        moving = np.abs(v).max() > config.motion_velocity_rad_s or (
            np.abs(v - v_prev).max() > config.motion_acceleration_rad_s2 * dt
        )
        self._set_motion(t, dt, bool(moving))

    def _set_motion(self, t: float, dt: float, moving: bool) -> None:
        """β: 1 at once on motion (or the robot's word of it); fades to 0 after a still spell."""
        if moving or self._motion_hint:
            self._last_motion_t = t
            self._beta = 1.0
        elif t - self._last_motion_t > self.config.motion_hold_s and self._beta > 0.0:
            self._beta *= math.exp(-dt / self.config.motion_fade_s)
            if self._beta < 1e-3:
                self._beta = 0.0

    def _update_motion_weight(self, t: float, dt: float) -> None:
        """β: 1 at once when the filtered kinematics show motion; fades to 0 after a still spell."""
        plain = self._readout[1:3] @ self._chain.state[:, :NUM_JOINTS]  # v̂, â with the lead: motion seen soonest
        speed, acceleration = np.abs(plain).max(axis=1).tolist()
        self._slow = speed * self._inverse_velocity <= 1.0
        self._set_motion(t, dt, self._shows_motion(speed, acceleration))

    def _shows_motion(self, speed: float, acceleration: float) -> bool:
        """Whether the filtered kinematics' largest joint speed [rad/s] or acceleration [rad/s²] is motion."""
        return speed * self._inverse_velocity > 1.0 or acceleration * self._inverse_acceleration > 1.0

    def state_size(self) -> int:
        """Length of ``state_vector`` (for a Drake system's discrete state)."""
        return 4 + NUM_JOINTS + (self._chain.order + 1) * 2 * NUM_JOINTS + 2 + 2 * NUM_JOINTS

    def state_vector(self) -> np.ndarray:
        """The filters' memory as one vector: [started, t_prev, β, last motion t, fast path (7),
        chain state (order × 14), chain input (14), slow, keyframe known, keyframe q (7), its τ_g (7)].
        Only for a fixed bandwidth and ``split``: the noise learning of ``adapt_bandwidth`` and
        ``auto`` keeps lists, not a vector."""
        if self._t_prev is None:
            return np.zeros(self.state_size())
        chain, key = self._chain, self.keyframe
        keyframe = np.zeros(1 + 2 * NUM_JOINTS) if key.q is None else np.concatenate([[1.0], key.q, key.gravity])
        slow = [1.0 if self._slow else 0.0]
        return np.concatenate(
            [
                [1.0, self._t_prev, self._beta, max(self._last_motion_t, -1e300)],
                self._fast,
                chain.state.ravel(),
                chain.last_input,
                slow,
                keyframe,
            ]
        )

    def set_state_vector(self, x: np.ndarray) -> None:
        """Restores what ``state_vector`` gave."""
        if x[0] < 0.5:
            self.reset()
            return
        n, m = self._chain.order, 2 * NUM_JOINTS
        self._t_prev, self._beta, self._last_motion_t = float(x[1]), float(x[2]), float(x[3])
        self._fast = np.array(x[4 : 4 + NUM_JOINTS])
        start = 4 + NUM_JOINTS
        self._chain.state = np.array(x[start : start + n * m]).reshape(n, m)
        self._chain.last_input = np.array(x[start + n * m : start + n * m + m])
        self._learning = self._learning_v = None
        if self.ripple is not None:
            # Not part of the vector (a Drake system keeps nothing else): the system runs without it.
            self.ripple.clear()
        # The keyframe is part of the memory (a Drake system keeps nothing else): the context goes
        # back there, and M there is evaluated again if needed (the same numbers: a function of q).
        start += n * m + m
        self._slow = bool(x[start] > 0.5)
        start += 1
        if x[start] < 0.5:
            self.keyframe.clear()
        else:
            q_key = x[start + 1 : start + 1 + NUM_JOINTS]
            self.keyframe.move_to(q_key, np.array(x[start + 1 + NUM_JOINTS : start + 1 + 2 * NUM_JOINTS]))
            self._plant.SetPositions(self._context, self.keyframe.q)


def make_observer(model: RobotModel, config: MomentumObserverConfig | None = None):
    """The observer ``config.method`` names: a SplitObserver (``auto``, ``split``) or a MomentumObserver."""
    config = config or MomentumObserverConfig()
    if config.method == "momentum":
        return MomentumObserver(model, config)
    return SplitObserver(model, config)
