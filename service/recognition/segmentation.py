"""Threshold segmentation of touches, as the paper's rule with hysteresis and timing guards.

A touch starts when the baseline-corrected |τ₂| or |Fz| (averaged over a short
window) exceeds its threshold, and ends when both stay below a lower one (hysteresis) for longer
than a short gap (so a finger that lightens for an instant does not split a
digit). Touches shorter than a minimum are not digits (taps); a touch is cut
at a maximum duration. Thresholds are k·σ of the idle noise, learnt while
nothing touches, and never below a floor; each can be overridden.

After a (re)start, and after a touch is cut, no touch starts for a learning
period in which the segmenter only learns the noise of what it sees (robustly:
a finger may already be pressing): thresholds on floors that the noise exceeds
would start a touch that never ends, and a cut touch would be followed by
another from the same noise or level, for ever.
"""

import math
from dataclasses import dataclass

import numpy as np

from digitact.service.recognition import quiet_run
from digitact.service.recognition.baseline import fifo_with_room

__all__ = ["NoiseLearner", "Segment", "Segmenter", "SegmenterConfig"]

RESUM_EVERY = 1000
"""Samples between exact recomputations of the detection window's running sums."""
WINDOW_CAPACITY = 256
"""Rows the detection window's array holds before it grows (a 10 ms window at 1 kHz holds 10)."""

LEARNING_PIECES = 5
"""The learning period is cut into this many stretches of equal time, each with its own variance."""
OUTLIER_RATIO = 4.0
"""A stretch whose variance is above this many times the stretches' median is not idle noise."""


@dataclass
class SegmenterConfig:
    """Settings of the segmenter."""

    k_sigma: float = 6.0
    """Start threshold in multiples of the idle noise's standard deviation."""
    fz_floor_n: float = 0.3
    """The |Fz| start threshold is never below this [N]."""
    tau2_floor_nm: float = 0.15
    """The |τ₂| start threshold is never below this [N·m]."""
    fz_threshold_n: float | None = None
    """Fixed |Fz| start threshold [N], instead of the learnt one."""
    tau2_threshold_nm: float | None = None
    """Fixed |τ₂| start threshold [N·m], instead of the learnt one."""
    release_fraction: float = 0.5
    """A touch ends below this fraction of the start threshold (hysteresis)."""
    merge_gap_s: float = 0.01
    """Drops below the end threshold shorter than this do not end a touch [s]; a digit is known to be
    over this long after lift-off. The paper's users draw each digit without lifting the finger and
    its segmenter ends a touch as soon as the signal falls below the threshold; this bridges a press
    that lightens for an instant (with the detection window, lifts up to ~20 ms). Raise it for writers
    who lift briefly mid-stroke, at that much more latency; keep it well under the pause between the
    two taps of a double tap (~100 ms)."""
    min_duration_s: float = 0.3
    """Shorter touches are reported as taps, not digits [s]."""
    max_duration_s: float = 6.0
    """A touch is cut here [s]."""
    noise_time_constant_s: float = 2.0
    """Memory of the idle-noise estimate [s]."""
    noise_learning_s: float = 0.5
    """After a (re)start and after a cut touch, no touch starts for this long [s] while the idle noise is
    learnt: on the floors, before the noise is known, noise above them starts a touch that never ends
    (and noise is only learnt while idle), so the stream would be cut touch after cut touch. 0: none
    (the first touch may start with the first sample; only for clean streams)."""
    smoothing_window_s: float = 0.01
    """The detection signals are the mean over this window [s] (at least the newest sample): a digit's
    force changes over tenths of a second, sensor noise over milliseconds. A moving average cuts
    white noise as √(samples) and, unlike a first-order filter of the same noise cut (~25 Hz
    bandwidth, which takes ~30 ms to fall from a 3 N press to the release level), has fully let go
    of a press one window after lift-off."""
    smoothing_min_samples: int = 4
    """...and over at least this many samples: at 100 Hz the 10 ms window holds one sample, whose noise
    set the thresholds (a 1 N press barely cleared 6σ there); four samples halve it, at 40 ms of window."""

    def __post_init__(self) -> None:
        if not (isinstance(self.smoothing_min_samples, int) and self.smoothing_min_samples >= 1):
            raise ValueError(f"smoothing_min_samples must be an integer ≥ 1, got {self.smoothing_min_samples!r}")
        for name in ("merge_gap_s", "smoothing_window_s", "noise_time_constant_s", "noise_learning_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be ≥ 0, got {getattr(self, name)!r}")
        if not 0 < self.release_fraction <= 1:
            raise ValueError(f"release_fraction must be in (0, 1], got {self.release_fraction!r}")
        if not self.max_duration_s > self.min_duration_s >= 0:
            raise ValueError("min_duration_s must be ≥ 0 and below max_duration_s")


