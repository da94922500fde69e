"""The digits 0–9 as one continuous stroke each, following the paper's drawing protocol, in many styles.

Each digit is a chain of line, Bézier and (super)elliptic-arc pieces in a unit
box (height 1, centred on the origin, x to the writer's right, y up),
traversed in the protocol's direction (the paper's Fig. 3, top row):

- 1: a short flick up-right into the top, then straight down;
- 2: over the top clockwise, diagonally down to the left, then right along the base;
- 3: two bowls, both clockwise, from the top left to the bottom left;
- 4: up the stem, down the diagonal to the left, then right along the bar;
- 5: left along the top, down, then the bowl clockwise;
- 6: from the top right anticlockwise down the back, then the loop anticlockwise;
- 7: right along the top, then down the diagonal;
- 8: from the crossing, the lower loop anticlockwise, then the upper loop clockwise;
- 9: the loop anticlockwise from its right side, then down the stem into a hook;
- 0: one anticlockwise oval from the top.

**Style knobs.** The chain's geometry is set by a few knobs per digit, each a
number in [0, 1] (``KNOBS[digit]`` lists them with their defaults). The
defaults draw the protocol's template (the one shape this module drew before
it had styles); a knob changes proportions, curvature or corners, never the
stroke order, the start or the sense of rotation. Most knobs map 0 → one
extreme, 0.5 → the template, 1 → the other extreme. Shared knobs:

- ``corner``: rounds the sharp junctions (0: sharp, the template; 1: a fillet
  cutting 0.15 box heights into each side);
- ``width``: horizontal scale (0.7–1.3×);
- ``boxy``: arcs from ellipses (0) towards superellipses with flat sides (1).

``stroke_path(digit, style)`` takes a mapping knob → value (missing knobs keep
their defaults). ``variant_path`` reverses or rotates the points (variants
drawn for real, not only augmented).

**Style families.** A ``StyleFamily`` is a distribution over the knobs: a
uniform range per knob, per digit (knobs it does not name vary a little about
their defaults). ``STYLE_FAMILIES`` holds five training families and one held
out (``HELD_OUT_FAMILY``), whose ranges on the knobs named in
``HELD_OUT_KNOBS`` overlap no training family's, so that a network trained on
the others has not seen that style.
"""

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = [
    "DIGITS",
    "HELD_OUT_FAMILY",
    "HELD_OUT_KNOBS",
    "KNOBS",
    "STYLE_FAMILIES",
    "TRAINING_FAMILIES",
    "Arc",
    "Bend",
    "Line",
    "StyleFamily",
    "default_style",
    "resample_by_arc_length",
    "stroke_path",
    "variant_path",
]

DIGITS = tuple(range(10))

Style = Mapping[str, float]
"""Knob name → value in [0, 1]."""


class Piece(Protocol):
    """A piece of a stroke: ``n`` points from its start to its end."""

    def points(self, n: int) -> np.ndarray: ...


@dataclass(frozen=True)
class Line:
    """A straight piece from ``start`` to ``end`` (unit-box coordinates)."""

    start: tuple[float, float]
    end: tuple[float, float]

    def points(self, n: int) -> np.ndarray:
        """``n`` points from start to end."""
        s = np.linspace(0.0, 1.0, n)[:, None]
        return (1 - s) * np.asarray(self.start) + s * np.asarray(self.end)


