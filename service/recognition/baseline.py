"""Sliding-window baseline correction, frozen while a contact is in progress.

The paper saw the torques' and the wrench's offsets change between touches
and poses, and subtracted a baseline taken just before each touch. Here the
baseline is the mean of a window that ends ``guard_s`` in the past, so the
first, still undetected samples of a touch do not leak into it; while the
segmenter reports contact it stays frozen.
"""

from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["BaselineConfig", "SlidingBaseline"]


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
        if self._window:
            self._baseline = self._sum / len(self._window)
            # Ready once the window is (nearly) full: a few early samples would make a poor baseline.
            span = self._window[-1][0] - self._window[0][0]
            self._has_baseline = self._has_baseline or span >= 0.9 * self.config.window_s
        return x - self._baseline
