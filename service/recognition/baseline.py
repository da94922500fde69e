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

from dataclasses import dataclass

import numpy as np

__all__ = ["INITIAL_CAPACITY", "REFILL_FRACTION", "BaselineConfig", "SlidingBaseline", "fifo_with_room"]

REFILL_FRACTION = 0.9
"""The baseline takes a new value only from a window spanning at least this share of ``window_s``."""
INITIAL_CAPACITY = 2048
"""Samples the FIFO holds before it grows (a 0.6 s window and guard at 1 kHz hold 600)."""


@dataclass
class BaselineConfig:
    """Settings of the baseline."""

    window_s: float = 0.5
    """Length of the averaging window [s]."""
    guard_s: float = 0.1
    """How far in the past the window ends [s]: longer than the time a touch takes to be detected."""


def fifo_with_room(arrays: list[np.ndarray], head: int, tail: int, samples: int) -> list[np.ndarray] | None:
    """A FIFO held in rows [head, tail) of ``arrays`` (the same length each) with room for ``samples``
    more rows: None when they fit already, else new arrays with the held rows moved to the front,
    doubled while those would fill more than half of them."""
    capacity = len(arrays[0])
    if tail + samples <= capacity:
        return None
    held = tail - head
    while held + samples > capacity // 2:
        capacity *= 2
    moved = []
    for array in arrays:
        new = np.empty((capacity, *array.shape[1:]))
        new[:held] = array[head:tail]
        moved.append(new)
    return moved


class SlidingBaseline:
    """Per-channel baseline of a multichannel stream with non-uniform timestamps.

    Its samples sit in one FIFO of arrays, oldest first: ``[head, split)`` is the averaging window,
    ``[split, tail)`` the samples still younger than the guard. Arrays, not a deque of tuples, so
    that the quiet-run kernel (``quiet_run``) steps the same state as ``step``."""

    def __init__(self, channels: int, config: BaselineConfig | None = None) -> None:
        self.config = config or BaselineConfig()
        self._channels = channels
        self._times = np.empty(INITIAL_CAPACITY)
        self._values = np.empty((INITIAL_CAPACITY, channels))
        self.reset()

    def reset(self) -> None:
        """Forgets everything; the next samples start a new baseline."""
        self._head = self._split = self._tail = 0
        self._sum = np.zeros(self._channels)
        self._baseline = np.zeros(self._channels)
        self._has_baseline = False

    def restart(self) -> None:
        """Drops the window but keeps the current value (and readiness) until a new window has filled:
        the samples so far no longer stand for the level (the arm has just stopped moving)."""
        self._head = self._split = self._tail = 0
        self._sum = np.zeros(self._channels)

    def filled_like(self, value: np.ndarray) -> "SlidingBaseline":
        """A baseline of other channels over this one's samples (the same times in its window and
        guard), each of them ``value``: its value is ``value`` and it is as ready as this one. Stepped
        alongside this one from here, it averages the other channels over the same samples."""
        value = np.array(value, float)
        other = SlidingBaseline(len(value), self.config)
        other.make_room(self._tail - self._head)
        n_window, n = self._split - self._head, self._tail - self._head
        other._times[:n] = self._times[self._head : self._tail]
        other._values[:n] = value
        other._split, other._tail = n_window, n
        other._sum = value * n_window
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

    # --- the state quiet_run.advance_quiet steps (OnlinePipeline._advance_quiet) -------------------

    def fifo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times (capacity,), values (capacity, channels), the window's running sum): the arrays the
        quiet-run loop steps in place (``make_room`` first)."""
        return self._times, self._values, self._sum

    def quiet_index(self) -> np.ndarray:
        """[head, split, tail, ready] for the quiet-run loop (``quiet_run.B_*``)."""
        return np.array((self._head, self._split, self._tail, self._has_baseline), np.int64)

    def set_quiet_index(self, index: np.ndarray, value: np.ndarray) -> None:
        """What the quiet-run loop left: its ``quiet_index`` and the baseline's ``value``."""
        self._head, self._split, self._tail, ready = index.tolist()
        self._baseline, self._has_baseline = value, bool(ready)

    def make_room(self, samples: int) -> None:
        """Room for ``samples`` more appends without moving anything (``fifo_with_room``)."""
        moved = fifo_with_room([self._times, self._values], self._head, self._tail, samples)
        if moved is not None:
            self._times, self._values = moved
            self._split -= self._head
            self._head, self._tail = 0, self._tail - self._head

    def step(self, t: float, x: np.ndarray, *, frozen: bool) -> np.ndarray:
        """``x`` minus the baseline; ``frozen`` keeps the baseline and drops samples from it (contact)."""
        if frozen:
            self._tail = self._split  # the guard's samples are dropped
            return x - self._baseline
        self.make_room(1)
        times, values = self._times, self._values
        tail = self._tail
        times[tail] = t
        values[tail] = x
        self._tail = tail = tail + 1
        guard_edge = t - self.config.guard_s
        split = self._split
        while split < tail and times[split] <= guard_edge:
            self._sum += values[split]
            split += 1
        self._split = split
        window_edge = guard_edge - self.config.window_s
        head = self._head
        while head < split and times[head] < window_edge:
            self._sum -= values[head]
            head += 1
        self._head = head
        # A new value only from a (nearly) full window: a few samples make a poor baseline, at the
        # stream's start and after a touch (the rebound of a lift-off).
        if head < split and times[split - 1] - times[head] >= REFILL_FRACTION * self.config.window_s:
            self._baseline = self._sum / (split - head)
            self._has_baseline = True
        return x - self._baseline
