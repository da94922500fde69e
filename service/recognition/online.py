"""One robot's online chain: estimate → baseline → segment, sample by sample; the same offline and live.

Each sample goes through the ContactEstimator; the 13 channels
[τ_ext (7), F_P (6)] are baseline-corrected; the segmenter watches the
corrected Fz and τ₂; when a touch ends, its corrected channels come out as
a ``Touch`` with where it was (pad or arm link, by isolating the corrected
signals) and whether it is long enough to be a digit.

After a (re)start and after a touch is cut, the segmenter first learns the
noise floor (``SegmenterConfig.noise_learning_s``), and the pipeline learns
each joint's for the arm level over the same samples; a cut touch also
starts a new baseline, so the level shift that ran it to the cut is the new
zero.
"""

import logging
import math
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from digitact.service import compiled
from digitact.service.estimation.estimator import ContactEstimator, EstimateBlock, EstimatorConfig
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT, isolate_contact
from digitact.service.logs import RobotLog
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.recognition import quiet_run
from digitact.service.recognition.baseline import REFILL_FRACTION, BaselineConfig, SlidingBaseline, fifo_with_room
from digitact.service.recognition.model_error import ModelErrorEnvelope
from digitact.service.recognition.segmentation import NoiseLearner, Segment, Segmenter, SegmenterConfig
from digitact.service.samples import SampleBatch

__all__ = ["CHANNEL_NAMES", "OnlinePipeline", "PipelineConfig", "Touch", "TouchSamples", "touches_in_log"]

CHANNEL_NAMES = (*(f"tau{j}" for j in range(1, NUM_JOINTS + 1)), "Fx", "Fy", "Fz", "Mx", "My", "Mz")
RESETS_KEPT = 16
"""Estimator resets ``take_resets`` holds between two calls."""
ESTIMATE_NOT_FINITE = "the contact estimate is not finite (a singular fit or an overflow)"
"""Why the estimator was reset (``take_resets``)."""
FZ, TAU2 = NUM_JOINTS + 2, 1
QUIET_RUN_MIN = 2
"""Samples left in a block from which ``advance_runs`` tries a quiet run at once (one sample is cheaper
by the general path)."""

logger = logging.getLogger(__name__)


@dataclass
class PipelineConfig:
    """Settings of the online chain up to segmentation."""

    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig)
    press_span_fraction: float = 0.15
    """A digit's series spans where the press exceeds this fraction of its peak (the same rule at both ends)."""
    motion_onset_s: float = 0.03
    """A touch that began this little before the estimator saw the arm start to move is the motion's
    own inertial torque, not a contact (the split estimator shows it for ~10 ms, until its filtered
    kinematics reveal the motion): it is dropped [s]. A touch is confirmed (``touch_confirmed``) once it
    has lasted this long, or at once if the arm was already moving when it began."""

    moving_threshold_factor: float = 2.0
    """While the estimator takes the arm to be moving, a touch must be this many times above the
    thresholds learnt while it held still, and nothing learnt then counts as idle noise: a moving arm's
    estimate carries the gear's ripple, model error and its filters' remainders, which the idle noise
    does not (measured: 4 false touches in a 2 s swing at 1×, none at 2×, benchmarks/estimator_noise.py);
    a hand that stops a moving arm pushes well above it."""

    model_error_envelope: bool = True
    """While the arm moves, what the robot model's own error can explain is not counted as contact
    (``model_error``; its shares below): a real robot is off its model by a few per cent, and that error
    follows the pose faster than the baseline. Measured: a 2 s swing with every link 3 % heavier and the
    pad 10 % reported contact on 66 % of its samples without it, on none with it
    (benchmarks/estimator_noise.py). False turns it off (a lighter hand on a moving arm is then seen)."""

    model_error_share: float = 0.05
    """The envelope's share of the recent change in the whole torque the model attributes to the arm's
    weight and motion (τ_measured + τ̂_ext) since the baseline's samples: what the links' own parts
    (``link_mass_error_share``) leave out."""

    pad_mass_error_share: float = 0.15
    """While the arm moves, this share of the change in the weight the flange carries (the pad and the
    model's payload) as the pad's frame sees it is not counted as pad force either: they are weighed
    more roughly than the links (the simulator's model error draws the pad within ±10 %, the links
    within ±3 %)."""

    link_mass_error_share: float = 0.03
    """While the arm moves, this share of each link's gravity torques' change and of its inertial torques
    is not counted as contact either, link by link: links off their model in opposite directions cancel
    in τ_model, not in their errors (the simulator's model error draws each link's mass within ±3 %)."""

    def __post_init__(self) -> None:
        if not self.motion_onset_s >= 0:
            raise ValueError(f"motion_onset_s must be ≥ 0, got {self.motion_onset_s!r}")
        if not self.moving_threshold_factor >= 1:
            raise ValueError(f"moving_threshold_factor must be ≥ 1, got {self.moving_threshold_factor!r}")
        for name in ("model_error_share", "pad_mass_error_share", "link_mass_error_share"):
            if not 0 <= getattr(self, name) < 1:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Touch:
    """A finished touch and its baseline-corrected signals."""

    segment: Segment
    t: np.ndarray
    """(m,) sample times [s]."""
    channels: np.ndarray
    """(m, 13) corrected [τ1..τ7 (N·m), Fx, Fy, Fz (N), Mx, My, Mz (N·m)]."""
    contact_link: int
    """Where most of it was: PAD_CONTACT (8), an arm link 1..7, or NO_CONTACT."""
    is_digit: bool
    """On the pad and long enough to be a digit."""


