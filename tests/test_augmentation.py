"""Augmentation identities, and the physical versions checked against digits drawn for real."""

import numpy as np
import pytest

from digitact.clients.simulation.writers import Variant
from digitact.learning.datasets import DatasetSpec, generate_dataset
from digitact.service.recognition.augmentation import (
    centre_of_pressure,
    reverse_paper,
    reverse_physical,
    rotate_paper,
    rotate_physical,
    rotations_physical,
)

RNG = np.random.default_rng(0)


def finger_wrench(n=4, T=100, centre=(0.01, -0.015)):
    """Wrench series of a finger at a moving point p pressing with F: M = p × F exactly."""
    s = np.linspace(0, 1, T)
    out = np.zeros((n, T, 6))
    for i in range(n):
        x = centre[0] + 0.02 * np.sin(2 * np.pi * s + i)
        y = centre[1] + 0.02 * np.cos(2 * np.pi * s * 1.5)
        press = 1.0 + 2.0 * np.sin(np.pi * s) ** 2
        fx, fy, fz = 0.4 * press * np.cos(3 * s + i), 0.4 * press * np.sin(3 * s), -press
        out[i] = np.stack([fx, fy, fz, y * fz, -x * fz, x * fy - y * fx], axis=1)
    return out


W = finger_wrench()


@pytest.mark.parametrize("reverse", [reverse_paper, reverse_physical])
def test_reversing_twice_is_the_identity(reverse):
    np.testing.assert_allclose(reverse(reverse(W)), W)


@pytest.mark.parametrize("rotate", [rotate_paper, rotate_physical])
def test_rotations_compose_and_preserve_norms(rotate):
    np.testing.assert_allclose(rotate(rotate(W, 30.0), 50.0), rotate(W, 80.0), atol=1e-12)
    np.testing.assert_allclose(rotate(rotate(W, 70.0), -70.0), W, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rotate(W, 123.0)[..., :3], axis=-1), np.linalg.norm(W[..., :3], axis=-1))


def test_physical_rotation_keeps_the_moment_a_cross_product_and_turns_the_path():
    theta = 90.0
    R = rotate_physical(W, theta)
    p, weights = centre_of_pressure(W)
    p_new, _ = centre_of_pressure(R)
    c = (p * weights[..., None]).sum(1) / weights.sum(1, keepdims=True)
    expected = c[:, None, :] + (p - c[:, None, :]) @ np.array([[0.0, 1.0], [-1.0, 0.0]])  # +90°: (x,y)→(−y,x)
    np.testing.assert_allclose(p_new, expected, atol=1e-9)
    np.testing.assert_allclose(R[..., 5], p_new[..., 0] * R[..., 1] - p_new[..., 1] * R[..., 0], atol=1e-12)


def test_many_rotations_at_once_are_the_single_rotations():
    noisy = W + RNG.normal(0.0, 0.05, W.shape)
    noisy[:, :15, 2] = 0.05  # a lead-in with no press: rotated as the paper does
    angles = np.array([0.0, 60.0, -135.0, 180.0])
    expected = np.stack([rotate_physical(noisy, a) for a in angles])
    np.testing.assert_allclose(rotations_physical(noisy, angles), expected, atol=1e-12)


def test_about_the_pad_centre_both_rotations_agree():
    centred = finger_wrench(centre=(0.0, 0.0))
    p, weights = centre_of_pressure(centred)
    c = (p * weights[..., None]).sum(1) / weights.sum(1, keepdims=True)
    shifted = centred.copy()  # move the path so its centroid is exactly the pad centre
    for i in range(len(shifted)):
        x, y = p[i, :, 0] - c[i, 0], p[i, :, 1] - c[i, 1]
        f = centred[i, :, :3]
        shifted[i, :, 3:] = np.stack([y * f[:, 2], -x * f[:, 2], x * f[:, 1] - y * f[:, 0]], axis=1)
    np.testing.assert_allclose(rotate_physical(shifted, 40.0), rotate_paper(shifted, 40.0), atol=1e-12)


def test_reversal_signs_differ_from_the_paper_only_on_mx():
    diff = reverse_paper(W) - reverse_physical(W)
    np.testing.assert_allclose(diff[..., [0, 1, 2, 4, 5]], 0.0)
    assert np.abs(diff[..., 3]).max() > 0


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """One writer drawing each digit standard, reversed and rotated, for real (fast physics)."""
    out = tmp_path_factory.mktemp("aug")
    spec = DatasetSpec(
        users=1,
        per_digit=4,
        variants=[Variant(), Variant(reversed_=True), Variant(angle_deg=90)],
        physics="fast",
        seed=5,
    )
    generate_dataset(spec, out)
    with np.load(out / "dataset.npz") as data:
        return data["X"][..., 7:].astype(float), data["digit"], data["variant"]


def correlation_with_real(drawn, transform, target):
    X, y, variant = drawn
    scores = []
    for digit in range(10):
        standard = X[(y == digit) & (variant == "standard")].mean(0)
        real = X[(y == digit) & (variant == target)].mean(0)
        augmented = transform(standard[None])[0]
        scores.append([np.corrcoef(augmented[:, c], real[:, c])[0, 1] for c in range(6)])
    return np.mean(scores, axis=0)


def test_physics_matches_digits_drawn_reversed_where_the_paper_flips_mx(drawn):
    physical = correlation_with_real(drawn, reverse_physical, "reversed")
    paper = correlation_with_real(drawn, reverse_paper, "reversed")
    assert physical[3] > 0.3 and paper[3] < -0.3  # Mx: same sign as drawn for real; the paper's flipped
    assert physical[[0, 1]].min() > 0.6  # friction reverses with the finger


def test_rotations_match_digits_drawn_rotated(drawn):
    physical = correlation_with_real(drawn, lambda w: rotate_physical(w, 90.0), "rot+90")
    paper = correlation_with_real(drawn, lambda w: rotate_paper(w, 90.0), "rot+90")
    # Forces follow the rotation closely; moments less (they carry where on the pad each trial was drawn).
    assert physical[:2].min() > 0.7 and paper[:2].min() > 0.7
    assert physical.mean() >= paper.mean() - 0.02
