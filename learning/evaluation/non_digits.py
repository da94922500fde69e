"""Touches that are no digit, built from real digits, to measure how many of them a model turns away.

Each kind comes from resampled digit series ``X`` (n, T, 13 channels: the joint torques, then the wrench
Fx..Mz) and keeps their scale (the press, the spread of every channel, the sensor noise), so that only
the shape says "no digit":

- ``noise``: white noise of the digits' spread on every channel at their mean press;
- ``constant offset``: one digit's mean over time, held, plus the sensor noise (a baseline step the
  segmenter reads as a press);
- ``shuffled in time``: a digit's samples in random order;
- ``a third of a digit`` / ``half a digit``: the first, middle or last third (the first or last half) of
  a digit stretched to T samples, as the chain resamples a touch that ended early or began late, with a
  touch-down or a lift-off where it was cut (the whole wrench scaled down to the digit's own press at
  its ends, so the touch point stays put: a finger lifting off mid-digit);
- ``tap``: a press held still at one point of the pad (a rise, a plateau, a release, the finger's
  tremor), the touch that is long enough to pass the segmenter's minimum duration but draws nothing;
- ``two half digits``: the first half of one digit and the second of a digit of another class (given the
  labels; two halves of the same digit would make that digit).

Only the wrench (what the shipped model reads) is built to be physically consistent; the joint torques
are carried along (held, stretched or shuffled with the wrench) without being recomputed.
"""

import numpy as np

from digitact.service.recognition.augmentation import centre_of_pressure
from digitact.service.recognition.online import CHANNEL_NAMES

__all__ = ["NON_DIGIT_KINDS", "non_digits", "sensor_noise"]

NON_DIGIT_KINDS = (
    "noise",
    "constant offset",
    "shuffled in time",
    "a third of a digit",
    "half a digit",
    "tap",
    "two half digits",
)
WRENCH = [CHANNEL_NAMES.index(name) for name in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]
FX, FY, FZ, MX, MY, MZ = WRENCH
EDGE_FRACTION = 0.05
"""A touch-down or lift-off added where a digit was cut takes this share of the series."""
TREMOR_M = 0.001
"""How far a finger held still wanders over a press [m] (a millimetre)."""


def sensor_noise(X: np.ndarray) -> np.ndarray:
    """(c,): each channel's sample-to-sample noise in ``X`` (n, T, c), from the median absolute difference
    of neighbouring samples (robust to the strokes, which change slowly against it)."""
    return np.median(np.abs(np.diff(X, axis=1)), axis=(0, 1)) / (0.6745 * np.sqrt(2.0))


def stretched(X: np.ndarray, start: np.ndarray, stop: np.ndarray, length: int) -> np.ndarray:
    """Each case's span [start, stop) (fractions of its length, one per case) linearly resampled to
    ``length`` samples."""
    n, T = X.shape[:2]
    positions = (start[:, None] + (stop - start)[:, None] * np.linspace(0.0, 1.0, length)) * (T - 1)
    low = np.clip(np.floor(positions).astype(int), 0, T - 2)
    weight = (positions - low)[..., None]
    rows = np.arange(n)[:, None]
    return ((1.0 - weight) * X[rows, low] + weight * X[rows, low + 1]).astype(X.dtype)


def cut(X: np.ndarray, start: np.ndarray, share: float | np.ndarray, length: int) -> np.ndarray:
    """Each case's span [start, start + share) (fractions, one start per case, one share for all or per
    case) stretched to ``length`` samples, with a touch-down where it begins after the digit's start and a
    lift-off where it ends before the digit's end: the wrench scaled along a half cosine between its value
    there and the digit's own press at that end (a scale keeps the touch point where it was)."""
    share = np.broadcast_to(np.asarray(share, float), np.shape(start))
    out = stretched(X, start, start + share, length)
    press = np.maximum(-X[..., FZ], 1e-3)
    edge = max(2, round(EDGE_FRACTION * length))
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0.0, 1.0, edge))  # 0 → 1
    for k, case in enumerate(out):  # case: a view of out[k]
        here = np.maximum(-case[:, FZ], 1e-3)
        if start[k] > 0:  # a touch-down: from the digit's first press up to the cut's
            low = min(press[k, 0] / here[edge - 1], 1.0)
            case[:edge, WRENCH] *= (low + (1.0 - low) * ramp)[:, None]
        if start[k] + share[k] < 1.0 - 1e-9:  # a lift-off: down to the digit's last press
            low = min(press[k, -1] / here[-edge], 1.0)
            case[-edge:, WRENCH] *= (1.0 - (1.0 - low) * ramp)[:, None]
    return out