class TouchSamples:
    """The samples of the touch in progress, in arrays grown by doubling: at a touch's end its
    channels are a slice, not thousands of rows stacked then (≈ 1.5 ms on the message that ends a
    digit, which its latency waits for)."""

    __slots__ = ("_q", "_t", "_x", "n")

    def __init__(self, capacity: int = 1024) -> None:
        self._t = np.empty(capacity)
        self._x = np.empty((capacity, len(CHANNEL_NAMES)))
        self._q = np.empty((capacity, NUM_JOINTS))
        self.n = 0

    def clear(self) -> None:
        """Forgets the samples (a new touch begins)."""
        self.n = 0

    def make_room(self, samples: int) -> None:
        """Room for ``samples`` more appends (``baseline.fifo_with_room``: the arrays doubled as needed)."""
        grown = fifo_with_room([self._t, self._x, self._q], 0, self.n, samples)
        if grown is not None:
            self._t, self._x, self._q = grown

    def append(self, t: float, channels: np.ndarray, q: np.ndarray) -> None:
        """One sample: its time [s], corrected channels (13,) and positions (7,)."""
        n = self.n
        if n == len(self._t):
            self.make_room(1)
        self._t[n] = t
        self._x[n] = channels
        self._q[n] = q
        self.n = n + 1

    def __len__(self) -> int:
        return self.n

    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, channels, q) whole (capacity rows): the quiet-run loop appends into them past ``n``."""
        return self._t, self._x, self._q

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t (n,), channels (n, 13), q (n, 7)): views, valid until the next ``append`` or ``clear``."""
        n = self.n
        return self._t[:n], self._x[:n], self._q[:n]


