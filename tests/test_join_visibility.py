"""The touch-point shift that would show two half digits' join, on made-up paths whose answer is known."""

import numpy as np
import pytest

from digitact.learning.evaluation.join_visibility import join_visibility, touch_point_shifts

T = 100


def series(path: np.ndarray, press_n: float = 2.0) -> np.ndarray:
    """(n, T, 13) with the wrench of a finger pressing ``press_n`` at ``path`` (n, T, 2) [m]."""
    X = np.zeros((*path.shape[:2], 13))
    fz = -press_n
    X[..., 9] = fz
    X[..., 10] = path[..., 1] * fz  # Mx = y·Fz
    X[..., 11] = -path[..., 0] * fz  # My = −x·Fz
    return X


def circles(n: int, rng: np.random.Generator, radius: float = 0.02) -> np.ndarray:
    """n paths once round a circle, each about its own centre within ±3 cm of the pad's."""
    angle = np.linspace(0.0, 2 * np.pi, T)
    centre = rng.uniform(-0.03, 0.03, (n, 1, 2))
    return centre + radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)[None]


def test_a_step_in_the_path_shows_at_its_index_as_its_size():
    path = np.zeros((1, T, 2))
    path[0, 60:, 0] = 0.01
    shifts = touch_point_shifts(series(path), window=5)
    assert shifts.shape == (1, T - 10 + 1)
    np.testing.assert_allclose(shifts[0, 60 - 5], 0.01)
    assert np.all(np.delete(shifts[0], np.arange(60 - 5 - 4, 60 - 5 + 5)) < 1e-12)


def test_windows_without_a_press_count_as_no_shift():
    path = np.zeros((1, T, 2))
    path[0, 60:, 0] = 0.05
    X = series(path)
    X[0, 55:65, 9:12] = 0.0  # lifted where the path jumps
    assert touch_point_shifts(X, window=5)[0, 60 - 5] == 0.0


def test_joins_of_clean_paths_stand_out_and_drown_in_a_noisy_touch_point():
    rng = np.random.default_rng(0)
    digits = series(circles(400, rng))
    joins = np.concatenate([digits[:200, : T // 2], digits[200:, T // 2 :]], axis=1)
    clean = join_visibility(digits, joins)
    assert clean.joins_above_real_p99 > 0.9
    assert clean.join_median_m > 3 * clean.real_largest_median_m
    # Moment noise of 0.04 N·m at a 2 N press: the touch point wanders by 2 cm per sample.
    noisy = digits.copy()
    noisy[..., 10:12] += rng.normal(0.0, 0.04, noisy[..., 10:12].shape)
    noisy_joins = np.concatenate([noisy[:200, : T // 2], noisy[200:, T // 2 :]], axis=1)
    drowned = join_visibility(noisy, noisy_joins)
    assert drowned.joins_above_real_p99 < 0.5


def test_the_window_must_fit_the_series():
    with pytest.raises(ValueError, match="window must be within"):
        touch_point_shifts(np.zeros((1, T, 13)), window=0)
