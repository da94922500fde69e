"""Digit strokes follow the protocol in every style; writers are plausible, consistent and different from each other."""

import itertools

import numpy as np
import pytest

from digitact.clients.simulation.digits import (
    DIGITS,
    HELD_OUT_FAMILY,
    HELD_OUT_KNOBS,
    KNOBS,
    STYLE_FAMILIES,
    TRAINING_FAMILIES,
    default_style,
    resample_by_arc_length,
    stroke_path,
    variant_path,
)
from digitact.clients.simulation.writers import (
    DROP_FLOOR_N,
    DROP_FRACTION,
    DROP_S,
    PAD_HALF_SIZE_M,
    PAUSE_RAMP_S,
    PAUSE_S,
    Variant,
    Writer,
    parse_variant,
)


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
            # 0.8–4 s per digit, ±10 % per trial, plus at most one pause and its ramps.
            assert 0.72 - 1e-3 < plan.duration < 4.4 + PAUSE_S[1] + PAUSE_RAMP_S
            assert plan.press.min() >= 0 and 0.4 < plan.press.max() < 7.0
            assert plan.press[0] < 0.05 * plan.press.max()  # touch-down ramps up
            # m/s, a finger's pace: fast writers (under a second per digit) reach ~1 m/s on a large 8.
            assert np.linalg.norm(plan.velocity(), axis=1).max() < 1.3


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


# --- styles --------------------------------------------------------------------------------------------


