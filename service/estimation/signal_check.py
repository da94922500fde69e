"""What a first idle log says about a robot's signals, and what the estimator will make of them.

A user records ~10 s of the arm standing still with nothing touching it, and ``check_signals``
reports the stream's timing, each joint's white noise, the idle external-torque offset and its
drift, which observer the estimator settles on and why, and the noise floor that results: the
lightest press the segmenter will see and how far a touch point scatters. Each problem found is
one line in ``SignalReport.warnings`` saying what to change; ``SignalReport.ok`` says whether the
robot is good enough to write digits on.

Sign conventions are Drake's (see ``observer``): at rest τ_measured = −τ_g(q) − τ_ext.
"""

import math
from dataclasses import dataclass

import numpy as np

from digitact.service.estimation.estimator import ContactEstimator, estimate_log
from digitact.service.estimation.split_observer import momentum_noise, position_noise
from digitact.service.logs import RobotLog
from digitact.service.models import RobotModel
from digitact.service.recognition.segmentation import SegmenterConfig

__all__ = [
    "DRIFT_SIGNIFICANCE",
    "GRAVITY_SIGN_MIN_NM",
    "MAX_DETECTION_THRESHOLD_N",
    "MAX_DRIFT_NM_PER_MIN",
    "MAX_DROPPED_FRACTION",
    "MAX_JITTER_FRACTION",
    "MAX_OFFSET_NM",
    "MAX_Q_SPAN_RAD",
    "MIN_CHECK_S",
    "MIN_DURATION_S",
    "RATE_RANGE_HZ",
    "SETTLE_S",
    "SignalReport",
    "check_signals",
    "linear_fit",
    "moving_average",
    "stream_timing",
]

RATE_RANGE_HZ = (100.0, 1000.0)
"""Sample rates the estimator is made for [Hz] (the simulator's sensor range; FRI streams 1 kHz).
Checked with 1 % slack, so a 1 kHz stream whose clock runs a little fast still passes."""
DROP_STEP_RATIO = 1.5
"""A step longer than this many median steps is a dropped sample (or more)."""
MAX_DROPPED_FRACTION = 0.01
"""More dropped samples than this fraction of the stream is worth a warning (the sensor model
drops 0.2 %); the estimator bridges gaps up to ``max_gap_s``, so it is not a failure."""
MAX_JITTER_FRACTION = 0.25
"""Jitter (std of the steps) above this fraction of the median step is worth a warning: the
estimator integrates the true, uneven steps, but a host that jittery also drops and bunches samples."""
MIN_CHECK_S = 1.0
"""Shorter logs cannot be checked [s]: the estimator learns the noise over its first 0.25 s, and
the noise floor is taken after ``SETTLE_S``."""
MIN_DURATION_S = 5.0
"""Shorter recordings get a warning [s]: the drift's slope and the stds scatter more."""
SETTLE_S = 0.5
"""The estimate's figures leave out this much of the start [s]: the observer's learning (0.25 s)
and its filters' start, as the segmenter's own learning period (0.5 s) does."""
MAX_DRIFT_NM_PER_MIN = 0.2
"""|drift| of τ_ext worth a warning [N·m/min]: twice the steepest thermal drift of the simulator's
sensor model (0.03 N·m over a 120 s period: 0.09 N·m/min, which 0.1 would flag on a healthy
robot). The baseline follows slower drifts."""
DRIFT_SIGNIFICANCE = 3.0
"""...and only a drift this many standard errors of its slope from 0 is: a noisy sensor's slope
over a few seconds scatters by more than the threshold, and that is noise, not drift."""
MAX_OFFSET_NM = 1.0
"""|idle τ_ext| worth a warning [N·m]: above the pose-dependent model error the baseline is made
to remove (the sensor model's 0.3 N·m std: 1 N·m is over 3σ), and about what a 0.2 kg payload
error at 0.5 m puts on the shoulder joints."""
MAX_Q_SPAN_RAD = 0.01
"""A joint whose q spans more than this over the log means the arm moved [rad]: far above
encoder noise (µrad) and a held arm's settling, far below any commanded motion."""
MAX_DETECTION_THRESHOLD_N = 0.8
"""The lightest press the segmenter must see [N]: people press 0.8–4 N (the writer model's range)."""
GRAVITY_SIGN_MIN_NM = 2.0
"""Joints whose gravity torque at the pose exceeds this [N·m] tell τ_measured's sign (the offsets,
~0.3 N·m, cannot hide it there)."""


