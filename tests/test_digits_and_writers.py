"""Digit strokes follow the protocol; writers are plausible, consistent and different from each other."""

import numpy as np
import pytest

from digitact.clients.simulation.digits import DIGITS, stroke_path, variant_path
from digitact.clients.simulation.writers import PAD_HALF_SIZE_M, Variant, Writer, parse_variant


def signed_area(path):
    x, y = path[:, 0], path[:, 1]
    return 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])


@pytest.mark.parametrize("digit", DIGITS)
def test_each_digit_is_one_continuous_stroke_in_the_box(digit):
    path = stroke_path(digit)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert steps.max() < 3 * np.median(steps)  # evenly spaced, no jumps
    assert np.abs(path[:, 1]).max() <= 0.5 + 1e-9
    assert np.abs(path[:, 0]).max() <= 0.5


def test_protocol_directions():
    assert signed_area(stroke_path(0)) > 0.2  # 0: one anticlockwise oval
    np.testing.assert_allclose(stroke_path(0)[0], stroke_path(0)[-1], atol=1e-9)
    one = stroke_path(1)
    assert one[0][1] < one[np.argmax(one[:, 1])][1] and one[-1][1] == pytest.approx(-0.5)  # flick up, then down
    seven = stroke_path(7)
    assert seven[10][0] > seven[0][0] and seven[-1][1] == pytest.approx(-0.5)  # right along the top, then down
    four = stroke_path(4)
    assert four[0][1] == pytest.approx(-0.5) and four[-1][0] == pytest.approx(0.35)  # up the stem … along the bar
    two = stroke_path(2)
    assert two[-1][0] > two[-20][0] and two[-1][1] == pytest.approx(-0.5)  # ends going right along the base
    eight = stroke_path(8)
    np.testing.assert_allclose(eight[0], eight[-1], atol=1e-9)  # from the crossing back to it
    assert eight[20][0] < 0 and eight[20][1] < 0  # the lower loop first, down its left side


def test_variants_reverse_and_rotate_the_same_shape():
    path = stroke_path(5)
    np.testing.assert_array_equal(variant_path(path, reversed_=True), path[::-1])
    rotated = variant_path(path, angle_deg=90)
    np.testing.assert_allclose(rotated[:, 0], -path[:, 1], atol=1e-12)
    np.testing.assert_allclose(rotated[:, 1], path[:, 0], atol=1e-12)
    both = variant_path(path, reversed_=True, angle_deg=-30)
    np.testing.assert_allclose(np.linalg.norm(both, axis=1), np.linalg.norm(path[::-1], axis=1), atol=1e-12)


@pytest.mark.parametrize(
    ("text", "reversed_", "angle"),
    [
        ("standard", False, 0),
        ("reversed", True, 0),
        ("rot+90", False, 90),
        ("rot-90", False, -90),
        ("rot:45", False, 45),
        ("reversed+rot:135", True, 135),
    ],
)
def test_parse_variant(text, reversed_, angle):
    variant = parse_variant(text)
    assert (variant.reversed_, variant.angle_deg) == (reversed_, angle)
    assert parse_variant(variant.name) == variant


@pytest.mark.parametrize("text", ["mirror", "rot:abc", "rot:", "reversed+flip", "rot:inf"])
def test_parse_variant_rejects_nonsense(text):
    with pytest.raises(ValueError, match="variant"):
        parse_variant(text)


def test_writers_stay_on_the_pad_and_press_like_people():
    rng = np.random.default_rng(0)
    for i in range(6):
        writer = Writer.random(f"w{i}", rng)
        for digit in DIGITS:
            plan = writer.plan(digit, Variant(angle_deg=float(rng.uniform(-180, 180))), rng)
            assert np.abs(plan.point).max() < PAD_HALF_SIZE_M - 0.005
            assert 1.2 < plan.duration < 3.0
            assert plan.press.min() >= 0 and 0.4 < plan.press.max() < 7.0
            assert plan.press[0] < 0.05 * plan.press.max()  # touch-down ramps up
            assert np.linalg.norm(plan.velocity(), axis=1).max() < 0.6  # m/s, a finger's pace


def test_a_writer_is_consistent_and_writers_differ():
    def shape(writer, seed):
        plan = writer.plan(3, Variant(), np.random.default_rng(seed))
        resampled = np.stack([np.interp(np.linspace(0, plan.duration, 50), plan.t, plan.point[:, j]) for j in (0, 1)])
        return (resampled - resampled.mean(axis=1, keepdims=True)).ravel()

    rng = np.random.default_rng(1)
    a, b = Writer.random("a", rng), Writer.random("b", rng)
    same = np.linalg.norm(shape(a, 1) - shape(a, 2))
    other = np.linalg.norm(shape(a, 1) - shape(b, 1))
    assert same < other
    np.testing.assert_array_equal(shape(a, 5), shape(a, 5))  # deterministic for a seed