def turning_deg(path):
    """Total signed change of heading along ``path`` (anticlockwise positive) [degrees]."""
    d = np.diff(path, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(np.degrees(heading[-1] - heading[0]))


def first_direction(path):
    d = path[3] - path[0]
    return d / np.linalg.norm(d)


def back_to_start(path):
    """Index in the middle of the path where it comes closest to its start (an 8's crossing, a 9's loop end)."""
    n = len(path)
    middle = np.arange(int(0.2 * n), int(0.85 * n))
    return int(middle[np.argmin(np.linalg.norm(path[middle] - path[0], axis=1))])


def assert_protocol(digit, path):
    """The digit is drawn as the protocol says: start, first direction, sense of rotation, finish."""
    n = len(path)
    x, y = path[:, 0], path[:, 1]
    go = first_direction(path)
    if digit == 0:
        assert signed_area(path) > 0.1 and y[0] > 0.3 and go[0] < 0  # from the top, anticlockwise
    elif digit == 1:
        assert go[0] > 0 and go[1] > 0  # the flick up-right …
        assert np.all(np.diff(y[int(0.6 * n) :]) < 0) and y[-1] == pytest.approx(y.min())  # … then down
    elif digit == 2:
        assert x[0] < 0 < y[0] and go[0] > 0 and go[1] > 0  # from the upper left, up over the top …
        assert turning_deg(path[: int(0.25 * n)]) < -30  # … clockwise …
        assert y[-1] == pytest.approx(y.min()) and np.all(np.diff(x[-15:]) > 0)  # … and right along the base
    elif digit == 3:
        assert x[0] < 0 < y[0] and go[1] > 0 and x[-1] < 0 and y[-1] < 0  # top left to bottom left
        assert signed_area(path[: int(0.4 * n)]) < 0 and signed_area(path[int(0.6 * n) :]) < 0  # both clockwise
    elif digit == 4:
        assert y[0] == pytest.approx(y.min()) and go[1] > 0.9  # up the stem …
        assert np.argmax(y) < np.argmin(x) < n - 1  # … down to the left …
        assert np.all(np.diff(x[-10:]) > 0)  # … then right along the bar
    elif digit == 5:
        assert y[0] == pytest.approx(y.max()) and go[0] < -0.9  # left along the top
        assert turning_deg(path[int(0.6 * n) :]) < -90  # the bowl clockwise
    elif digit == 6:
        assert x[0] > 0 and y[0] > 0 and go[0] < 0  # from the top right, anticlockwise
        assert signed_area(path) > 0 and turning_deg(path[int(0.6 * n) :]) > 90
    elif digit == 7:
        assert go[0] > 0.9 and y[-1] == pytest.approx(y.min())  # right along the top, then down
        assert np.argmax(x) < n / 2 and y[np.argmax(x)] > 0.3
    elif digit == 8:
        k = back_to_start(path)
        assert np.linalg.norm(path[k] - path[0]) < 0.02 and np.linalg.norm(path[-1] - path[0]) < 1e-6
        assert path[20][0] < x[0] and path[20][1] < y[0]  # the lower loop first, down its left side …
        assert signed_area(path[: k + 1]) > 0.05 and signed_area(path[k:]) < -0.05  # … anticlockwise, then clockwise
    elif digit == 9:
        k = back_to_start(path)
        assert go[1] > 0.9 and x[0] > np.mean(x[:k])  # from the loop's right side, up …
        assert signed_area(path[: k + 1]) > 0.05  # … the loop anticlockwise …
        assert np.argmin(y) > k and turning_deg(path[int(0.85 * n) :]) < 5  # … then down, hooking clockwise if at all


def family_styles(digit, family, rng, count=25):
    """``count`` random styles of the family, and its ranges' two extreme corners."""
    ranges = {knob: STYLE_FAMILIES[family].range(digit, knob) for knob in KNOBS[digit]}
    yield {knob: low for knob, (low, _) in ranges.items()}
    yield {knob: high for knob, (_, high) in ranges.items()}
    for _ in range(count):
        yield STYLE_FAMILIES[family].draw(digit, rng)


def test_the_default_style_is_the_protocol_template():
    for digit in DIGITS:
        np.testing.assert_array_equal(stroke_path(digit, default_style(digit)), stroke_path(digit))
        np.testing.assert_array_equal(stroke_path(digit, {}), stroke_path(digit))
    assert_protocol(4, stroke_path(4))


def test_styles_are_checked():
    with pytest.raises(ValueError, match="knob 'hook'"):
        stroke_path(1, {"hook": 0.5})
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        stroke_path(9, {"hook": 1.5})
    with pytest.raises(ValueError, match="digit"):
        stroke_path(10)
    with pytest.raises(ValueError, match="style family"):
        Writer("w", style_family="gothic")
    with pytest.raises(ValueError, match="style families"):
        Writer.random("w", np.random.default_rng(0), families=["gothic"])


@pytest.mark.parametrize("digit", DIGITS)
@pytest.mark.parametrize("family", list(STYLE_FAMILIES))
def test_every_style_keeps_the_protocols_direction(digit, family):
    template = stroke_path(digit)
    rng = np.random.default_rng(digit)
    for style in family_styles(digit, family, rng):
        path = stroke_path(digit, style)
        assert_protocol(digit, path)
        assert first_direction(path) @ first_direction(template) > 0.5, style
        if abs(signed_area(template)) > 0.1:  # not the 8, whose two loops cancel (checked loop by loop)
            assert np.sign(signed_area(path)) == np.sign(signed_area(template))


def test_writers_shapes_keep_the_protocols_direction():
    """With everything a writer adds to the style (jitter, wobble, their own deviations, slant), tremor aside."""
    rng = np.random.default_rng(11)
    for i in range(40):
        writer = Writer.random(f"w{i}", rng, families=list(STYLE_FAMILIES))
        writer.tremor_m = 0.0
        for digit in DIGITS:
            path = resample_by_arc_length(writer.plan(digit, Variant(), rng).point, 100)
            n = len(path)
            template = resample_by_arc_length(stroke_path(digit), 100)
            assert first_direction(path) @ first_direction(template) > 0.5, (writer, digit)
            if digit in (0, 6):
                assert signed_area(path) > 0
            elif digit == 2:
                assert signed_area(path[: int(0.3 * n)]) < 0
            elif digit == 3:
                assert signed_area(path[: int(0.4 * n)]) < 0 and signed_area(path[int(0.6 * n) :]) < 0
            elif digit == 5:
                assert signed_area(path[int(0.5 * n) :]) < 0
            elif digit in (8, 9):
                k = back_to_start(path)
                assert signed_area(path[: k + 1]) > 0 and (digit == 9 or signed_area(path[k:]) < 0)


@pytest.mark.parametrize("digit", DIGITS)
def test_extreme_knobs_stay_in_the_box_and_on_the_plate(digit, monkeypatch):
    knobs = list(KNOBS[digit])
    rng = np.random.default_rng(digit)
    corners = [dict(zip(knobs, values, strict=True)) for values in itertools.product((0.0, 1.0), repeat=len(knobs))]
    writer = Writer(
        "big", height_m=0.09, aspect=1.25, slant=0.3, centre_m=(0.01, -0.01), wobble=0.03, deviation=0.06, seed=3
    )
    for style in [corners[i] for i in rng.choice(len(corners), size=min(len(corners), 24), replace=False)]:
        path = stroke_path(digit, style)
        assert np.isfinite(path).all() and np.abs(path).max() <= 0.5 + 1e-9
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert steps.max() < 3 * np.median(steps)  # still one continuous, evenly spaced stroke
        monkeypatch.setattr(writer, "style_for", lambda _digit, style=style: dict(style))
        plan = writer.plan(digit, Variant(angle_deg=float(rng.uniform(-180, 180))), rng)
        assert np.abs(plan.point).max() < PAD_HALF_SIZE_M - 0.005


def test_writers_come_from_the_training_families_unless_asked():
    rng = np.random.default_rng(4)
    families = [Writer.random(f"w{i}", rng).style_family for i in range(300)]
    assert HELD_OUT_FAMILY not in families and set(families) == set(TRAINING_FAMILIES)
    held_out = {Writer.random(f"h{i}", rng, families=[HELD_OUT_FAMILY]).style_family for i in range(20)}
    assert held_out == {HELD_OUT_FAMILY}
    assert len(TRAINING_FAMILIES) >= 4 and HELD_OUT_FAMILY in STYLE_FAMILIES


def test_the_held_out_family_is_a_style_training_never_shows():
    held_out = STYLE_FAMILIES[HELD_OUT_FAMILY]
    assert set(HELD_OUT_KNOBS) == set(DIGITS)
    for digit, knobs in HELD_OUT_KNOBS.items():
        for knob in knobs:
            low, high = held_out.range(digit, knob)
            for name in TRAINING_FAMILIES:
                other_low, other_high = STYLE_FAMILIES[name].range(digit, knob)
                # Apart by more than two trial-to-trial jitters of the most variable writer (σ ≤ 0.05).
                gap = max(low - other_high, other_low - high)
                assert gap >= 0.1 - 1e-9, (digit, knob, name)
    # And the writers' own knob values, jitter aside, stay on their side.
    rng = np.random.default_rng(5)
    trained = [Writer.random(f"w{i}", rng) for i in range(100)]
    unseen = [Writer.random(f"h{i}", rng, families=[HELD_OUT_FAMILY]) for i in range(30)]
    for digit, knobs in HELD_OUT_KNOBS.items():
        for knob in knobs:
            a = [w.style_for(digit)[knob] for w in trained]
            b = [w.style_for(digit)[knob] for w in unseen]
            assert max(a) < min(b) or max(b) < min(a)


def test_a_writer_keeps_their_style_and_varies_it_a_little():
    writer = Writer.random("w", np.random.default_rng(6))
    assert writer.style_for(2) == writer.style_for(2)
    paths = [writer.plan(2, Variant(), np.random.default_rng(seed)).point for seed in range(3)]
    assert not np.allclose(paths[0][: len(paths[1])], paths[1][: len(paths[0])])


def normalised_shape(plan):
    """The path, by arc length, centred and scaled to unit spread on each axis (size and aspect removed)."""
    path = resample_by_arc_length(plan.point, 200)
    path = path - path.mean(axis=0)
    return path / path.std(axis=0)


def test_the_shape_wobbles_from_trial_to_trial():
    def spread(writer):
        shapes = [normalised_shape(writer.plan(6, Variant(), np.random.default_rng(seed))) for seed in range(6)]
        return np.mean([np.sqrt(np.mean((a - b) ** 2)) for a, b in itertools.combinations(shapes, 2)])

    steady = Writer("steady", style_family="round", style_jitter=0.0, wobble=0.0, tremor_m=0.0001, seed=7)
    wobbly = Writer("wobbly", style_family="round", style_jitter=0.05, wobble=0.025, tremor_m=0.0001, seed=7)
    assert spread(wobbly) > 3 * spread(steady)


def test_durations_span_0_8_to_4_s():
    rng = np.random.default_rng(8)
    durations = np.array([Writer.random(f"w{i}", rng).duration_s for i in range(2000)])
    assert durations.min() >= 0.8 and durations.max() <= 4.0
    assert durations.min() < 0.9 and durations.max() > 3.5  # the whole range is used …
    assert 1.6 < np.median(durations) < 2.0  # … most writers near 2 s
    assert 0.03 < np.mean(durations < 1.0) < 0.15 and 0.05 < np.mean(durations > 3.0) < 0.2
    writer = Writer("w", duration_s=0.8)
    trials = [writer.plan(1, Variant(), np.random.default_rng(seed)).duration for seed in range(20)]
    assert 0.72 - 1e-3 <= min(trials) and max(trials) <= 0.88


def test_pauses_and_pressure_drops_keep_the_finger_on_the_pad():
    rng = np.random.default_rng(9)
    for i in range(12):
        writer = Writer.random(f"w{i}", rng)
        writer.pause_chance = writer.drop_chance = 1.0
        digit = i % 10
        plan = writer.plan(digit, Variant(), rng)
        assert len(plan.pauses) == 1 and len(plan.drops) == 1
        assert plan.press[1:].min() > 0  # one continuous touch, never lifted
        steps = np.linalg.norm(np.diff(plan.point, axis=0), axis=1)
        assert steps.max() < 0.002  # m per ms: no jumps
        (start, end), (drop_start, drop_end) = plan.pauses[0], plan.drops[0]
        assert PAUSE_S[0] - 1e-9 <= end - start <= PAUSE_S[1] + 1e-9
        still = (plan.t >= start) & (plan.t <= end)
        dropping = (plan.t >= drop_start) & (plan.t <= drop_end)
        # Standing still but for the tremor, and still pressing (a drop may fall in the pause).
        assert np.abs(plan.point[still] - plan.point[still].mean(axis=0)).max() < 2.2 * writer.tremor_m
        assert plan.press[still & ~dropping].min() > 0.3 * writer.press_n
        assert DROP_S[0] - 1e-9 <= drop_end - drop_start <= DROP_S[1] + 1e-9
        floor = plan.press[dropping].min()
        # Down to 30–60 % of the trial's level (within ±15 % of the writer's), never below the floor
        # that keeps the touch one touch (or 80 % of a lighter writer's level).
        lowest = max(0.85 * DROP_FRACTION[0] * writer.press_n, min(DROP_FLOOR_N, 0.8 * 0.85 * writer.press_n))
        highest = max(1.15 * DROP_FRACTION[1] * writer.press_n, min(DROP_FLOOR_N, 0.8 * 1.15 * writer.press_n))
        assert lowest - 1e-9 <= floor <= highest + 1e-9
        assert floor >= min(DROP_FLOOR_N, 0.8 * 0.85 * writer.press_n) - 1e-9
        assert floor < 0.85 * np.median(plan.press[~dropping])


def test_pauses_and_drops_happen_now_and_then():
    rng = np.random.default_rng(10)
    trials = [w.plan(d, Variant(), rng) for w in (Writer.random(f"w{i}", rng) for i in range(40)) for d in DIGITS]
    paused = np.mean([bool(p.pauses) for p in trials])
    dropped = np.mean([bool(p.drops) for p in trials])
    assert 0.07 < paused < 0.25 and 0.07 < dropped < 0.25
    assert all(p.press[1:].min() > 0 for p in trials)


def test_the_same_seed_gives_the_same_stroke():
    def draw(seed):
        rng = np.random.default_rng(seed)
        writer = Writer.random("w", rng, families=STYLE_FAMILIES)
        writer.pause_chance = writer.drop_chance = 0.5
        return writer, [writer.plan(d, Variant(reversed_=True, angle_deg=30), rng) for d in DIGITS]

    (w1, plans1), (w2, plans2), (_, plans3) = draw(12), draw(12), draw(13)
    assert w1.style_family == w2.style_family and w1.style_for(9) == w2.style_for(9)
    for a, b in zip(plans1, plans2, strict=True):
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.point, b.point)
        np.testing.assert_array_equal(a.press, b.press)
        assert (a.pauses, a.drops) == (b.pauses, b.drops)
    assert any(
        len(a.t) != len(c.t) or not np.array_equal(a.point, c.point) for a, c in zip(plans1, plans3, strict=True)
    )