class OnlinePipeline:
    """Feeds samples through estimation, baseline and segmentation; returns touches as they end."""

    def __init__(self, model: RobotModel, config: PipelineConfig | None = None) -> None:
        self.config = config or PipelineConfig()
        self.estimator = ContactEstimator(model, self.config.estimator)
        self.baseline = SlidingBaseline(len(CHANNEL_NAMES), self.config.baseline)
        self.segmenter = Segmenter(self.config.segmenter)
        config = self.config
        self._model_error = (
            ModelErrorEnvelope(
                model,
                self.estimator.wrench_solver,
                config.model_error_share,
                config.pad_mass_error_share,
                config.link_mass_error_share,
            )
            if config.model_error_envelope
            else None
        )
        self._joint_threshold = np.asarray(self.config.estimator.isolation.joint_threshold_nm, float)
        self._joint_threshold2 = self._joint_threshold**2
        self._quiet_params = _quiet_params(self.config)
        compiled.warm_up()  # the chain's loops compiled (or loaded) here, not on the stream's first block
        self.reset()

    def reset(self) -> None:
        """Forgets the stream (e.g. a new robot connection)."""
        self.estimator.reset()
        self.baseline.reset()
        self.segmenter.reset()
        self._touch = TouchSamples()
        self._joint_variance: np.ndarray | None = None
        self._t_last = -math.inf
        self._level2 = self._joint_threshold2
        self._k_sigma2 = self.config.segmenter.k_sigma**2
        self._noise_t: float | None = None
        # The joints' noise in the segmenter's learning periods, on the samples it learns from.
        self._joint_learner = NoiseLearner(self.config.segmenter.noise_learning_s, NUM_JOINTS)
        # Touches cut at the maximum duration since the reset (each starts a new learning period), for
        # callers to count; each is also returned as a Touch whose segment has ``cut`` set.
        self.cut_touches = 0
        self.motion_onsets = 0
        """Touches dropped since the reset because the arm started moving under them."""
        self.estimator_resets = 0
        """Times since the reset the estimator's state stopped being finite and it was reset."""
        self._resets: deque[tuple[float, str, int]] = deque(maxlen=RESETS_KEPT)
        self._touch_start: tuple[float, bool] | None = None  # (t, whether the arm was moving then)
        self.quiet_samples = 0
        """Samples since the reset taken in quiet runs (``advance_runs``)."""
        self._was_moving = False
        if self._model_error is not None:
            self._model_error.stop()
        self.confirmed_now = False
        """Whether the last sample ``advance`` took confirmed the touch in progress (``touch_confirmed``
        turned True)."""

    def estimate(self, batch: SampleBatch) -> EstimateBlock:
        """The estimates of the batch's samples (``ContactEstimator.estimate``); each sample whose
        estimate was not finite is logged and counted (``estimator_resets``, ``take_resets``), and
        ``advance`` skips it: it is never averaged into the baseline nor segmented."""
        block = self.estimator.estimate(batch)
        for k in block.resets:
            self._note_reset(float(block.t[k]))
        return block

    def feed(self, batch: SampleBatch) -> tuple[EstimateBlock, list[Touch]]:
        """``estimate`` and ``advance`` over a batch: its estimates, and the touches that ended in it."""
        block = self.estimate(batch)
        return block, [touch for _, _, touch in self.advance(block, batch.q) if touch is not None]

    def advance(self, block: EstimateBlock, q: np.ndarray) -> Iterator[tuple[int, float, Touch | None]]:
        """Baseline, segmentation and touch bookkeeping for each sample of ``block`` in order (q (n, 7)
        its positions), the samples with non-finite estimates skipped: yields (k, its time [s], the touch
        that ended with sample k or None) after each, so a caller can act between samples (within a
        quiet run, ``advance_runs``, after the run: nothing a caller acts on changes inside one)."""
        times = block.t.tolist()
        for start, stop, _, touch in self.advance_runs(block, q):
            for k in range(start, stop):
                yield k, times[k], touch

    def advance_runs(
        self, block: EstimateBlock, q: np.ndarray, due: Callable[[], float] = lambda: math.inf
    ) -> Iterator[tuple[int, int, float, Touch | None]]:
        """``advance`` in runs: yields (start, stop, the time of sample stop − 1 [s], the touch that ended
        with it or None) after samples start..stop − 1. A run of several samples is quiet: no touch
        began or ended in it, none was confirmed (``_advance_quiet``), and none in a touch reaches the
        time ``due()`` gives (when the caller acts on a touch in progress, asked before each run), so
        nothing a caller acts on changed within it; each other sample is a run of one
        (``DigitRecognizer`` acts between them)."""
        raw, motion, resets, measured = block.raw, block.motion.tolist(), block.resets, block.tau_measured
        times = block.t.tolist()
        step = self._advance_sample
        n = len(times)
        k = 0
        while k < n:
            if resets and k in resets:
                k += 1
                continue
            stop = next((r for r in sorted(resets) if r > k), n) if resets else n
            if stop - k >= QUIET_RUN_MIN and quiet_run.COMPILED:  # in plain Python the loop costs more
                taken = self._advance_quiet(block, q, k, stop, due())
                if taken > k:
                    yield k, taken, times[taken - 1], None
                    k = taken
                    continue
            # The measured torques only while moving: the model-error envelope's (none while still).
            moving = motion[k] > 0.0
            t = times[k]
            yield (
                k,
                k + 1,
                t,
                step(t, q[k], raw[k], motion[k], measured[k] if moving and measured is not None else None),
            )
            k += 1

    def _advance_quiet(self, block: EstimateBlock, q: np.ndarray, start: int, stop: int, due_t: float) -> int:
        """Samples ``start``.. (before ``stop``) of ``block`` taken at once while they are quiet
        (``quiet_run.advance_quiet``: the numbers of ``_advance_sample``); in a touch, none at or past
        ``due_t`` [s] (when the caller acts on it). Returns the first sample not taken (``start``:
        none). Takes none unless the state is a quiet one: past the learning periods, the arm not just
        stopped, no model-error envelope running."""
        segmenter, baseline, touch = self.segmenter, self.baseline, self._touch
        if (
            self._was_moving
            or segmenter.learning_noise
            or (self._model_error is not None and self._model_error.active)
            or not self.config.segmenter.noise_time_constant_s > 0
        ):
            return start
        active = segmenter.in_contact
        if active and self._touch_start is None:
            return start
        samples = stop - start
        baseline.make_room(samples)
        segmenter.make_room(samples)
        touch.make_room(samples)
        Q = quiet_run
        state = np.zeros(Q.STATE_SIZE)
        segmenter.write_quiet_state(state)
        state[Q.J_HAS_VAR] = self._joint_variance is not None
        if self._noise_t is not None:
            state[Q.J_NOISE_T], state[Q.J_HAS_NOISE_T] = self._noise_t, 1.0
        state[Q.S_T_LAST] = self._t_last
        if active:
            state[Q.S_CONFIRMED], state[Q.S_TOUCH_T0] = self.touch_confirmed, self._touch_start[0]
            state[Q.S_DUE_T], state[Q.S_TOUCH_N] = due_t, touch.n
        b_index, b_value = baseline.quiet_index(), baseline.value.copy()
        w_index, w_sums = segmenter.quiet_window()
        j_var = np.empty(NUM_JOINTS) if self._joint_variance is None else self._joint_variance.copy()
        level2 = self._level2.copy()
        corrected = np.empty_like(block.raw)  # the run's corrected channels (a touch copies its own)
        b_times, b_values, b_sum = baseline.fifo()
        taken = quiet_run.advance_quiet(
            block.t, block.raw, block.motion, q, start, stop, corrected,
            b_times, b_values, b_index, b_sum, b_value, segmenter.window_rows(), w_index, w_sums,
            j_var, level2, self._joint_threshold2, *touch.buffers(), state, self._quiet_params,
        )  # fmt: skip
        if taken == start:
            return start
        baseline.set_quiet_index(b_index, b_value)
        values = state.tolist()
        segmenter.read_quiet_state(values, w_index, w_sums)
        if active:
            touch.n = int(values[Q.S_TOUCH_N])
        if values[Q.J_HAS_VAR]:
            self._joint_variance = j_var
        self._level2 = level2
        self._noise_t = values[Q.J_NOISE_T] if values[Q.J_HAS_NOISE_T] else None
        self._t_last = values[Q.S_T_LAST]
        self.confirmed_now = False
        self.quiet_samples += taken - start
        return taken

    def _note_reset(self, t: float) -> None:
        """The estimator restarted after a non-finite estimate at ``t`` [s] (inputs in range can still
        meet a singular fit or an overflow): counted and logged; the baseline and the segmenter go
        on."""
        self.estimator_resets += 1
        count = self.estimator_resets
        self._resets.append((t, ESTIMATE_NOT_FINITE, count))
        if count & (count - 1) == 0:  # the 1st, 2nd, 4th, 8th…: a stream that stays bad does not flood the log
            logger.warning(
                "the estimate at t = %.6g s is not finite: the estimator restarts from the next sample "
                "(%d resets since the stream began)",
                t,
                count,
                extra={"stream_t": t, "estimator_resets": count},
            )

    def take_resets(self) -> list[tuple[float, str, int]]:
        """The estimator resets since the last call, as (t [s], reason, count since the stream began);
        the last ``RESETS_KEPT`` only (a stream that stays bad is counted, not listed without bound)."""
        resets = list(self._resets)
        self._resets.clear()
        return resets

    @property
    def touch_confirmed(self) -> bool:
        """Whether a touch is in progress and confirmed: it has lasted ``motion_onset_s``, or the arm was
        already moving when it began (no motion onset can explain it then)."""
        start = self._touch_start
        return start is not None and (start[1] or self._t_last - start[0] >= self.config.motion_onset_s)

    @property
    def touch_start_t(self) -> float | None:
        """When the touch in progress began [s] (None when none is)."""
        return None if self._touch_start is None else self._touch_start[0]

    def _advance_sample(
        self, t: float, q: np.ndarray, raw: np.ndarray, motion: float, tau_measured: np.ndarray | None
    ) -> Touch | None:
        """Baseline, segmentation and touch bookkeeping for one estimated sample: ``raw`` (13,) is
        [τ_ext | pad wrench] at time ``t`` [s] and positions ``q``; ``motion`` the estimate's motion
        weight (``ContactEstimate.motion``); ``tau_measured`` (7,) the sample's measured torques while
        the arm moves (None while it holds still, and when the estimate is the robot's own: no
        model-error envelope then). Returns the touch that ended."""
        self.confirmed_now = False
        was_confirmed = self.touch_confirmed
        self._t_last = t
        was_touching = self.segmenter.in_contact
        moving = motion > 0.0
        if self._was_moving and not moving and not was_touching:
            # The motion is over: the baseline's window holds its samples (the model's error along the
            # way), and the arm may stand elsewhere now. A new window from here, the last value kept
            # until it has filled (a reset would leave no baseline while someone may already press).
            self.baseline.restart()
        # A press's own dynamics can look like motion to the estimator; only a motion outside a touch
        # has a window to drop at its end.
        self._was_moving = moving and not was_touching
        # The model-error envelope follows a motion (the measured torques come only while the arm moves).
        envelope, model_torque = self._model_error, None
        if envelope is not None:
            if tau_measured is None:
                if envelope.active:
                    envelope.stop()
                envelope = None
            else:
                model_torque = tau_measured + raw[:NUM_JOINTS]
                if not envelope.active:  # before the signal's baseline takes this sample: the same samples
                    envelope.start(self.baseline, q, model_torque)
        corrected = self.baseline.step(t, raw, frozen=was_touching)
        # What is segmented: while moving, the part of each channel beyond what model error can explain.
        signals = corrected
        if envelope is not None:
            bound = envelope.step(t, q, model_torque, frozen=was_touching)
            signals = np.copysign(np.maximum(np.abs(corrected) - bound, 0.0), corrected)
        if not self.baseline.ready:
            # Nothing to compare against yet (stream start): no touch can be told from an offset.
            return None
        tau = corrected[:NUM_JOINTS]
        learnt_now = False
        if self.segmenter.learning_noise:
            if self._learn_noise_floor(t, tau, corrected):
                return None
            learnt_now = True
        # A light press the segmenter saw at the last sample (|Fz| above its release level) is no noise.
        # (The baseline does take it: held out, the joints' offset changes between touches, which map
        # to Fz shifts of that size, stayed in the corrected signal and started touches that never
        # ended; taken in, the light start of a slow touch-down is lost, not the digit.)
        tau2 = tau * tau
        if not self.segmenter.in_contact and not moving and not self.segmenter.above_release:
            self._learn_joint_noise(t, tau2)
        else:
            # The memory runs on idle time, as the segmenter's: weighted by the touch's length, the
            # first sample after it would replace the learnt noise with its own τ² (levels at floors).
            self._noise_t = t
        # While the arm moves, the detection signals count for 1/factor: thresholds factor times higher.
        scale = 1.0 / self.config.moving_threshold_factor if moving else 1.0
        if signals is not corrected:
            tau2 = signals[:NUM_JOINTS] ** 2
        # max_j |τ_j| / level_j, from squares (level² is kept up to date by the noise estimate).
        arm_level = math.sqrt(max((tau2 / self._level2).tolist())) * scale  # max of a list: 1/5 of ndarray.max
        ended = self.segmenter.step(t, signals[FZ] * scale, signals[TAU2] * scale, arm_level, learn=not moving)
        if learnt_now:
            self._report_noise_floor(t)
        if self.segmenter.in_contact and not was_touching:
            self._touch_start = (t, motion > 0.0)
        elif (
            self.segmenter.in_contact
            and not self._touch_start[1]
            and motion > 0.0
            and t - self._touch_start[0] <= self.config.motion_onset_s
        ):
            # The arm began to move under a touch that just began: the touch was its inertia.
            self.segmenter.abort()
            self._touch_start = None
            self.motion_onsets += 1
            logger.debug("dropped a touch at a motion onset", extra={"stream_t": t})
            return None
        if self.segmenter.in_contact or ended is not None:
            if not was_touching:
                self._touch.clear()
            self._touch.append(t, corrected, q)
        if ended is not None and ended.cut:
            # Too long for a touch: more likely the signal's level moved (a payload, a drift) or the
            # noise rose above the thresholds. Start a new baseline from here rather than stay frozen
            # on the old one, and learn the noise again (the segmenter has gone back to learning): the
            # same shift cannot start the next touch, and that can start only after a learning period.
            self.baseline.reset()
            self._joint_learner.reset()
            self.cut_touches += 1
            logger.warning(
                "a touch ran to the %.3g s cut (the level moved, or the noise is above the thresholds): "
                "a new baseline, and the noise floor is learnt again (%d cut touches since the start)",
                self.config.segmenter.max_duration_s,
                self.cut_touches,
                extra={"stream_t": t},
            )
        if ended is not None:
            self._touch_start = None
            return self._finish(ended)
        self.confirmed_now = self.touch_confirmed and not was_confirmed
        return None

    def _learn_noise_floor(self, t: float, tau: np.ndarray, corrected: np.ndarray) -> bool:
        """In the segmenter's learning period: learns the sample as noise (joints here, Fz and τ₂ in the
        segmenter) and returns True; at the first sample past the period, sets the joints' levels from
        what was learnt and returns False (the sample is then segmented as usual)."""
        segmenter = self.segmenter
        if segmenter.learning_noise_at(t):
            if not self._joint_learner.started:
                logger.info(
                    "learning the noise floor (%.3g s): no touch is segmented meanwhile",
                    self.config.segmenter.noise_learning_s,
                    extra={"stream_t": t},
                )
            self._joint_learner.add(t, tau)
            self._noise_t = t
            # No arm level while its joint levels are learnt: one on the levels of before (the floors,
            # after a start) would, on noisy joints, leave samples in the detection window that start
            # a touch at the first sample past the period.
            segmenter.step(t, corrected[FZ], corrected[TAU2], 0.0)
            return True
        self._joint_variance = self._joint_learner.variance()
        self._set_joint_levels()
        return False

    def _report_noise_floor(self, t: float) -> None:
        if not self._joint_learner.started:
            return  # no learning period (noise_learning_s = 0)
        fz, tau2 = self.segmenter.thresholds()
        logger.info(
            "noise floor learnt: touches start above |Fz| %.3g N, |τ₂| %.3g N·m, or a joint above %s N·m",
            fz,
            tau2,
            np.array2string(self.joint_levels(), precision=3, separator=", "),
            extra={"stream_t": t},
        )

    def joint_levels(self) -> np.ndarray:
        """(7,) each joint's level for the arm level [N·m]: its contact threshold, raised to k·σ of its
        learnt idle noise."""
        return np.sqrt(self._level2)

    def current_touch_link(self) -> int:
        """Where the touch in progress is so far (its mean signal isolated), or NO_CONTACT when none is
        or it is unclear."""
        if not self.segmenter.in_contact or not len(self._touch):
            return NO_CONTACT
        _, x, q = self._touch.arrays()
        return self._isolate_mean(q, x)

    def _learn_joint_noise(self, t: float, tau2: np.ndarray) -> None:
        """One idle sample's squared joint torques ``tau2`` (7,) into the joints' noise variance."""
        dt = 0.0 if self._noise_t is None else t - self._noise_t
        self._noise_t = t
        if self._joint_variance is None:
            self._joint_variance = tau2
        else:
            weight = min(dt / self.config.segmenter.noise_time_constant_s, 1.0)
            self._joint_variance = self._joint_variance + weight * (tau2 - self._joint_variance)
        self._set_joint_levels()

    def _set_joint_levels(self) -> None:
        # Each joint's contact threshold, raised to k·σ of its idle noise where that is higher (a low
        # sample rate passes more of the sensors' noise through the observer); squared.
        if self._joint_variance is None:
            self._level2 = self._joint_threshold2
        else:
            self._level2 = np.maximum(self._joint_threshold2, self._k_sigma2 * self._joint_variance)

    def _isolate_mean(self, q: np.ndarray, corrected: np.ndarray) -> int:
        """Where a touch is, from its samples' mean: q (m, 7) and corrected channels (m, 13).

        One decision on the mean corrected τ, not a vote over samples: a light press's per-sample
        touch point scatters past the pad's edge at real sensor noise (±5 cm at 1 N, 100 Hz), and
        then the samples vote for the arm; the mean of a stroke is a wrench at its mean point, on the
        pad. Measured on 60 realistic sessions: 540 of 540 digits on the pad against 528 by vote, and
        the 74 hands on the arm on the right link either way."""
        tau = corrected[:, :NUM_JOINTS].mean(axis=0)
        wrench, residual = self.estimator.wrench_solver.solve(np.median(q, axis=0)[None], tau[None])
        return isolate_contact(
            tau, wrench[0], float(residual[0]), self.config.estimator.isolation, self._joint_threshold
        )

    def _kept(self, segment: Segment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The touch's (t, channels, q) up to ``segment``'s end, its last sample above the release
        threshold: the merge-gap tail dropped (copies: the buffers are reused by the next touch)."""
        t, x, q = self._touch.arrays()
        keep = t <= segment.t_end
        return t[keep], x[keep], q[keep]

    def _finish(self, segment: Segment) -> Touch:
        t, x, q = self._kept(segment)
        link = self._isolate_mean(q, x) if len(t) else NO_CONTACT
        is_digit = link == PAD_CONTACT and segment.duration >= self.config.segmenter.min_duration_s
        if is_digit:
            t, x = _press_span(t, x, self.config.press_span_fraction)
        return Touch(segment=segment, t=t, channels=x, contact_link=link, is_digit=is_digit)

    def pending_digit_series(self) -> tuple[Segment, np.ndarray, np.ndarray] | None:
        """While the touch in progress is ``ending`` (below the release level, within the merge gap):
        the segment it ends as if the signal stays down, and the (t, channels) its digit would be
        classified on (what ``_finish`` gives a digit), so a caller may classify it ahead; None
        otherwise. Changes no state. Whether it is a digit at all (its place) is decided at its end."""
        segment = self.segmenter.pending_segment()
        if segment is None or segment.duration < self.config.segmenter.min_duration_s:
            return None
        t, x, _ = self._kept(segment)
        if not len(t):
            return None
        t, x = _press_span(t, x, self.config.press_span_fraction)
        return segment, t, x


def _quiet_params(config: PipelineConfig) -> np.ndarray:
    """The settings ``quiet_run.advance_quiet`` reads, in its order (a fixed threshold of None as NaN)."""
    baseline, segmenter = config.baseline, config.segmenter
    params = np.empty(quiet_run.PARAMS_SIZE)
    params[:] = (
        baseline.guard_s,
        baseline.window_s,
        REFILL_FRACTION * baseline.window_s,
        segmenter.smoothing_window_s,
        segmenter.smoothing_min_samples,
        segmenter.release_fraction,
        segmenter.noise_time_constant_s,
        segmenter.k_sigma,
        segmenter.fz_floor_n,
        segmenter.tau2_floor_nm,
        math.nan if segmenter.fz_threshold_n is None else segmenter.fz_threshold_n,
        math.nan if segmenter.tau2_threshold_nm is None else segmenter.tau2_threshold_nm,
        segmenter.k_sigma**2,
        segmenter.max_duration_s,
        segmenter.merge_gap_s,
        config.motion_onset_s,
    )
    return params


def _press_span(t: np.ndarray, x: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The part of a pad touch where the (lightly smoothed) press exceeds ``fraction`` of its peak.

    The segmenter's start and end rules differ (a higher start threshold, a hold at the end), so a
    touch's raw span is not symmetric in time; cropping by one rule on both ends makes a digit drawn
    backwards the time-reverse of one drawn forwards, which reversal augmentation relies on.
    """
    press = -np.convolve(x[:, FZ], np.ones(5) / 5, mode="same")
    peak = press.max(initial=0.0)
    if peak <= 0.0:
        return t, x
    above = np.flatnonzero(press >= fraction * peak)
    if above.size < 2:
        return t, x
    return t[above[0] : above[-1] + 1], x[above[0] : above[-1] + 1]


def touches_in_log(model: RobotModel, log: RobotLog, config: PipelineConfig | None = None) -> list[Touch]:
    """Every touch the online chain finds in a robot log, in order."""
    pipeline = OnlinePipeline(model, config)
    return [touch for batch in log.batches() for touch in pipeline.feed(batch)[1]]
