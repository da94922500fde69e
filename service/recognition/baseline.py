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

import numpy as np

__all__ = ["REFILL_FRACTION", "BaselineConfig", "SlidingBaseline"]

REFILL_FRACTION = 0.9
"""The baseline takes a new value only from a window spanning at least this share of ``window_s``."""


@dataclass
class BaselineConfig:
    """Settings of the baseline."""

    window_s: float = 0.5
    """Length of the averaging window [s]."""
    guard_s: float = 0.1
    """How far in the past the window ends [s]: longer than the time a touch takes to be detected."""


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

    def filled_like(self, value: np.ndarray) -> "SlidingBaseline":
        """A baseline of other channels over this one's samples (the same times in its window and
        guard), each of them ``value``: its value is ``value`` and it is as ready as this one. Stepped
        alongside this one from here, it averages the other channels over the same samples."""
        other = SlidingBaseline(len(value), self.config)
        value = np.array(value, float)
        other._pending = deque((t, value) for t, _ in self._pending)
        other._window = deque((t, value) for t, _ in self._window)
        other._sum = value * len(other._window)
        other._baseline = value.copy()
        other._has_baseline = self._has_baseline
        return other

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