@dataclass(frozen=True)
class Segment:
    """One touch: sample indices [start, end] (inclusive) and times, on the stream's clock."""

    start: int
    end: int
    t_start: float
    t_end: float
    cut: bool = False
    """Ended by the maximum duration, not by a release."""

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


class NoiseLearner:
    """The idle-noise variance of a few signals over a learning period of ``duration_s`` from the first sample.

    Robust to what is not noise, as the signal need not be idle while it learns: the period is cut
    into LEARNING_PIECES stretches of equal time, each stretch's variance is taken about its own mean,
    and the noise is, per signal, the mean of the stretches' variances leaving out those above
    OUTLIER_RATIO times their median. A finger already pressing when the stream starts is a level,
    not a spread, and is not learnt; a press or a lift within the period (a step), a tap or a spike
    spoils only the stretch it falls in, and the median that tells the spoiled ones stays clean with
    up to two of five spoiled.

    Not a median-based σ over the whole period (the MAD): it breaks down when a step falls near the
    period's middle. Not first differences: they tell the signal's variance only for white noise, and
    the estimator's is coloured. Not the median of the stretches' variances alone: it comes out lower
    (a median of variances is below their mean) and scatters more. The price of taking each stretch
    about its own mean: that mean takes a little of coloured noise with it (σ comes out a few % low
    for 0.1 s stretches of the 10 ms moving average), which the idle tracking that follows (mean
    squares, ``noise_time_constant_s``) does not have. Nothing is kept but each stretch's count,
    mean and sum of squared deviations.
    """

    def __init__(self, duration_s: float, channels: int) -> None:
        self.duration_s = duration_s
        self._channels = channels
        self.reset()

    def reset(self) -> None:
        """Forgets what was learnt: the next sample starts a new period."""
        self._t0: float | None = None
        self._count = np.zeros(LEARNING_PIECES)
        self._mean = np.zeros((LEARNING_PIECES, self._channels))
        self._m2 = np.zeros((LEARNING_PIECES, self._channels))

    @property
    def started(self) -> bool:
        """Whether the period has its first sample."""
        return self._t0 is not None

    def takes(self, t: float) -> bool:
        """Whether a sample at ``t`` falls in the period (any does before the first; none if it lasts 0 s)."""
        return self.duration_s > 0 and (self._t0 is None or t - self._t0 < self.duration_s)

    def add(self, t: float, x) -> None:
        """Learns one sample ``x`` (channels,) at ``t`` (``takes(t)`` must hold)."""
        if self._t0 is None:
            self._t0 = t
        piece = min(int((t - self._t0) / self.duration_s * LEARNING_PIECES), LEARNING_PIECES - 1)
        # Welford's update: exact however large a press's offset is next to the noise.
        x = np.asarray(x, float)
        self._count[piece] += 1
        delta = x - self._mean[piece]
        self._mean[piece] += delta / self._count[piece]
        self._m2[piece] += delta * (x - self._mean[piece])

    def variance(self) -> np.ndarray | None:
        """(channels,) the learnt variances; None when no stretch has two samples."""
        full = self._count >= 2
        if not full.any():
            return None
        variances = self._m2[full] / (self._count[full, None] - 1)
        # Never none: the lower middle variance is at most the median.
        idle = variances <= OUTLIER_RATIO * np.median(variances, axis=0)
        return (variances * idle).sum(axis=0) / idle.sum(axis=0)


