"""Resampling a touch segment to a fixed number of samples (the paper's 100).

A 2 s digit at 500 Hz has 1000 samples; picking 100 of them would keep each one's sensor noise whole
(and alias it). Each output sample is instead the mean of the signal over its 1/100 of the segment:
the noise falls as √(samples per bin), the shape of a stroke (tenths of a second) is kept, and a
series and its time reversal resample to each other's reversal. Below one input sample per bin
(short touches at low rates) the mean over a bin tends to the interpolated value at its centre.
"""

import numpy as np

__all__ = ["RESAMPLING", "SEGMENT_LENGTH", "resample_segment"]

SEGMENT_LENGTH = 100
RESAMPLING = "bin-mean"
"""How ``resample_segment`` reduces a segment; stored with datasets and models made from its output."""


def resample_segment(t: np.ndarray, x: np.ndarray, n: int = SEGMENT_LENGTH) -> np.ndarray:
    """(n, channels): the mean of ``x`` (m, channels), sampled at increasing times ``t`` (m,), over each of
    n equal bins spanning t[0]..t[-1], the signal taken as linear between samples.

    Non-uniform timing (jitter, dropped samples) is handled: the means are integrals over time.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or x.ndim != 2 or x.shape[0] != t.shape[0] or t.shape[0] < 2:
        raise ValueError(f"need t (m,) and x (m, channels) with m >= 2, got {t.shape} and {x.shape}")
    h = np.diff(t)
    if not np.all(h >= 0) or not t[-1] > t[0]:
        raise ValueError("t must be non-decreasing and span a positive time")
    # Each bin's integral of the piecewise-linear signal: the whole trapezoids between the pieces its
    # edges fall in, plus the part of the edge pieces (exact: a quadratic in the time into the piece).
    areas = (x[1:] + x[:-1]) * (0.5 * h)[:, None]
    edges = np.linspace(t[0], t[-1], n + 1)
    piece = np.clip(np.searchsorted(t, edges, side="right") - 1, 0, len(h) - 1)
    into = (edges - t[piece])[:, None]
    slope = (x[piece + 1] - x[piece]) / np.maximum(h[piece], 1e-12)[:, None]
    partial = x[piece] * into + 0.5 * slope * into * into
    whole = np.add.reduceat(areas, piece, axis=0)[:-1]
    whole[piece[1:] == piece[:-1]] = 0.0  # reduceat gives one area, not none, for an empty range
    return (whole + np.diff(partial, axis=0)) / np.diff(edges)[:, None]
