"""Whether the join of two half digits shows in the touch path recovered from the wrench.

Two half digits (``non_digits``) are the first half of one digit and the second half of another: no
finger draws one, because the touch point jumps where the halves meet. Whether a check could see that
jump depends on how much the recovered touch point (the centre of pressure, x = −My/Fz, y = Mx/Fz) wanders
within a real digit. The statistic here is the shift of the touch point across an index: the distance
between its press-weighted means over the ``window`` resampled samples before and the ``window`` after
(both windows pressed). For a real digit its largest value anywhere in the digit; for a join its value at
the join. If the joins' shifts are no larger than what real digits show somewhere, no threshold on the
shift rejects joins without rejecting real digits.
"""

from dataclasses import dataclass

import numpy as np

from digitact.learning.evaluation.non_digits import WRENCH
from digitact.service.recognition.augmentation import centre_of_pressure

__all__ = ["JoinVisibility", "join_visibility", "touch_point_shifts"]

MIN_PRESS_SHARE = 0.2
"""A window counts as pressed when its press adds up to at least this share of its samples times 1 N
(the centre of pressure's own floor, ``centre_of_pressure``'s min_press, is 0.2 N)."""


def touch_point_shifts(X: np.ndarray, window: int) -> np.ndarray:
    """(n, T − 2·window + 1): at each index i (from ``window`` to T − ``window``), the distance [m] between the
    press-weighted mean touch point of samples [i − window, i) and of [i, i + window); 0 where either window
    is not pressed. ``X`` (n, T, 13) resampled digit series (joint torques, then Fx..Mz)."""
    p, weights = centre_of_pressure(np.asarray(X, float)[..., WRENCH])
    n, T = weights.shape
    if not 1 <= window <= T // 2:
        raise ValueError(f"window must be within [1, {T // 2}] samples, got {window!r}")
    cum_w = np.concatenate([np.zeros((n, 1)), np.cumsum(weights, axis=1)], axis=1)
    cum_p = np.concatenate([np.zeros((n, 1, 2)), np.cumsum(p * weights[..., None], axis=1)], axis=1)
    i = np.arange(window, T - window + 1)
    before_w, after_w = cum_w[:, i] - cum_w[:, i - window], cum_w[:, i + window] - cum_w[:, i]
    before = (cum_p[:, i] - cum_p[:, i - window]) / np.maximum(before_w, 1e-12)[..., None]
    after = (cum_p[:, i + window] - cum_p[:, i]) / np.maximum(after_w, 1e-12)[..., None]
    pressed = (before_w >= MIN_PRESS_SHARE * window) & (after_w >= MIN_PRESS_SHARE * window)
    return np.where(pressed, np.linalg.norm(after - before, axis=-1), 0.0)


@dataclass(frozen=True)
class JoinVisibility:
    """How the joins' touch-point shift compares with real digits' (``join_visibility``), in metres."""

    window: int
    real_largest_median_m: float
    """The median over real digits of each digit's largest shift."""
    real_largest_p99_m: float
    """Its 99th percentile: a threshold on the shift there would turn away 1 % of real digits."""
    join_median_m: float
    """The median over joins of the shift at the join."""
    joins_above_real_p99: float
    """The share of joins whose shift at the join exceeds ``real_largest_p99_m`` (what that threshold
    would reject)."""


def join_visibility(digits: np.ndarray, joins: np.ndarray, window: int = 5) -> JoinVisibility:
    """The touch-point shift of the real ``digits`` (n, T, 13) against that of ``joins`` (m, T, 13), two
    half digits joined at T // 2 (module docstring)."""
    T = np.shape(digits)[1]
    real = touch_point_shifts(digits, window).max(axis=1)
    centre = T // 2 - window  # the column of index T // 2
    at_join = touch_point_shifts(joins, window)[:, centre - 1 : centre + 2].max(axis=1)  # ±1: the join's rounding
    p99 = float(np.percentile(real, 99))
    return JoinVisibility(
        window=window,
        real_largest_median_m=float(np.median(real)),
        real_largest_p99_m=p99,
        join_median_m=float(np.median(at_join)),
        joins_above_real_p99=float(np.mean(at_join > p99)),
    )