class Segmenter:
    """Per-sample touch detection on the corrected Fz and τ₂. ``step`` returns a Segment when one ends.

    It starts (and, after a cut touch, starts again) in its learning period (``learning_noise``): for
    ``noise_learning_s`` from the first sample it sees, it learns the noise and starts no touch."""

    def __init__(self, config: SegmenterConfig | None = None) -> None:
        self.config = config or SegmenterConfig()
        self.reset()

    def reset(self) -> None:
        self._k = -1
        self._t_prev: float | None = None
        # Plain floats, not arrays: this runs once per sample per robot.
        self._variance: tuple[float, float] | None = None  # idle variance of (Fz, τ₂), None until learnt
        self._active = False
        self.above_release = False
        """Whether the last idle sample's |Fz| was above its release level (but nothing above a start
        threshold): a press still too light to start a touch, which is not learnt as noise."""
        self._start: tuple[int, float] | None = None
        self._last_above: tuple[int, float] | None = None
        # The detection window: rows [head, tail) of (t, fz, τ₂, arm level), and the running sums of the
        # last three. Arrays, not a deque of tuples, so that the quiet-run kernel steps the same state.
        self._window = np.empty((WINDOW_CAPACITY, 4))
        self._head = self._tail = 0
        self._sums = [0.0, 0.0, 0.0]
        self._until_resum = RESUM_EVERY
        self._learner = NoiseLearner(self.config.noise_learning_s, 2)
        self._begin_learning()

    @property
    def in_contact(self) -> bool:
        """Whether a touch is in progress (including a gap that may still merge)."""
        return self._active

    @property
    def ending(self) -> bool:
        """Whether a touch is on but its latest sample fell below the release level: it ends unless the
        signal comes back within ``merge_gap_s``, which only the next samples can tell."""
        return self._active and self._last_above is not None and self._last_above[1] < (self._t_prev or 0.0)

    def pending_segment(self) -> "Segment | None":
        """The segment the touch in progress ends as while ``ending``, if the signal stays below the
        release level for the merge gap (None when not ending)."""
        return self._segment(self._last_above) if self.ending else None

    @property
    def learning_noise(self) -> bool:
        """Whether the learning period is on (since the (re)start or the last cut touch): no touch starts."""
        return self._learning

    def learning_noise_at(self, t: float) -> bool:
        """Whether ``step`` at ``t`` would learn the sample as noise (the first past the period ends it)."""
        return self._learning and self._learner.takes(t)

    def _begin_learning(self) -> None:
        self._learning = True
        self._learner.reset()
        self._variance = None  # what the noise was before does not hold at the new level
        self._update_thresholds()

    def _end_learning(self) -> None:
        self._learning = False
        variance = self._learner.variance()
        self._variance = None if variance is None else (float(variance[0]), float(variance[1]))
        self._update_thresholds()

    def thresholds(self) -> tuple[float, float]:
        """Current (|Fz| [N], |τ₂| [N·m]) start thresholds (the floors while the noise is being learnt)."""
        return self._on

    def _update_thresholds(self) -> None:
        # Only the idle-noise estimate moves them: worked out when it changes, not per sample.
        config = self.config
        sigma_fz, sigma_tau2 = (0.0, 0.0) if self._variance is None else map(math.sqrt, self._variance)
        fz = (
            config.fz_threshold_n
            if config.fz_threshold_n is not None
            else max(config.k_sigma * sigma_fz, config.fz_floor_n)
        )
        tau2 = (
            config.tau2_threshold_nm
            if config.tau2_threshold_nm is not None
            else max(config.k_sigma * sigma_tau2, config.tau2_floor_nm)
        )
        self._on = (fz, tau2)

    def step(self, t: float, fz: float, tau2: float, arm_level: float = 0.0, *, learn: bool = True) -> Segment | None:
        """Feeds one sample of corrected Fz [N] and τ₂ [N·m]; returns the touch that just ended, if any.

        ``arm_level``: the largest corrected |τ_j| over the joints in units of each joint's
        contact threshold (≥ 1: some joint feels a contact), so that touches the paper's rule
        cannot see (a tap on link 1 moves no τ₂ and no Fz) are still segmented. The signals are
        averaged over ``smoothing_window_s`` before the thresholds and the noise estimate. In the
        learning period the sample is only learnt (``learning_noise_at``). ``learn=False``: an idle
        sample does not update the noise estimate (the caller knows it is not the idle noise: the
        arm is moving)."""
        config = self.config
        self._k += 1
        k = self._k
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        fz, tau2, arm_level = self._smooth(t, float(fz), float(tau2), float(arm_level))
        if self._learning:
            if self._learner.takes(t):
                self._learner.add(t, (fz, tau2))
                return None
            self._end_learning()  # and this sample is the first one segmented
        fz_on, tau2_on = self._on
        release = config.release_fraction
        above_start = abs(fz) > fz_on or abs(tau2) > tau2_on or arm_level > 1.0
        above_release = abs(fz) > release * fz_on or abs(tau2) > release * tau2_on or arm_level > release
        if not self._active:
            light = abs(fz) > release * fz_on
            self.above_release = light and not above_start
            if above_start:
                self._active = True
                self._start = (k, t)
                self._last_above = (k, t)
                return None
            # A light press below the start threshold is not noise: learnt, it would raise the
            # thresholds under a slow touch-down until the digit could never start (seen at 100 Hz).
            if learn and not light:
                self._learn_noise(dt, fz, tau2)
            return None
        if above_release:
            self._last_above = (k, t)
        assert self._start is not None and self._last_above is not None
        if t - self._start[1] >= config.max_duration_s:
            return self._finish((k, t), cut=True)
        if t - self._last_above[1] > config.merge_gap_s:
            return self._finish(self._last_above)
        return None

    def _smooth(self, t: float, fz: float, tau2: float, arm_level: float) -> tuple[float, float, float]:
        """Means of the three signals over the detection window ending at ``t``."""
        self.make_room(1)
        window, sums = self._window, self._sums
        tail = self._tail
        window[tail] = (t, fz, tau2, arm_level)
        self._tail = tail = tail + 1
        sums[0] += fz
        sums[1] += tau2
        sums[2] += arm_level
        start = t - self.config.smoothing_window_s
        least = self.config.smoothing_min_samples
        head = self._head
        while tail - head > least and window[head, 0] <= start:
            _, old_fz, old_tau2, old_arm = window[head].tolist()
            sums[0] -= old_fz
            sums[1] -= old_tau2
            sums[2] -= old_arm
            head += 1
        self._head = head
        self._until_resum -= 1
        if self._until_resum <= 0:
            # Running sums drift by rounding (and a huge value leaving can take small ones with it).
            self._until_resum = RESUM_EVERY
            sums[:] = [math.fsum(window[head:tail, i].tolist()) for i in (1, 2, 3)]
        n = tail - head
        return sums[0] / n, sums[1] / n, sums[2] / n

    # --- the state quiet_run.advance_quiet steps (OnlinePipeline._advance_quiet) -------------------

    def window_rows(self) -> np.ndarray:
        """The detection window's array (capacity, 4): the quiet-run loop appends past its tail
        (``make_room`` first)."""
        return self._window

    def quiet_window(self) -> tuple[np.ndarray, np.ndarray]:
        """([head, tail], the running sums (3,)) of the detection window, for the quiet-run loop."""
        return np.array((self._head, self._tail), np.int64), np.array(self._sums)

    def write_quiet_state(self, state: np.ndarray) -> None:
        """The segmenter's scalars into the quiet-run loop's ``state`` (``quiet_run.S_*``)."""
        Q = quiet_run
        state[Q.S_K], state[Q.S_UNTIL_RESUM] = self._k, self._until_resum
        if self._t_prev is not None:
            state[Q.S_T_PREV], state[Q.S_HAS_T_PREV] = self._t_prev, 1.0
        if self._variance is not None:
            state[Q.S_VAR_FZ], state[Q.S_VAR_TAU2], state[Q.S_HAS_VAR] = *self._variance, 1.0
        state[Q.S_FZ_ON], state[Q.S_TAU2_ON] = self._on
        state[Q.S_ABOVE_RELEASE] = self.above_release
        if self._active:
            state[Q.S_ACTIVE], state[Q.S_START_T] = 1.0, self._start[1]
            state[Q.S_LAST_K], state[Q.S_LAST_T] = self._last_above

    def read_quiet_state(self, values: list[float], window: np.ndarray, sums: np.ndarray) -> None:
        """What the quiet-run loop left: its ``state`` (as a list), the window's [head, tail] and sums."""
        Q = quiet_run
        self._head, self._tail = window.tolist()
        self._sums = sums.tolist()
        self._k, self._until_resum = int(values[Q.S_K]), int(values[Q.S_UNTIL_RESUM])
        self._t_prev = values[Q.S_T_PREV] if values[Q.S_HAS_T_PREV] else None
        learnt = (values[Q.S_VAR_FZ], values[Q.S_VAR_TAU2])
        if values[Q.S_HAS_VAR] and learnt != self._variance:
            self._variance = learnt
        self._on = (values[Q.S_FZ_ON], values[Q.S_TAU2_ON])
        self.above_release = bool(values[Q.S_ABOVE_RELEASE])
        if self._active:
            self._last_above = (int(values[Q.S_LAST_K]), values[Q.S_LAST_T])

    def make_room(self, samples: int) -> None:
        """Room for ``samples`` more rows in the detection window without moving anything
        (``baseline.fifo_with_room``)."""
        moved = fifo_with_room([self._window], self._head, self._tail, samples)
        if moved is not None:
            self._window, self._head, self._tail = moved[0], 0, self._tail - self._head

    def abort(self) -> None:
        """Drops the touch in progress as if it had never started (its samples were something else: the
        torques of the arm starting to move). The detection window is emptied too, or the samples that
        started the touch would start it again at once."""
        self._active = False
        self._start = self._last_above = None
        self._head = self._tail = 0
        self._sums = [0.0, 0.0, 0.0]
        self._until_resum = RESUM_EVERY

    def _segment(self, end: tuple[int, float], *, cut: bool = False) -> Segment:
        # The one place a segment is made, so the one a touch ends with equals its ``pending_segment``.
        assert self._start is not None
        return Segment(start=self._start[0], end=end[0], t_start=self._start[1], t_end=end[1], cut=cut)

    def _finish(self, end: tuple[int, float], *, cut: bool = False) -> Segment:
        segment = self._segment(end, cut=cut)
        self._active = False
        self._start = self._last_above = None
        if cut:
            # The level moved (a payload, a drift) or the noise rose above the thresholds: learn again
            # before anything may start, or the same shift starts the next touch at once.
            self._begin_learning()
        return segment

    def _learn_noise(self, dt: float, fz: float, tau2: float) -> None:
        if self._variance is None:
            self._variance = (fz * fz, tau2 * tau2)
        else:
            weight = min(dt / self.config.noise_time_constant_s, 1.0)
            v_fz, v_tau2 = self._variance
            self._variance = (v_fz + weight * (fz * fz - v_fz), v_tau2 + weight * (tau2 * tau2 - v_tau2))
        self._update_thresholds()
