"""Block forms of the per-sample recursions the online chain runs (the hot path of every stream)."""

import math
from functools import lru_cache

import numpy as np
from scipy.signal import lfilter

from digitact.service.compiled import compiled, warms_up

__all__ = ["first_order_run", "lag_run"]

SMALL_BLOCK = 64
"""Up to this many samples a uniform-weight run is one small matrix product (cached per weight)."""


@lru_cache(maxsize=64)
def _uniform_run_matrices(n: int, w: float) -> tuple[np.ndarray, np.ndarray]:
    """(L (n, n), p (n,)) with y = L x + p y₋₁ for y_k = y_{k−1} + w (x_k − y_{k−1})."""
    decay = 1.0 - w
    k = np.arange(n)
    lag = k[:, None] - k[None, :]
    L = np.where(lag >= 0, w * decay ** np.maximum(lag, 0), 0.0)
    return L, decay ** (k + 1)


def first_order_run(start: np.ndarray, values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """y_k = y_{k−1} + w_k (x_k − y_{k−1}) for k = 0..n−1 from y_{−1} = ``start``.

    start: (c,); values: (n, c); weights: (n,) in [0, 1]. Returns (n, c): the same numbers as the
    loop, up to rounding. Equal weights (a uniform clock) run as one small matrix product or one IIR
    filter call; others loop.
    """
    n = len(weights)
    if n == 0:
        return np.empty((0, *np.shape(start)))
    w = float(weights[0])
    if np.ptp(weights) <= 1e-12 * max(w, 1e-300):
        if n <= SMALL_BLOCK:
            # Round the weight so that streams with the same rate share one cached matrix.
            L, p = _uniform_run_matrices(n, round(w, 15))
            return L @ values + p[:, None] * start
        return lfilter([w], [1.0, w - 1.0], values, axis=0, zi=((1.0 - w) * np.asarray(start, float))[None])[0]
    out = np.empty((n, *np.shape(start)))
    y = np.asarray(start, float)
    for k in range(n):
        y = y + weights[k] * (values[k] - y)
        out[k] = y
    return out


def _lag_run_numpy(start: np.ndarray, values: np.ndarray, steps: np.ndarray, rate: float, out: np.ndarray) -> None:
    """``lag_run`` as the observers' per-sample numpy update (when the compiled loops are off)."""
    y = start
    for k, dt in enumerate(steps.tolist()):
        y = y + (1.0 - math.exp(-rate * dt)) * (values[k] - y)
        out[k] = y


@compiled("void(float64[:], float64[:, :], float64[:], float64, float64[:, :])", fallback=_lag_run_numpy)
def lag_run(start: np.ndarray, values: np.ndarray, steps: np.ndarray, rate: float, out: np.ndarray) -> None:
    """y_k = y_{k−1} + (1 − e^{−rate·dt_k}) (x_k − y_{k−1}) for k = 0..n−1 from y_{−1} = ``start`` (c,),
    into ``out`` (n, c): a first-order lag of bandwidth ``rate`` [1/s] over the steps ``steps`` (n,) [s]
    of ``values`` (n, c). ``observer.smoothing_factor``'s weight and the per-sample update's numbers bit
    for bit (compiled: one call for a block instead of three numpy operations per sample)."""
    channels = start.shape[0]
    for k in range(values.shape[0]):
        weight = 1.0 - math.exp(-rate * steps[k])
        for c in range(channels):
            previous = out[k - 1, c] if k > 0 else start[c]
            out[k, c] = previous + weight * (values[k, c] - previous)


@warms_up
def _warm_up_lag_run() -> None:
    lag_run(np.zeros(7), np.zeros((1, 7)), np.full(1, 1e-3), 1.0, np.zeros((1, 7)))