@dataclass(frozen=True)
class Bend:
    """A quadratic Bézier from ``start`` to ``end``, bowed sideways by ``bow`` chord lengths.

    The control point sits ``bow`` chord lengths to the left of the chord's middle (seen along the
    travel), so a positive bow bulges left and turns clockwise, a negative one bulges right and turns
    anticlockwise; 0 is the straight line.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    bow: float = 0.0

    def points(self, n: int) -> np.ndarray:
        """``n`` points from start to end."""
        a, b = np.asarray(self.start), np.asarray(self.end)
        chord = b - a
        control = (a + b) / 2 + self.bow * np.array([-chord[1], chord[0]])
        return _bezier(a, control, b, n)


@dataclass(frozen=True)
class Arc:
    """An arc about ``centre`` with radii ``radii`` from angle ``from_deg`` to ``to_deg``.

    Increasing angles run anticlockwise, decreasing ones clockwise. ``power`` 2 is an ellipse;
    higher powers give a superellipse, flatter at the sides and squarer at the diagonals (the
    angle is then a parameter, not the polar angle).
    """

    centre: tuple[float, float]
    radii: tuple[float, float]
    from_deg: float
    to_deg: float
    power: float = 2.0

    def points(self, n: int) -> np.ndarray:
        """``n`` points from ``from_deg`` to ``to_deg``."""
        return self._at(np.deg2rad(np.linspace(self.from_deg, self.to_deg, n)))

    def point(self, deg: float) -> tuple[float, float]:
        """The arc's point at angle ``deg``."""
        x, y = self._at(np.array([math.radians(deg)]))[0]
        return (float(x), float(y))

    @property
    def start(self) -> tuple[float, float]:
        """The point at ``from_deg``."""
        return self.point(self.from_deg)

    @property
    def end(self) -> tuple[float, float]:
        """The point at ``to_deg``."""
        return self.point(self.to_deg)

    def _at(self, angles: np.ndarray) -> np.ndarray:
        e = 2.0 / self.power
        c, s = np.cos(angles), np.sin(angles)
        return np.stack(
            [
                self.centre[0] + self.radii[0] * np.sign(c) * np.abs(c) ** e,
                self.centre[1] + self.radii[1] * np.sign(s) * np.abs(s) ** e,
            ],
            axis=1,
        )


def _bezier(a: np.ndarray, control: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - s) ** 2 * a + 2 * (1 - s) * s * control + s**2 * b


# --- knobs -------------------------------------------------------------------------------------------

_SHARED = {"corner": 0.0, "width": 0.5, "boxy": 0.0}

KNOBS: dict[int, dict[str, float]] = {
    0: {"close": 0.5, "width": 0.5, "boxy": 0.0},
    1: {"flick": 0.5, "flick_angle": 0.5, "corner": 0.0},
    2: {"top_width": 0.5, "top_height": 0.5, "top_reach": 0.5, "neck_bend": 0.5, "base": 0.5, **_SHARED},
    3: {"bowls": 0.5, "middle": 0.5, "open": 0.5, "width": 0.5, "boxy": 0.0},
    4: {"steep": 0.5, "bar_height": 0.5, "bar_length": 0.5, "corner": 0.0, "width": 0.5},
    5: {"top_length": 0.5, "bowl_size": 0.5, "bowl_flat": 0.5, "bowl_entry": 0.5, "bowl_end": 0.5, **_SHARED},
    6: {"curl": 0.5, "loop_size": 0.5, "close": 0.5, "width": 0.5, "boxy": 0.0},
    7: {"top_length": 0.5, "bend": 0.5, "foot": 0.5, "corner": 0.0, "width": 0.5},
    8: {"loops": 0.5, "upper_width": 0.5, "width": 0.5, "boxy": 0.0},
    9: {"loop_size": 0.5, "stem_bend": 0.5, "stem_lean": 0.5, "hook": 0.5, "width": 0.5, "boxy": 0.0},
}
"""Each digit's knobs and their defaults (the protocol's template). What they do:

- 0 ``close``: where the oval ends (0: 40° short of its start, 1: 60° past it).
- 1 ``flick``: length of the up-stroke (0: almost none, 1: 0.6 box heights); ``flick_angle``: 20°–70°.
- 2 ``top_width``/``top_height``: the top's half-width 0.2–0.4 and height (0: flat, 1: tall and round);
  ``top_reach``: how far round the top goes before the diagonal; ``neck_bend``: the diagonal from
  slightly concave (0) through straight (0.5) to a swan neck (1); ``base``: length of the base.
- 3 ``bowls``: where the bowls meet (0: a big upper bowl, 1: a small one); ``middle``: 0 a round
  nose, 0.5 the template's cusp, 1 a pointed middle; ``open``: how far the bowls' ends reach round.
- 4 ``steep``: the diagonal (0: shallow, 1: steep); ``bar_height``: −0.32…+0.1; ``bar_length``: how far
  the bar runs past the stem (0: not at all).
- 5 ``top_length``; ``bowl_size``; ``bowl_flat`` (0: taller than wide, 1: flat); ``bowl_entry``: where the
  down-stroke meets the bowl; ``bowl_end``: how far the bowl comes round.
- 6 ``curl``: how far the top curls over; ``loop_size``; ``close``: how far the loop closes.
- 7 ``top_length``; ``bend``: the diagonal (0: sagging, clockwise; 0.5 straight; 1: bowed up-left,
  anticlockwise, steep at the foot); ``foot``: where the diagonal ends (0: far left).
- 8 ``loops``: where they meet (0: small lower loop, 1: small upper loop); ``upper_width``.
- 9 ``loop_size``; ``stem_bend`` (0: slightly concave, 0.5 straight, 1: bowed right); ``stem_lean``; ``hook``
  (0: none, 0.5: a half turn, the template, 1: 210°).
"""


