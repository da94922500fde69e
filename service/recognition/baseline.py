"""Sliding-window baseline correction, frozen while a contact is in progress.

The paper saw the torques' and the wrench's offsets change between touches
and poses, and subtracted a baseline taken just before each touch. Here the
baseline is the mean of a window that ends ``guard_s`` in the past, so the
first, still undetected samples of a touch do not leak into it; while the
segmenter reports contact it stays frozen. After a touch it keeps its value
until the window has filled again (``REFILL_FRACTION`` of it): the first
samples after a lift-off carry the arm's rebound, and a baseline of a
handful of them shifts the corrected signal enough to start a touch that
never ends (measured on a compliant simulated arm: a 6 s cut that swallowed
the next digit).
"""

from collections import deque
from dataclasses import dataclass
from itertools import takewhile

import numpy as np

__all__ = ["REFILL_FRACTION", "BaselineConfig", "BaselinePreview", "SlidingBaseline"]

REFILL_FRACTION = 0.9
"""The baseline takes a new value only from a window spanning at least this share of ``window_s``."""


@dataclass
class BaselineConfig:
    """Settings of the baseline."""

    window_s: float = 0.5
    """Length of the averaging window [s]."""
    guard_s: float = 0.1
    """How far in the past the window ends [s]: longer than the time a touch takes to be detected."""


class BaselinePreview:
    """What n unfrozen ``step`` calls would return (``corrected``), and what they would change."""

    __slots__ = ("baseline", "corrected", "enter_at", "leave_at", "sums", "t", "x")

    def __init__(self, t, x, baseline, sums, enter_at, leave_at) -> None:
        self.t, self.x, self.baseline, self.sums = t, x, baseline, sums
        self.corrected = x - baseline
        """(n, channels) what each step would return."""
        self.enter_at, self.leave_at = enter_at, leave_at


class SlidingBaseline:
    """Per-channel baseline of a multichannel stream with non-uniform timestamps."""

    def __init__(self, channels: int, config: BaselineConfig | None = None) -> None:
        self.config = config or BaselineConfig()
        self._channels = channels
        self.reset()

    def reset(self) -> None:
        """Forgets everything; the next samples start a new baseline."""
        self._pending: deque[tuple[float, np.ndarray]] = deque()  # younger than the guard
        self._window: deque[tuple[float, np.ndarray]] = deque()
        self._sum = np.zeros(self._channels)
        self._baseline = np.zeros(self._channels)
        self._has_baseline = False

    def restart(self) -> None:
        """Drops the window but keeps the current value (and readiness) until a new window has filled:
        the samples so far no longer stand for the level (the arm has just stopped moving)."""
        self._pending.clear()
        self._window.clear()
        self._sum = np.zeros(self._channels)

    @property
    def ready(self) -> bool:
        """Whether a full window has been averaged since the start (or the last reset)."""
        return self._has_baseline

    @property
    def value(self) -> np.ndarray:
        """The current baseline (zeros before any)."""
        return self._baseline

    def step(self, t: float, x: np.ndarray, *, frozen: bool) -> np.ndarray:
        """``x`` minus the baseline; ``frozen`` keeps the baseline and drops samples from it (contact)."""
        if frozen:
            self._pending.clear()
            return x - self._baseline
        self._pending.append((t, x))
        guard_edge = t - self.config.guard_s
        while self._pending and self._pending[0][0] <= guard_edge:
            sample = self._pending.popleft()
            self._window.append(sample)
            self._sum += sample[1]
        window_edge = guard_edge - self.config.window_s
        while self._window and self._window[0][0] < window_edge:
            self._sum -= self._window.popleft()[1]
        # A new value only from a (nearly) full window: a few samples make a poor baseline, at the
        # stream's start and after a touch (the rebound of a lift-off).
        if self._window and self._window[-1][0] - self._window[0][0] >= REFILL_FRACTION * self.config.window_s:
            self._baseline = self._sum / len(self._window)
            self._has_baseline = True
        return x - self._baseline

    def preview_unfrozen(self, t: np.ndarray, x: np.ndarray) -> BaselinePreview | None:
        """What ``step(t[k], x[k], frozen=False)`` for k = 0..n−1 would return, without changing
        anything (``commit`` applies the first m of them). None when the block is longer than the
        guard or the window (samples would pass both edges within it) or no baseline is ready yet:
        use ``step`` then."""
        config = self.config
        if not self._has_baseline or t[-1] - t[0] >= min(config.guard_s, config.window_s):
            return None
        guard_edges = t - config.guard_s
        # Pending samples enter the window at the first step whose guard edge reaches them; window
        # samples leave at the first step whose window edge has passed them (both edges only rise).
        # Only the few that move are looked at.
        last_guard, last_window = float(guard_edges[-1]), float(guard_edges[-1]) - config.window_s
        entering = list(takewhile(lambda sample: sample[0] <= last_guard, self._pending))
        leaving = list(takewhile(lambda sample: sample[0] < last_window, self._window))
        n = len(t)
        steps = np.arange(n)
        sums = np.broadcast_to(self._sum, (n, self._channels))
        counts = np.full(n, len(self._window))
        if entering:
            enter_at = np.searchsorted(guard_edges, [sample[0] for sample in entering], side="left")
            entered = np.searchsorted(enter_at, steps, side="right")  # how many have entered by each step
            sums = sums + np.vstack([np.zeros(self._channels), np.cumsum([x for _, x in entering], axis=0)])[entered]
            counts = counts + entered
        else:
            enter_at = steps[:0]
        if leaving:
            leave_at = np.searchsorted(guard_edges - config.window_s, [sample[0] for sample in leaving], side="right")
            left = np.searchsorted(leave_at, steps, side="right")
            sums = sums - np.vstack([np.zeros(self._channels), np.cumsum([x for _, x in leaving], axis=0)])[left]
            counts = counts - left
        else:
            leave_at = steps[:0]
        if not (counts > 0).all():
            return None  # the window runs empty (a gap in the stream): ``step`` knows what to keep
        # The window's span after each step: from its oldest sample left to its newest entered.
        times = np.array([sample[0] for sample in self._window] + [sample[0] for sample in entering])
        left_count = np.searchsorted(leave_at, steps, side="right") if leaving else np.zeros(n, int)
        entered_count = np.searchsorted(enter_at, steps, side="right") if entering else np.zeros(n, int)
        spans = times[len(self._window) + entered_count - 1] - times[left_count]
        if not (spans >= REFILL_FRACTION * config.window_s).all():
            return None  # the window is refilling (after a touch): ``step`` keeps the old value
        baseline = sums / counts[:, None]
        return BaselinePreview(t, x, baseline, sums, enter_at, leave_at)

    def commit(self, preview: BaselinePreview, m: int) -> None:
        """Applies the first ``m`` steps of ``preview`` (m ≤ its length; nothing else may step between)."""
        if m <= 0:
            return
        for _ in range(int(np.count_nonzero(preview.enter_at < m))):
            self._window.append(self._pending.popleft())
        for _ in range(int(np.count_nonzero(preview.leave_at < m))):
            self._window.popleft()
        self._pending.extend(zip(preview.t[:m].tolist(), preview.x[:m], strict=True))
        self._sum = np.array(preview.sums[m - 1])
        self._baseline = preview.baseline[m - 1]
