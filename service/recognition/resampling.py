"""Resampling a touch segment to a fixed number of samples (the paper's 100)."""

import numpy as np

__all__ = ["SEGMENT_LENGTH", "resample_segment"]

SEGMENT_LENGTH = 100


def resample_segment(t: np.ndarray, x: np.ndarray, n: int = SEGMENT_LENGTH) -> np.ndarray:
    """(n, channels): ``x`` (m, channels) sampled at times ``t`` (m,), linearly interpolated at n even instants.

    Non-uniform input timing (jitter, dropped samples) is handled by interpolating on the timestamps.
    """
    if t.ndim != 1 or x.shape[0] != t.shape[0] or t.shape[0] < 2:
        raise ValueError(f"need t (m,) and x (m, channels) with m >= 2, got {t.shape} and {x.shape}")
    targets = np.linspace(t[0], t[-1], n)
    return np.stack([np.interp(targets, t, x[:, c]) for c in range(x.shape[1])], axis=1)