def default_style(digit: int) -> dict[str, float]:
    """The knob values of the protocol's template for ``digit``."""
    _check_digit(digit)
    return dict(KNOBS[digit])


def _knob(k: float, low: float, mid: float, high: float) -> float:
    """A knob value in [0, 1] mapped piecewise linearly: 0 → ``low``, 0.5 → ``mid``, 1 → ``high``."""
    return low + 2 * k * (mid - low) if k <= 0.5 else mid + 2 * (k - 0.5) * (high - mid)


def _power(style: Style) -> float:
    return 2.0 + 2.5 * style["boxy"]


def _unit_point(deg: float, power: float) -> tuple[float, float]:
    """The point at ``deg`` on the unit (super)ellipse of ``power``."""
    return Arc((0.0, 0.0), (1.0, 1.0), deg, deg, power).point(deg)


# --- the digits, knob by knob ------------------------------------------------------------------------
# Each returns (pieces, corners): corners are the indices i of pieces whose junction with piece i − 1 is
# sharp (rounded off by the ``corner`` knob).

Chain = tuple[list[Piece], tuple[int, ...]]


def _zero(k: Style) -> Chain:
    end = _knob(k["close"], 400.0, 440.0, 500.0)
    return [Arc((0.0, 0.0), (0.3, 0.5), 80.0, end, _power(k))], ()


def _one(k: Style) -> Chain:
    top = (0.05, 0.5)
    length = _knob(k["flick"], 0.02, math.sqrt(0.125), 0.6)
    angle = math.radians(_knob(k["flick_angle"], 20.0, 45.0, 70.0))
    start = (top[0] - length * math.cos(angle), top[1] - length * math.sin(angle))
    return [Line(start, top), Line(top, (0.05, -0.5))], (1,)


def _two(k: Style) -> Chain:
    radii = (_knob(k["top_width"], 0.2, 0.3, 0.4), _knob(k["top_height"], 0.14, 0.28, 0.36))
    top = Arc((0.0, 0.48 - radii[1]), radii, 160.0, _knob(k["top_reach"], 10.0, -20.0, -55.0), _power(k))
    corner = (-0.3, -0.5)
    base_end = (corner[0] + _knob(k["base"], 0.25, 0.65, 0.8), -0.5)
    neck = Bend(top.end, corner, _knob(k["neck_bend"], -0.08, 0.0, 0.3))
    return [top, neck, Line(corner, base_end)], (1, 2)


def _three(k: Style) -> Chain:
    power = _power(k)
    middle_y = _knob(k["bowls"], -0.15, 0.0, 0.15)
    # Below 0.5 the bowls are joined by a small anticlockwise nose; above, they meet at a point.
    nose = 0.09 * max(0.0, 1.0 - 2.0 * k["middle"])
    meet = 40.0 * max(0.0, 2.0 * k["middle"] - 1.0)
    upper_end, lower_start = -90.0 - meet, 90.0 + meet
    upper_unit, lower_unit = _unit_point(upper_end, power), _unit_point(lower_start, power)
    # Radii chosen so the upper bowl's top is at 0.5, the lower's bottom at −0.5, and they meet at middle_y.
    ry_upper = (0.5 - middle_y - nose) / (1.0 - upper_unit[1])
    ry_lower = (middle_y - nose + 0.5) / (1.0 + lower_unit[1])
    rx_upper = 0.27 * math.sqrt((0.5 - middle_y) / 0.5)
    rx_lower = 0.3 * math.sqrt((0.5 + middle_y) / 0.5)
    start = _knob(k["open"], 125.0, 150.0, 175.0)
    upper = Arc((0.0, 0.5 - ry_upper), (rx_upper, ry_upper), start, upper_end, power)
    joint = upper.end
    pieces: list[Piece] = [upper]
    if nose > 0:
        pieces.append(Arc((joint[0], middle_y), (nose, nose), 90.0, 270.0))
        joint = (joint[0], middle_y - nose)
    lower_centre = (joint[0] - rx_lower * lower_unit[0], -0.5 + ry_lower)
    pieces.append(Arc(lower_centre, (rx_lower, ry_lower), lower_start, -start, power))
    return pieces, ()


