"""Training's augmentation each epoch: a warped finger's wrench is the wrench of the warped finger (shape,
local bends, timing, friction, press), and rotations on a grid keep to it."""

import numpy as np
import pytest

from digitact.learning.shape_warp import (
    ELASTIC_WAVES,
    scale_friction,
    scale_press,
    stroke_shape,
    warp_elastic,
    warp_shapes,
    warp_time,
)
from digitact.learning.training import TrainingConfig, fit_model, random_angles
from digitact.service.recognition.augmentation import centre_of_pressure
from digitact.service.recognition.classifiers import ClassifierConfig


def finger(path: np.ndarray, press: np.ndarray, friction: float = 0.3, torsion: float = 0.002) -> np.ndarray:
    """(T, 6) the wrench of a finger along ``path`` (T, 2), built from physics alone: Fz = −press,
    friction of ``friction`` × press along the path's tangent, M = p × F + torsion ẑ."""
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    f_t = friction * press[:, None] * tangent
    fz = -press
    x, y = path[:, 0], path[:, 1]
    return np.stack([f_t[:, 0], f_t[:, 1], fz, y * fz, -x * fz, x * f_t[:, 1] - y * f_t[:, 0] + torsion], axis=1)


def stroke(T: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """An S-shaped stroke off the pad's centre and a press that rises and falls (all above 0.2 N)."""
    s = np.linspace(0.0, 1.0, T)
    path = np.stack([0.01 + 0.02 * np.sin(3.0 * s), -0.015 + 0.03 * s + 0.005 * np.sin(6.0 * s)], axis=1)
    return path, 1.0 + 2.0 * np.sin(np.pi * s) ** 2


class FixedDraws:
    """A generator whose ``uniform`` hands out given values: the warp's a, b and h for one case."""

    def __init__(self, a: float, b: float, h: float) -> None:
        self._draws = [np.array([[a], [b]]), np.array([h])]

    def uniform(self, low, high, size):  # the signature of Generator.uniform
        return self._draws.pop(0)


@pytest.mark.parametrize(("a", "b", "h"), [(0.1, -0.12, 0.0), (0.0, 0.0, 0.15), (-0.14, 0.08, -0.1)])
def test_a_warped_finger_is_the_finger_along_the_warped_path(a, b, h):
    path, press = stroke()
    W = finger(path, press)[None]
    p, weights = centre_of_pressure(W)
    centre = (p[0] * weights[0, :, None]).sum(0) / weights[0].sum()
    A = np.diag([np.exp(a), np.exp(b)]) @ np.array([[1.0, h], [0.0, 1.0]])
    expected = finger(centre + (path - centre) @ A.T, press)
    got = warp_shapes(W, FixedDraws(a, b, h), log_scale=0.15, shear=0.15)[0]
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_no_warp_leaves_the_series_and_the_press_is_never_touched():
    path, press = stroke()
    W = np.stack([finger(path, press), finger(path[::-1], press)])
    np.testing.assert_allclose(warp_shapes(W, np.random.default_rng(0), log_scale=0.0, shear=0.0), W, atol=1e-15)
    warped = warp_shapes(W, np.random.default_rng(1), log_scale=0.15, shear=0.15)
    np.testing.assert_array_equal(warped[..., 2], W[..., 2])
    assert not np.allclose(warped[..., 3:5], W[..., 3:5])  # the path moved


def test_samples_without_a_press_keep_their_wrench():
    path, press = stroke()
    W = finger(path, press)[None].copy()
    W[0, :10] = np.array([0.01, -0.02, -0.05, 0.001, 0.002, 0.0005])  # a ramp's noise, below 0.2 N
    warped = warp_shapes(W, np.random.default_rng(2), log_scale=0.15, shear=0.15)
    np.testing.assert_array_equal(warped[0, :10], W[0, :10])


def test_the_stroke_shape_is_the_path_a_steady_finger_draws():
    s = np.linspace(0.0, 1.0, 400)
    path = np.stack([0.02 * np.cos(5.0 * s), 0.03 * np.sin(3.0 * s)], axis=1)
    # Resampled to a steady speed (equal arc length per sample), as the shape assumes.
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    even = np.linspace(0.0, arc[-1], 100)
    path = np.stack([np.interp(even, arc, path[:, 0]), np.interp(even, arc, path[:, 1])], axis=1)
    shape = stroke_shape(finger(path, np.full(100, 2.0))[None])[0]
    expected = (path - path.mean(axis=0)) / np.sqrt(((path - path.mean(axis=0)) ** 2).sum(axis=1).mean())
    # The friction drags the pad along the travel: its sum draws the path, up to the first step.
    assert np.abs(shape - expected).max() < 0.08


class FixedWaves:
    """A generator whose ``uniform`` hands out one case's waves: directions, wave numbers, sizes, phases."""

    def __init__(self, angles, numbers, sizes, phases) -> None:
        self._draws = [np.array(angles)[None], np.array(numbers)[None], np.array(sizes)[None], np.array(phases)[None]]

    def uniform(self, low, high, size):  # the signature of Generator.uniform
        draw = self._draws.pop(0)
        assert draw.shape == size
        return draw


def test_an_elastic_warp_turns_the_friction_along_the_displaced_stroke():
    s = np.linspace(0.0, 1.0, 400)  # fine steps: the differences below are close to the derivative
    path = np.stack([0.02 * np.cos(4.0 * s), 0.03 * np.sin(3.0 * s)], axis=1)  # no cusp: the travel never stops
    press = 1.0 + 2.0 * np.sin(np.pi * s) ** 2
    W = finger(path, press)[None]
    # Σ |aₖ||ωₖ| = 0.57, within the strain limit: the waves are not scaled down.
    waves = FixedWaves([[0.3, 2.0], [1.7, 4.0], [4.0, 0.5]], [1.5, 2.5, 1.2], [0.15, 0.08, 0.12], [0.4, 2.2, 5.0])
    warped = warp_elastic(W, waves, amount=0.2)[0]
    # The displaced shape u + D(u), differenced: the direction the finger travels after the warp.
    u = stroke_shape(W)[0]
    angle, number = np.array([[0.3, 2.0], [1.7, 4.0], [4.0, 0.5]]), np.array([1.5, 2.5, 1.2])
    omega = number[:, None] * np.stack([np.cos(angle[:, 0]), np.sin(angle[:, 0])], axis=1)
    a = np.array([0.15, 0.08, 0.12])[:, None] * np.stack([np.cos(angle[:, 1]), np.sin(angle[:, 1])], axis=1)
    moved = u + np.sin(u @ omega.T + np.array([0.4, 2.2, 5.0])) @ a
    travel = np.diff(moved, axis=0)
    travel /= np.linalg.norm(travel, axis=1, keepdims=True)
    friction = warped[:, 0:2] / np.linalg.norm(warped[:, 0:2], axis=1, keepdims=True)
    # The shape's step into sample k is the friction's direction there: after the warp, the displaced
    # step's (within the differencing's error).
    assert np.degrees(np.arccos(np.clip((friction[1:] * travel).sum(axis=1), -1, 1))).max() < 1.0
    turned = np.degrees(
        np.arccos(np.clip((friction * W[0, :, 0:2]).sum(1) / np.linalg.norm(W[0, :, 0:2], axis=1), -1, 1))
    )
    assert turned.max() > 10.0  # it does bend the stroke
    # The press, the friction's size and the touch points are kept; Mz is the new friction's moment.
    np.testing.assert_allclose(warped[:, 2:5], W[0, :, 2:5], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(warped[:, 0:2], axis=1), np.linalg.norm(W[0, :, 0:2], axis=1))
    np.testing.assert_allclose(warped[:, 5], path[:, 0] * warped[:, 1] - path[:, 1] * warped[:, 0] + 0.002, atol=1e-9)


def test_an_elastic_warp_of_nothing_is_nothing_and_its_strain_is_bounded():
    path, press = stroke()
    W = np.stack([finger(path, press)] * 200)
    np.testing.assert_allclose(warp_elastic(W, np.random.default_rng(5), amount=0.0), W, atol=1e-15)
    warped = warp_elastic(W, np.random.default_rng(5), amount=0.5)
    cosine = (warped[..., 0:2] * W[..., 0:2]).sum(-1) / np.linalg.norm(W[..., 0:2], axis=-1) ** 2
    # |∇D| ≤ 0.6 turns a direction by at most asin(0.6) ≈ 37°.
    assert np.degrees(np.arccos(np.clip(cosine, -1, 1))).max() < 37.0 + 0.5
    assert ELASTIC_WAVES >= 1


def test_time_warp_keeps_the_ends_and_the_order_and_bounds_the_speed():
    T = 100
    ramp = np.tile(np.linspace(0.0, 1.0, T)[None, :, None], (200, 1, 2))
    warped = warp_time(ramp, np.random.default_rng(3), amount=0.3)
    np.testing.assert_allclose(warped[:, [0, -1]], ramp[:, [0, -1]], atol=1e-12)
    speed = np.diff(warped[..., 0], axis=1) * (T - 1)  # the warp's w'(u), sampled
    assert speed.min() > 0.7 - 0.02 and speed.max() < 1.3 + 0.02
    assert speed.max() > 1.2 and speed.min() < 0.8  # it does warp, somewhere
    np.testing.assert_allclose(warp_time(ramp, np.random.default_rng(3), amount=0.0), ramp, atol=1e-12)


def test_a_firmer_press_along_the_same_path_is_the_finger_pressing_firmer():
    path, press = stroke()
    W = np.stack([finger(path, press)] * 300)
    scaled = scale_press(W, np.random.default_rng(4), log_scale=1.0)
    k = scaled[:, 0, 2] / W[:, 0, 2]
    for i in (0, 1, 2):
        np.testing.assert_allclose(scaled[i], finger(path, k[i] * press, torsion=k[i] * 0.002), atol=1e-12)
    np.testing.assert_allclose(centre_of_pressure(scaled)[0], centre_of_pressure(W)[0], atol=1e-12)
    assert np.exp(-1.0) <= k.min() < 0.45 and 2.2 < k.max() <= np.exp(1.0)


def test_a_grippier_finger_along_the_same_path_is_the_finger_with_more_friction():
    path, press = stroke()
    W = np.stack([finger(path, press)] * 300)
    W[:, :10] = np.array([0.01, -0.02, -0.05, 0.001, 0.002, 0.0005])  # a ramp's noise, below 0.2 N: no finger
    scaled = scale_friction(W, np.random.default_rng(6), log_scale=0.8)
    k = scaled[:, 50, 0] / W[:, 50, 0]
    for i in (0, 1, 2):
        expected = finger(path, press, friction=0.3 * k[i], torsion=0.002 * k[i])
        np.testing.assert_allclose(scaled[i, 10:], expected[10:], atol=1e-12)
        np.testing.assert_array_equal(scaled[i, :10], W[i, :10])
    assert np.exp(-0.8) <= k.min() < 0.5 and 2.0 < k.max() <= np.exp(0.8)


@pytest.mark.parametrize(
    ("field", "named"),
    [
        ({"shape_log_scale": 0.6}, "shape_log_scale and shape_shear"),
        ({"shape_shear": -0.1}, "shape_log_scale and shape_shear"),
        ({"time_warp": 1.0}, "time_warp"),
        ({"press_log_scale": 2.0}, "press_log_scale"),
        ({"elastic_warp": 0.6}, "elastic_warp"),
        ({"friction_log_scale": -0.1}, "friction_log_scale"),
    ],
)
def test_training_config_rejects_warps_out_of_range(field, named):
    with pytest.raises(ValueError, match=named):
        TrainingConfig(**field)


def test_training_with_warps_is_deterministic_and_warps_the_cases():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 100, 13)).astype(np.float32)
    X[..., 2] -= 2.0  # a press, so that the shapes have a path to warp
    y = np.repeat(np.arange(10), 4)
    config = ClassifierConfig(hidden=4)
    warped = TrainingConfig(
        epochs=2,
        seed=7,
        shape_log_scale=0.15,
        shape_shear=0.15,
        elastic_warp=0.2,
        time_warp=0.3,
        friction_log_scale=0.5,
        press_log_scale=0.5,
    )
    a = fit_model(X, y, classifier=config, training=warped)
    b = fit_model(X, y, classifier=config, training=warped)
    plain = fit_model(X, y, classifier=config, training=TrainingConfig(epochs=2, seed=7))
    np.testing.assert_array_equal(a.predict_proba(X), b.predict_proba(X))
    assert not np.array_equal(a.predict_proba(X), plain.predict_proba(X))
    assert a.summary["training"]["time_warp"] == 0.3
    assert a.summary["training"]["elastic_warp"] == 0.2