@dataclass
class SignalReport:
    """What ``check_signals`` found in one log. Per-joint lists have 7 entries, joints 1–7."""

    # The stream.
    samples: int
    duration_s: float
    rate_hz: float
    """1 / the median step [Hz]."""
    jitter_s: float
    """Std of the steps that are not drops [s]."""
    dropped: int
    """Steps longer than DROP_STEP_RATIO median steps."""
    has_v: bool
    has_tau_ext: bool
    # The joints' white noise (third differences: blind to drift and slow motion).
    q_noise_rad: list[float]
    v_noise_rad_s: list[float] | None
    tau_measured_noise_nm: list[float]
    q_span_rad: list[float]
    """max − min of each joint's q [rad]."""
    gravity_nm: list[float]
    """τ_g(q) at the log's mean q [N·m] (Drake's sign: at rest τ_measured ≈ −τ_g)."""
    sign_inverted: bool
    """τ_measured follows +τ_g instead of −τ_g on the joints with large gravity torques."""
    # The estimator's τ_ext after SETTLE_S.
    offset_nm: list[float]
    """Mean of the estimated τ_ext per joint [N·m]."""
    drift_nm_per_min: list[float]
    """Least-squares slope of the estimated τ_ext per joint [N·m/min]."""
    drift_error_nm_per_min: list[float]
    """The slope's standard error [N·m/min]."""
    # What the estimator settled on.
    method: str
    """The observer in use at the end: ``momentum`` (v clean) or ``split``."""
    kinematic_bandwidth_hz: float
    lead_s: float
    position_noise_rad: list[float] | None
    """The q noise the observer learnt over its first 0.25 s [rad]."""
    velocity_noise_rad_s: list[float] | None
    """The v noise it learnt there [rad/s] (None: no v)."""
    momentum_noise_nm: float | None
    """What the momentum observer makes of v's noise, on the worst joint [N·m] (None: no v)."""
    momentum_budget_nm: float
    """The noise the momentum observer may have to be chosen (``dynamic_noise_nm``) [N·m]."""
    # The noise floor that results (about the least-squares line: drift is reported apart).
    tau_ext_noise_nm: list[float]
    fz_noise_n: float
    """Std of the pad wrench's Fz [N]."""
    touch_scatter_mm: list[float]
    """[x, y] std of the touch point a 1 N press would have (σ_My, σ_Mx over 1 N) [mm]."""
    fz_detection_noise_n: float
    """Std of Fz averaged over the segmenter's detection window: the σ it learns [N]."""
    k_sigma: float
    fz_floor_n: float
    detection_threshold_n: float
    """The segmenter's |Fz| start threshold: max(k_sigma σ, fz_floor_n) [N]: a press is seen from it."""
    warnings: list[str]
    ok: bool
    """No sign inversion, a press seen from MAX_DETECTION_THRESHOLD_N, rate in range, arm still."""

    @property
    def rate_in_range(self) -> bool:
        low, high = RATE_RANGE_HZ
        return 0.99 * low <= self.rate_hz <= 1.01 * high

    @property
    def moving(self) -> bool:
        return max(self.q_span_rad) > MAX_Q_SPAN_RAD


def stream_timing(t: np.ndarray) -> tuple[float, float, int]:
    """(median rate [Hz], jitter [s], dropped samples) of sample times ``t`` (N,).

    The jitter leaves out the drops' long steps: those are counted apart, and one drop would
    otherwise pass for more jitter than the host's timing has.
    """
    steps = np.diff(t)
    median = float(np.median(steps))
    long = steps > DROP_STEP_RATIO * median
    # A step of k median steps lost k − 1 samples.
    dropped = int(np.round(steps[long] / median).sum() - long.sum())
    regular = steps[~long]
    return 1.0 / median, float(regular.std()) if regular.size > 1 else 0.0, dropped