def _four(k: Style) -> Chain:
    stem_x = 0.15
    bar_y = _knob(k["bar_height"], -0.32, -0.15, 0.1)
    left = (stem_x - _knob(k["steep"], 0.62, 0.5, 0.25), bar_y)
    bar_end = (stem_x + _knob(k["bar_length"], 0.0, 0.2, 0.33), bar_y)
    top = (stem_x, 0.5)
    return [Line((stem_x, -0.5), top), Line(top, left), Line(left, bar_end)], (1, 2)


def _five(k: Style) -> Chain:
    corner = (-0.22, 0.5)
    r = _knob(k["bowl_size"], 0.22, 0.3, 0.34)
    radii = (r, r * _knob(k["bowl_flat"], 1.15, 1.0, 0.65))
    entry = _knob(k["bowl_entry"], 160.0, 135.0, 105.0)
    bowl = Arc((0.0, -0.5 + radii[1]), radii, entry, _knob(k["bowl_end"], -125.0, -150.0, -190.0), _power(k))
    start = (_knob(k["top_length"], 0.0, 0.3, 0.42), 0.5)
    return [Line(start, corner), Line(corner, bowl.start), bowl], (1, 2)


def _six(k: Style) -> Chain:
    back = Arc((0.02, -0.05), (0.3, 0.45), _knob(k["curl"], 15.0, 40.0, 75.0), 265.0, _power(k))
    ry = _knob(k["loop_size"], 0.16, 0.25, 0.33)
    rx = 0.28 * (ry / 0.25) ** 0.7
    bottom = back.end
    loop = Arc((bottom[0], bottom[1] + ry), (rx, ry), -90.0, _knob(k["close"], 150.0, 180.0, 230.0), _power(k))
    return [back, loop], ()


def _seven(k: Style) -> Chain:
    corner = (0.3, 0.5)
    start = (_knob(k["top_length"], -0.05, -0.3, -0.45), 0.5)
    foot = (_knob(k["foot"], -0.3, -0.1, 0.1), -0.5)
    return [Line(start, corner), Bend(corner, foot, _knob(k["bend"], 0.22, 0.0, -0.22))], (1,)


def _eight(k: Style) -> Chain:
    cross_y = _knob(k["loops"], -0.12, 0.0, 0.12)
    lower_ry, upper_ry = (cross_y + 0.5) / 2, (0.46 - cross_y) / 2
    upper_rx = 0.28 * _knob(k["upper_width"], 0.6, 0.23 / 0.28, 1.0)
    return [
        Arc((0.0, cross_y - lower_ry), (0.28, lower_ry), 90.0, 450.0, _power(k)),
        Arc((0.0, cross_y + upper_ry), (upper_rx, upper_ry), 270.0, -90.0, _power(k)),
    ], ()


def _nine(k: Style) -> Chain:
    scale = _knob(k["loop_size"], 0.7, 1.0, 1.2)
    radii = (0.27 * scale, 0.25 * scale)
    loop = Arc((0.0, 0.47 - radii[1]), radii, 0.0, 360.0, _power(k))
    sweep = _knob(k["hook"], 0.0, 180.0, 210.0)
    hook_r = 0.2
    # The stem stops where the hook, curling from it, just reaches the bottom of the box.
    stem_end = (
        radii[0] - _knob(k["stem_lean"], 0.2, 0.07, -0.03),
        -0.5 + hook_r * math.sin(math.radians(min(sweep, 90.0))),
    )
    pieces: list[Piece] = [loop, Bend(loop.end, stem_end, _knob(k["stem_bend"], -0.05, 0.0, 0.25))]
    if sweep > 0.5:
        pieces.append(Arc((stem_end[0] - hook_r, stem_end[1]), (hook_r, hook_r), 0.0, -sweep))
    return pieces, ()


