"""Training cases for the "no digit" class: touches that draw no digit, made from the training digits.

A network that reads digits at any angle finds digits in anything smooth (the first third of a 7 is a 1
turned by 90°), so a model with ``ClassifierConfig.no_digit_class`` learns what is no digit from examples
(``TrainingConfig.no_digit_share``). They are built from the training split's digits with the
construction of ``learning.evaluation.non_digits`` (same scale, press and sensor noise), but drawn wider
than the report's fixed kinds, so that the class learns "part of a stroke", not "exactly a third":

- 55 %: a random part of a digit (a share of 20–60 % of it, starting anywhere), with a touch-down or a
  lift-off where it was cut (a finger that began late or lifted early);
- 25 %: the first part of one digit (30–70 %) and the rest of a digit of another class: two pieces that
  make no digit (two pieces of the same digit would make that digit);
- 10 %: taps, a press held still at one point;
- 10 %: noise, constant offsets and time-shuffled digits (what the roughness check catches too).
"""

import numpy as np

from digitact.learning.evaluation.non_digits import cut, sensor_noise, stretched, taps

__all__ = ["NO_DIGIT_MIX", "no_digit_cases"]

NO_DIGIT_MIX = {"part of a digit": 0.55, "two digits' pieces": 0.25, "tap": 0.10, "garbage": 0.10}
"""The share of each kind among the cases (module docstring)."""
PART_SHARE = (0.2, 0.6)
"""A part of a digit keeps this share of it (uniform): up to 60 %, clear of the 15 % crops of real digits."""
SPLICE_AT = (0.3, 0.7)
"""Where two digits' pieces are joined (uniform, a share of the series)."""


def _counts(count: int) -> list[int]:
    """``count`` split by NO_DIGIT_MIX, the rounding remainder to the first kind."""
    counts = [int(count * share) for share in NO_DIGIT_MIX.values()]
    counts[0] += count - sum(counts)
    return counts


def _parts(X: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    share = rng.uniform(*PART_SHARE, n)
    start = rng.uniform(0.0, 1.0, n) * (1.0 - share)
    pick = rng.integers(0, len(X), n)
    return cut(X[pick], start, share, X.shape[1])


def _pieces(X: np.ndarray, y: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    T = X.shape[1]
    out = np.empty((n, *X.shape[1:]), np.float32)
    for i in range(n):
        first = rng.integers(0, len(X))
        others = np.flatnonzero(y != y[first])
        second = others[rng.integers(0, len(others))]
        at = round(rng.uniform(*SPLICE_AT) * T)
        # Each piece keeps its own span of its digit, stretched to its share of the series.
        head = stretched(X[first : first + 1], np.array([0.0]), np.array([at / T]), at)
        tail = stretched(X[second : second + 1], np.array([at / T]), np.array([1.0]), T - at)
        out[i] = np.concatenate([head[0], tail[0]])
    return out


def _garbage(X: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    T, c = X.shape[1:]
    kinds = rng.integers(0, 3, n)
    pick = rng.integers(0, len(X), n)
    noise_level = sensor_noise(X)
    spread, mean = X.std(axis=(0, 1)), X.mean(axis=(0, 1))
    out = np.empty((n, T, c), np.float32)
    for i, (kind, k) in enumerate(zip(kinds, pick, strict=True)):
        if kind == 0:  # noise of the digits' spread about their mean
            out[i] = mean + rng.normal(size=(T, c)) * spread
        elif kind == 1:  # a digit's mean held: a baseline step
            out[i] = X[k].mean(axis=0) + rng.normal(size=(T, c)) * noise_level
        else:  # a digit's samples out of order
            out[i] = X[k][rng.permutation(T)]
    return out


def no_digit_cases(X: np.ndarray, y: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, T, c) touches that are no digit, made from the digits ``X`` (n, T, c: the datasets' 13
    channels, joint torques then Fx..Mz) with labels ``y`` (n,) as the module docstring says, in a
    random order. Deterministic for a generator's state."""
    X = np.asarray(X, np.float32)
    y = np.asarray(y)
    if len(np.unique(y)) < 2:
        raise ValueError("no-digit cases need digits of at least two classes")
    parts, pieces, tap, garbage = _counts(count)
    made = [
        _parts(X, parts, rng),
        _pieces(X, y, pieces, rng),
        taps(X[rng.integers(0, len(X), tap)], rng) if tap else np.empty((0, *X.shape[1:]), np.float32),
        _garbage(X, garbage, rng),
    ]
    cases = np.concatenate(made).astype(np.float32)
    return cases[rng.permutation(len(cases))]