def linear_fit(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(mean, slope [per s], std about the line, the slope's standard error) of each column of ``x``
    (n, m) over ``t`` (n,); the error takes the residuals as white."""
    x = np.asarray(x, float).reshape(len(t), -1)
    centred_t = t - t.mean()
    mean = x.mean(axis=0)
    slope = centred_t @ (x - mean) / (centred_t @ centred_t)
    residual = x - mean - np.outer(centred_t, slope)
    spread = residual.std(axis=0)
    return mean, slope, spread, spread / math.sqrt(centred_t @ centred_t)


def moving_average(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """The mean of ``x`` (n,) over the samples within ``window_s`` before each (the newest
    included, at least it): the segmenter's detection signal."""
    n = len(t)
    sums = np.concatenate([[0.0], np.cumsum(x)])
    highs = np.arange(1, n + 1)
    lows = np.minimum(np.searchsorted(t, t - window_s, side="right"), highs - 1)
    return (sums[highs] - sums[lows]) / (highs - lows)


def _sign_inverted(tau_mean: np.ndarray, gravity: np.ndarray) -> bool:
    """Whether τ_measured follows +τ_g instead of −τ_g where gravity is large (False: cannot tell)."""
    large = np.abs(gravity) > GRAVITY_SIGN_MIN_NM
    # Right sign: τ ≈ −τ_g, so τ·τ_g < 0, weighted by the joints where gravity speaks loudest.
    return bool(large.any() and float(tau_mean[large] @ gravity[large]) > 0.0)


def check_signals(model: RobotModel, log: RobotLog, *, segmenter: SegmenterConfig | None = None) -> SignalReport:
    """Checks an idle log (``tau_measured`` required): see the module docstring.

    Runs a default ``ContactEstimator`` over the whole log. Raises ValueError for a log shorter
    than MIN_CHECK_S or without ``tau_measured``.
    """
    segmenter = segmenter or SegmenterConfig()
    if log.tau_measured is None:
        raise ValueError("key 'tau_measured': missing, and the check needs it")
    t = log.t
    duration = float(t[-1] - t[0])
    if duration < MIN_CHECK_S:
        raise ValueError(f"too short to check: {duration:.2f} s (needs at least {MIN_CHECK_S:g} s; record 10 s)")
    rate, jitter, dropped = stream_timing(t)
    dt = 1.0 / rate

    # The arm's pose and what gravity does there.
    plant, context = model.plant, model.create_context()
    q_mean = log.q.mean(axis=0)
    plant.SetPositions(context, q_mean)
    gravity = plant.CalcGravityGeneralizedForces(context)
    mass_matrix = plant.CalcMassMatrix(context)

    estimator = ContactEstimator(model)
    result = estimate_log(estimator, log)
    observer = estimator.observer
    observer_config = estimator.config.observer

    settled = t - t[0] >= SETTLE_S
    t_settled = t[settled]
    tau_ext = result["tau_ext"][settled]
    wrench = result["wrench"][settled]
    offset, slope, tau_ext_noise, slope_error = linear_fit(t_settled, tau_ext)
    _, _, wrench_noise, _ = linear_fit(t_settled, wrench)
    fz_window = moving_average(t, result["wrench"][:, 2], segmenter.smoothing_window_s)[settled]
    _, _, fz_detection_noise, _ = linear_fit(t_settled, fz_window)
    fz_detection_noise = float(fz_detection_noise[0])
    threshold = max(segmenter.k_sigma * fz_detection_noise, segmenter.fz_floor_n)

    v_noise = None if log.v is None else position_noise(log.v)
    learnt_v = observer.velocity_noise_rad_s
    # What the observer decided on (its own learnt noise), else what the whole log shows.
    basis = learnt_v if learnt_v is not None else v_noise
    momentum = None if basis is None else momentum_noise(mass_matrix, basis, dt, observer_config.gain)

    report = SignalReport(
        samples=log.num_samples,
        duration_s=duration,
        rate_hz=rate,
        jitter_s=jitter,
        dropped=dropped,
        has_v=log.v is not None,
        has_tau_ext=log.tau_ext is not None,
        q_noise_rad=position_noise(log.q).tolist(),
        v_noise_rad_s=None if v_noise is None else v_noise.tolist(),
        tau_measured_noise_nm=position_noise(log.tau_measured).tolist(),
        q_span_rad=np.ptp(log.q, axis=0).tolist(),
        gravity_nm=gravity.tolist(),
        sign_inverted=_sign_inverted(log.tau_measured.mean(axis=0), gravity),
        offset_nm=offset.tolist(),
        drift_nm_per_min=(60.0 * slope).tolist(),
        drift_error_nm_per_min=(60.0 * slope_error).tolist(),
        method=observer.method_in_use,
        kinematic_bandwidth_hz=float(observer.kinematic_bandwidth_hz),
        lead_s=float(observer.lead_s),
        position_noise_rad=None if observer.position_noise_rad is None else observer.position_noise_rad.tolist(),
        velocity_noise_rad_s=None if learnt_v is None else learnt_v.tolist(),
        momentum_noise_nm=momentum,
        momentum_budget_nm=float(observer_config.dynamic_noise_nm),
        tau_ext_noise_nm=tau_ext_noise.tolist(),
        fz_noise_n=float(wrench_noise[2]),
        # A push at (x, y) has Mx = y·Fz and My = −x·Fz: at 1 N, σ_x = σ_My / 1 N, σ_y = σ_Mx / 1 N.
        touch_scatter_mm=[1e3 * float(wrench_noise[4]), 1e3 * float(wrench_noise[3])],
        fz_detection_noise_n=fz_detection_noise,
        k_sigma=float(segmenter.k_sigma),
        fz_floor_n=float(segmenter.fz_floor_n),
        detection_threshold_n=float(threshold),
        warnings=[],
        ok=False,
    )
    report.warnings = _warnings(report)
    report.ok = (
        not report.sign_inverted
        and report.detection_threshold_n <= MAX_DETECTION_THRESHOLD_N
        and report.rate_in_range
        and not report.moving
    )
    return report


def _worst(values: list[float]) -> tuple[int, float]:
    """(joint number 1–7, value) of the largest |value|."""
    index = int(np.argmax(np.abs(values)))
    return index + 1, values[index]


def _warnings(report: SignalReport) -> list[str]:
    """One line per problem, each saying what to change."""
    out = []
    if report.sign_inverted:
        out.append(
            "sign of tau_measured looks inverted: Drake's convention is tau_measured = −τ_g(q) at rest; negate it"
        )
    if not report.rate_in_range:
        low, high = RATE_RANGE_HZ
        out.append(f"sample rate {report.rate_hz:.0f} Hz is outside {low:.0f}..{high:.0f} Hz: stream within it")
    if report.dropped > MAX_DROPPED_FRACTION * report.samples:
        out.append(
            f"{report.dropped} samples dropped ({100 * report.dropped / report.samples:.1f} %): "
            "check the network and the host's load"
        )
    step = 1.0 / report.rate_hz
    if report.jitter_s > MAX_JITTER_FRACTION * step:
        out.append(
            f"timing jitter {1e3 * report.jitter_s:.2f} ms is {100 * report.jitter_s / step:.0f} % of the step: "
            "poll the robot from a real-time thread or a less loaded host"
        )
    if report.moving:
        joint, span = _worst(report.q_span_rad)
        out.append(
            f"the arm moved during the recording (q spans {span:.2g} rad on joint {joint}): record with the arm still"
        )
    if report.duration_s < MIN_DURATION_S:
        out.append(f"recording is short ({report.duration_s:.1f} s): 10 s gives steadier figures")
    if report.has_v and report.method != "momentum":
        noise = (
            ""
            if report.momentum_noise_nm is None
            else f" (the momentum observer would make {report.momentum_noise_nm:.2f} N·m of it)"
        )
        out.append(
            f"velocity noise dominates{noise}: "
            "stream without v (it is not used; the estimator takes the velocity from q)"
        )
    drifts = [
        drift if abs(drift) > max(MAX_DRIFT_NM_PER_MIN, DRIFT_SIGNIFICANCE * error) else 0.0
        for drift, error in zip(report.drift_nm_per_min, report.drift_error_nm_per_min, strict=True)
    ]
    joint, drift = _worst(drifts)
    if drift != 0.0:
        out.append(
            f"offset drifts {drift:+.2f} N·m/min on joint {joint}: "
            "the baseline follows this, but check the sensor warm-up"
        )
    joint, offset = _worst(report.offset_nm)
    # With the sign inverted the offset is twice gravity: the sign warning already says what to do.
    if abs(offset) > MAX_OFFSET_NM and not report.sign_inverted:
        out.append(
            f"idle τ_ext offset {offset:+.2f} N·m on joint {joint}: "
            "the model (pad mass, payload) may not match the robot"
        )
    if report.detection_threshold_n > MAX_DETECTION_THRESHOLD_N:
        out.append(
            f"noise floor too high: a press is seen only from {report.detection_threshold_n:.2f} N "
            f"(people press {MAX_DETECTION_THRESHOLD_N:g}–4 N): find the noisy joints in the table and quieten them"
        )
    return out