_BUILDERS = {0: _zero, 1: _one, 2: _two, 3: _three, 4: _four, 5: _five, 6: _six, 7: _seven, 8: _eight, 9: _nine}

# The fillet at a sharp corner cuts this far into each side at ``corner`` = 1 [box heights].
_MAX_CORNER_CUT = 0.15


def _check_digit(digit: int) -> None:
    if digit not in KNOBS:
        raise ValueError(f"digit must be 0..9, got {digit!r}")


def _resolve(digit: int, style: Style | None) -> dict[str, float]:
    knobs = dict(KNOBS[digit])
    for name, value in (style or {}).items():
        if name not in knobs:
            raise ValueError(f"digit {digit} has no style knob {name!r}; its knobs: {', '.join(knobs)}")
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"style knob {name!r} must be in [0, 1], got {value!r}")
        knobs[name] = float(value)
    return knobs


def stroke_path(digit: int, style: Style | None = None, n: int = 400) -> np.ndarray:
    """The digit's stroke as ``n`` points (n, 2) evenly spaced by arc length, unit-box coordinates.

    ``style`` maps knob names (``KNOBS[digit]``) to values in [0, 1]; missing knobs keep their
    defaults, and ``None`` draws the protocol's template. The path stays inside the unit box
    (|x|, |y| ≤ 0.5): styles that would leave it are shrunk about the origin.
    """
    _check_digit(digit)
    knobs = _resolve(digit, style)
    pieces, corners = _BUILDERS[digit](knobs)
    cut = _MAX_CORNER_CUT * knobs.get("corner", 0.0)
    dense = _round_corners([piece.points(200) for piece in pieces], corners, cut)
    dense[:, 0] *= _knob(knobs.get("width", 0.5), 0.7, 1.0, 1.3)
    reach = np.abs(dense).max()
    if reach > 0.5:
        dense *= 0.5 / reach
    return resample_by_arc_length(dense, n)


def _round_corners(parts: list[np.ndarray], corners: Collection[int], cut: float) -> np.ndarray:
    """The parts joined, each listed junction replaced by a quadratic Bézier fillet ``cut`` long on each side.

    The cut is at most 45 % of either neighbouring part, so two fillets never overlap.
    """
    lengths = [_polyline_length(p) for p in parts]
    parts = list(parts)
    if cut > 0:
        for i in sorted(corners):
            d = min(cut, 0.45 * lengths[i - 1], 0.45 * lengths[i])
            if d < 1e-9:
                continue
            junction = parts[i][0].copy()
            before, after = _trim_end(parts[i - 1], d), _trim_start(parts[i], d)
            parts[i - 1] = np.concatenate([before, _bezier(before[-1], junction, after[0], 40)])
            parts[i] = after
    return np.concatenate(parts)


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _trim_start(points: np.ndarray, d: float) -> np.ndarray:
    """``points`` without their first ``d`` of length (starting exactly ``d`` in)."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    keep = s > d
    first = np.array([np.interp(d, s, points[:, 0]), np.interp(d, s, points[:, 1])])
    return np.concatenate([first[None], points[keep]])


def _trim_end(points: np.ndarray, d: float) -> np.ndarray:
    """``points`` without their last ``d`` of length."""
    return _trim_start(points[::-1], d)[::-1]


def resample_by_arc_length(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along the polyline ``points`` (m, 2)."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.r_[True, steps > 1e-12]
    points = points[keep]
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, points[:, 0]), np.interp(targets, s, points[:, 1])], axis=1)


def variant_path(path: np.ndarray, *, reversed_: bool = False, angle_deg: float = 0.0) -> np.ndarray:
    """The same shape traversed backwards and/or rotated anticlockwise by ``angle_deg`` about the box centre."""
    out = path[::-1] if reversed_ else path
    if angle_deg:
        a = math.radians(angle_deg)
        rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        out = out @ rotation.T
    return np.ascontiguousarray(out)


# --- style families ----------------------------------------------------------------------------------

# Knobs a family does not name vary uniformly this far either side of their default.
_NEUTRAL_SPREAD = 0.15

Ranges = Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class StyleFamily:
    """A way of writing many people share: a uniform range per style knob, per digit."""

    name: str
    description: str
    shared: Ranges = field(default_factory=dict)
    """Ranges of the shared knobs (``corner``, ``width``, ``boxy``), for every digit that has them."""
    digits: Mapping[int, Ranges] = field(default_factory=dict)
    """Ranges of one digit's knobs; these override ``shared``."""

    def range(self, digit: int, knob: str) -> tuple[float, float]:
        """The family's range of ``knob`` for ``digit`` (about the default for knobs it does not name)."""
        _check_digit(digit)
        if knob not in KNOBS[digit]:
            raise ValueError(f"digit {digit} has no style knob {knob!r}")
        if knob in self.digits.get(digit, {}):
            return self.digits[digit][knob]
        if knob in self.shared:
            return self.shared[knob]
        default = KNOBS[digit][knob]
        return (max(0.0, default - _NEUTRAL_SPREAD), min(1.0, default + _NEUTRAL_SPREAD))

    def draw(self, digit: int, rng: np.random.Generator) -> dict[str, float]:
        """One writer's knob values for ``digit``: uniform within the family's ranges."""
        low, high = np.array([self.range(digit, knob) for knob in KNOBS[digit]]).T
        return dict(zip(KNOBS[digit], (float(v) for v in rng.uniform(low, high)), strict=True))