def test_grid_rotations_keep_to_multiples_of_the_step_within_the_jitter():
    training = TrainingConfig(random_rotation=True, rotation_step_deg=45.0, rotation_jitter_deg=10.0)
    angles = random_angles(training, 4000, np.random.default_rng(5))
    nearest = np.round(angles / 45.0)
    assert np.abs(angles - 45.0 * nearest).max() <= 10.0
    counts = np.bincount(nearest.astype(int) % 8, minlength=8)
    assert counts.min() > 400  # all 8 orientations, alike (500 each expected)
    narrow = TrainingConfig(random_rotation=True, rotation_range_deg=90.0, rotation_step_deg=90.0)
    assert set(random_angles(narrow, 200, np.random.default_rng(6)).tolist()) == {-90.0, 0.0, 90.0}
    uniform = random_angles(TrainingConfig(), 5, np.random.default_rng(7))
    np.testing.assert_array_equal(uniform, np.random.default_rng(7).uniform(-180.0, 180.0, size=5))


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"rotation_step_deg": 50.0}, "rotation_step_deg must divide"),
        ({"rotation_step_deg": 45.0, "rotation_jitter_deg": 30.0}, "rotation_jitter_deg must be within"),
        ({"rotation_jitter_deg": 5.0}, "rotation_jitter_deg needs rotation_step_deg"),
        (
            {"rotation_step_deg": 45.0, "inference_rotations": 3},
            "inference_rotations \\(3\\) must keep to the rotation grid",
        ),
        ({"rotation_step_deg": 45.0, "random_rotation": False}, "rotation_step_deg needs random_rotation"),
    ],
)
def test_a_rotation_grid_that_is_none_is_refused(fields, named):
    with pytest.raises(ValueError, match=named):
        TrainingConfig(**({"random_rotation": True} | fields))