def slow_walk(rng: np.random.Generator, n: int, T: int) -> np.ndarray:
    """(n, T, 2) random walks about 0, each scaled to a largest excursion of 1."""
    walk = np.cumsum(rng.normal(size=(n, T, 2)), axis=1)
    walk -= walk.mean(axis=1, keepdims=True)
    return walk / np.maximum(np.abs(walk).max(axis=(1, 2), keepdims=True), 1e-12)


def taps(X: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A press held at one point per case of ``X``: its mean press, at its touch path's centre, with a
    rise from its first press and a release to its last of 10–30 % of the touch each, a millimetre's
    tremor, friction of 5 % of the press and the sensor noise."""
    n, T = X.shape[:2]
    W = X[..., WRENCH]
    path, weights = centre_of_pressure(W)
    total = np.maximum(weights.sum(axis=1), 1e-9)
    centre = (path * weights[..., None]).sum(axis=1) / total[:, None]  # (n, 2)
    press = np.maximum(-W[..., 2].mean(axis=1), 0.5)
    s = np.linspace(0.0, 1.0, T)
    rise, fall = rng.uniform(0.1, 0.3, n)[:, None], rng.uniform(0.1, 0.3, n)[:, None]
    profile = np.clip(np.minimum(s / rise, (1.0 - s) / fall), 0.0, 1.0)
    profile = 0.5 - 0.5 * np.cos(np.pi * profile)  # smooth ends
    # From the digit's own first press up to the plateau and down to its last: where the segmenter cuts.
    edge = np.where(s < 0.5, -W[:, :1, 2], -W[:, -1:, 2])
    plateau = press[:, None] * rng.uniform(0.9, 1.1, (n, 1))
    fz = -(edge + (plateau - edge) * profile)
    # Tremor: the touch point wanders up to TREMOR_M, the finger's sideways push up to 5 % of the press,
    # both slowly (random walks), as a hand held still does.
    point = centre[:, None, :] + TREMOR_M * slow_walk(rng, n, T)
    friction = 0.05 * slow_walk(rng, n, T) * -fz[..., None]
    out = np.repeat(X.mean(axis=1, keepdims=True), T, axis=1)  # the joint torques: held
    out[..., FX], out[..., FY], out[..., FZ] = friction[..., 0], friction[..., 1], fz
    out[..., MX] = point[..., 1] * fz
    out[..., MY] = -point[..., 0] * fz
    out[..., MZ] = point[..., 0] * friction[..., 1] - point[..., 1] * friction[..., 0]
    return (out + rng.normal(size=out.shape) * sensor_noise(X)).astype(np.float32)


def non_digits(
    X: np.ndarray, rng: np.random.Generator, count: int | None = None, labels: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """{kind: (count, T, 13) series} for every kind of NON_DIGIT_KINDS (module docstring), built from the
    digits ``X`` (n, T, 13) with their ``labels`` (n,) (without them two half digits may be of one digit);
    ``count`` defaults to n // 2 (each digit used at most twice per kind)."""
    X = np.asarray(X, np.float32)
    n, T, c = X.shape
    count = count or n // 2
    pick = rng.choice(n, size=count, replace=count > n)
    other = rng.choice(n, size=count, replace=count > n)
    if labels is not None:
        labels = np.asarray(labels)
        for k in np.flatnonzero(labels[other] == labels[pick]):  # redraw until the classes differ
            while labels[other[k]] == labels[pick[k]]:
                other[k] = rng.integers(0, n)
    noise_level = sensor_noise(X)
    noise = rng.normal(size=(count, T, c)).astype(np.float32) * X.std(axis=(0, 1))
    noise[..., FZ] = X[..., FZ].mean()
    constant = np.repeat(X[pick].mean(axis=1, keepdims=True), T, axis=1)
    constant += rng.normal(size=constant.shape).astype(np.float32) * noise_level
    shuffled = np.stack([X[k][rng.permutation(T)] for k in pick])
    third = rng.integers(0, 3, count) / 3.0
    half = rng.integers(0, 2, count) / 2.0
    halves = np.concatenate([X[pick, : T // 2], X[other, T // 2 :]], axis=1)
    made = {
        "noise": noise,
        "constant offset": constant,
        "shuffled in time": shuffled,
        "a third of a digit": cut(X[pick], third, 1.0 / 3.0, T),
        "half a digit": cut(X[pick], half, 0.5, T),
        "tap": taps(X[pick], rng),
        "two half digits": halves,
    }
    return {kind: made[kind].astype(np.float32) for kind in NON_DIGIT_KINDS}