def _families(*families: StyleFamily) -> dict[str, StyleFamily]:
    return {family.name: family for family in families}


STYLE_FAMILIES: dict[str, StyleFamily] = _families(
    StyleFamily(
        "school",
        "The protocol as taught: close to the template, nearly sharp corners.",
        shared={"corner": (0.0, 0.2), "width": (0.4, 0.6), "boxy": (0.0, 0.15)},
    ),
    StyleFamily(
        "round",
        "Soft: rounded corners, wide round tops and bowls, curved diagonals and stems.",
        shared={"corner": (0.5, 1.0), "width": (0.55, 0.85), "boxy": (0.0, 0.05)},
        digits={
            0: {"close": (0.5, 0.75)},
            1: {"flick": (0.45, 0.75), "flick_angle": (0.3, 0.6)},
            2: {
                "top_width": (0.55, 0.85),
                "top_height": (0.6, 0.9),
                "top_reach": (0.45, 0.75),
                "neck_bend": (0.6, 0.9),
            },
            3: {"middle": (0.0, 0.3), "open": (0.5, 0.8)},
            4: {"steep": (0.2, 0.5)},
            5: {"bowl_size": (0.5, 0.8), "bowl_flat": (0.1, 0.4), "bowl_entry": (0.5, 0.8)},
            6: {"curl": (0.5, 0.75), "loop_size": (0.55, 0.85)},
            7: {"bend": (0.1, 0.35)},
            8: {"upper_width": (0.5, 0.75)},
            9: {"stem_bend": (0.6, 0.9), "hook": (0.55, 0.9)},
        },
    ),
    StyleFamily(
        "angular",
        "Sharp: flat-sided arcs, sharp corners, flat tops and bowls, straight diagonals, pointed middles.",
        shared={"corner": (0.0, 0.1), "width": (0.35, 0.65), "boxy": (0.5, 1.0)},
        digits={
            0: {"close": (0.3, 0.55)},
            1: {"flick": (0.3, 0.6), "flick_angle": (0.0, 0.4)},
            2: {"top_height": (0.0, 0.35), "neck_bend": (0.4, 0.55), "base": (0.6, 0.95)},
            3: {"middle": (0.7, 1.0)},
            4: {"steep": (0.5, 0.9), "bar_length": (0.5, 0.9)},
            5: {"top_length": (0.4, 0.7), "bowl_flat": (0.6, 1.0)},
            6: {"curl": (0.3, 0.55), "loop_size": (0.3, 0.6)},
            7: {"top_length": (0.5, 0.9), "bend": (0.4, 0.6)},
            8: {"loops": (0.35, 0.65)},
            9: {"stem_bend": (0.35, 0.55), "hook": (0.25, 0.55)},
        },
    ),
    StyleFamily(
        "compact",
        "Narrow and economical: small loops and bowls, short flicks, bars and tops.",
        shared={"corner": (0.1, 0.5), "width": (0.0, 0.3), "boxy": (0.0, 0.4)},
        digits={
            1: {"flick": (0.1, 0.4)},
            2: {"top_width": (0.1, 0.4), "base": (0.1, 0.4)},
            3: {"bowls": (0.55, 0.75)},
            4: {"steep": (0.6, 1.0), "bar_length": (0.0, 0.35)},
            5: {"top_length": (0.0, 0.35), "bowl_size": (0.1, 0.4)},
            6: {"loop_size": (0.05, 0.35)},
            7: {"top_length": (0.0, 0.35), "foot": (0.55, 0.85)},
            8: {"loops": (0.5, 0.75), "upper_width": (0.2, 0.5)},
            9: {"loop_size": (0.05, 0.4), "hook": (0.3, 0.6)},
        },
    ),
    StyleFamily(
        "loopy",
        "Generous: big loops and bowls, ends that reach far round, long hooks, sagging diagonals.",
        shared={"corner": (0.3, 0.7), "width": (0.5, 0.9), "boxy": (0.0, 0.1)},
        digits={
            0: {"close": (0.55, 0.75)},
            1: {"flick": (0.55, 0.75)},
            2: {"top_width": (0.6, 1.0), "top_height": (0.5, 0.8), "top_reach": (0.55, 0.75)},
            3: {"bowls": (0.2, 0.5), "middle": (0.0, 0.25), "open": (0.6, 1.0)},
            4: {"bar_length": (0.5, 1.0)},
            5: {"bowl_size": (0.6, 1.0), "bowl_end": (0.6, 1.0)},
            6: {"curl": (0.55, 0.75), "loop_size": (0.7, 1.0), "close": (0.6, 1.0)},
            7: {"bend": (0.0, 0.25)},
            8: {"loops": (0.0, 0.35), "upper_width": (0.55, 0.75)},
            9: {"loop_size": (0.65, 1.0), "stem_bend": (0.5, 0.8), "hook": (0.7, 1.0)},
        },
    ),
    StyleFamily(
        "continental",
        "Held out. A European hand: a long steep up-stroke on the 1, a 7 bowed up-left, a 9 without a hook, "
        "a high bar on the 4, a swan-neck 2, a small upper bowl on the 3, a long top on the 5, a 6 that curls "
        "far over, an 8 with loops equally wide, a 0 whose end runs on past its start.",
        shared={"corner": (0.1, 0.4), "width": (0.3, 0.6), "boxy": (0.0, 0.3)},
        digits={
            0: {"close": (0.88, 1.0)},
            1: {"flick": (0.88, 1.0), "flick_angle": (0.8, 1.0)},
            2: {"top_reach": (0.88, 1.0)},
            3: {"bowls": (0.88, 1.0)},
            4: {"bar_height": (0.85, 1.0)},
            5: {"top_length": (0.85, 1.0)},
            6: {"curl": (0.88, 1.0)},
            7: {"bend": (0.85, 1.0), "top_length": (0.6, 0.9)},
            8: {"upper_width": (0.88, 1.0)},
            9: {"hook": (0.0, 0.12), "stem_bend": (0.4, 0.6)},
        },
    ),
)
"""All families by name, the held-out one included."""

HELD_OUT_FAMILY = "continental"
"""The family no training set should draw from: a style the network has not seen."""

TRAINING_FAMILIES: tuple[str, ...] = tuple(name for name in STYLE_FAMILIES if name != HELD_OUT_FAMILY)
"""The families writers come from unless asked otherwise."""

HELD_OUT_KNOBS: dict[int, tuple[str, ...]] = {
    0: ("close",),
    1: ("flick", "flick_angle"),
    2: ("top_reach",),
    3: ("bowls",),
    4: ("bar_height",),
    5: ("top_length",),
    6: ("curl",),
    7: ("bend",),
    8: ("upper_width",),
    9: ("hook",),
}
"""Per digit, the knobs on which the held-out family's range overlaps no training family's (with a gap
wider than a writer's trial-to-trial knob jitter)."""
