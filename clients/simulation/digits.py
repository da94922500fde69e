"""The digits 0–9 as one continuous stroke each, following the paper's drawing protocol.

Each digit is a chain of line and elliptic-arc pieces in a unit box (height
1, centred on the origin, x to the writer's right, y up), traversed in the
protocol's direction (the paper's Fig. 3, top row):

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

``stroke_path(digit)`` gives the points; ``variant_path`` reverses or
rotates them (variants drawn for real, not only augmented).
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DIGITS", "Arc", "Line", "resample_by_arc_length", "stroke_path", "variant_path"]

DIGITS = tuple(range(10))


@dataclass(frozen=True)
class Line:
    """A straight piece from ``start`` to ``end`` (unit-box coordinates)."""

    start: tuple[float, float]
    end: tuple[float, float]

    def points(self, n: int) -> np.ndarray:
        s = np.linspace(0.0, 1.0, n)[:, None]
        return (1 - s) * np.asarray(self.start) + s * np.asarray(self.end)


@dataclass(frozen=True)
class Arc:
    """An elliptic arc about ``centre`` with radii ``radii`` from angle ``from_deg`` to ``to_deg``.

    Increasing angles run anticlockwise, decreasing ones clockwise.
    """

    centre: tuple[float, float]
    radii: tuple[float, float]
    from_deg: float
    to_deg: float

    def points(self, n: int) -> np.ndarray:
        angles = np.deg2rad(np.linspace(self.from_deg, self.to_deg, n))
        return np.stack(
            [self.centre[0] + self.radii[0] * np.cos(angles), self.centre[1] + self.radii[1] * np.sin(angles)], axis=1
        )


def _arc_point(centre, radii, deg) -> tuple[float, float]:
    a = math.radians(deg)
    return (centre[0] + radii[0] * math.cos(a), centre[1] + radii[1] * math.sin(a))


_FIVE_BOWL = ((0.0, -0.2), (0.3, 0.3))
_TWO_TOP = ((0.0, 0.2), (0.3, 0.28))

PIECES: dict[int, tuple] = {
    1: (Line((-0.2, 0.25), (0.05, 0.5)), Line((0.05, 0.5), (0.05, -0.5))),
    2: (
        Arc(*_TWO_TOP, 160.0, -20.0),
        Line(_arc_point(*_TWO_TOP, -20.0), (-0.3, -0.5)),
        Line((-0.3, -0.5), (0.35, -0.5)),
    ),
    3: (Arc((0.0, 0.25), (0.27, 0.25), 150.0, -90.0), Arc((0.0, -0.25), (0.3, 0.25), 90.0, -150.0)),
    4: (Line((0.15, -0.5), (0.15, 0.5)), Line((0.15, 0.5), (-0.35, -0.15)), Line((-0.35, -0.15), (0.35, -0.15))),
    5: (
        Line((0.3, 0.5), (-0.22, 0.5)),
        Line((-0.22, 0.5), _arc_point(*_FIVE_BOWL, 135.0)),
        Arc(*_FIVE_BOWL, 135.0, -150.0),
    ),
    6: (Arc((0.02, -0.05), (0.3, 0.45), 40.0, 265.0), Arc((0.0, -0.25), (0.28, 0.25), -90.0, 180.0)),
    7: (Line((-0.3, 0.5), (0.3, 0.5)), Line((0.3, 0.5), (-0.1, -0.5))),
    8: (Arc((0.0, -0.25), (0.28, 0.25), 90.0, 450.0), Arc((0.0, 0.23), (0.23, 0.23), 270.0, -90.0)),
    9: (
        Arc((0.0, 0.22), (0.27, 0.25), 0.0, 360.0),
        Line((0.27, 0.22), (0.2, -0.3)),
        Arc((0.0, -0.3), (0.2, 0.2), 0.0, -180.0),
    ),
    0: (Arc((0.0, 0.0), (0.3, 0.5), 80.0, 440.0),),
}


def resample_by_arc_length(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along the polyline ``points`` (m, 2)."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.r_[True, steps > 1e-12]
    points = points[keep]
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, points[:, 0]), np.interp(targets, s, points[:, 1])], axis=1)


def stroke_path(digit: int, n: int = 400) -> np.ndarray:
    """The digit's stroke as ``n`` points (n, 2) evenly spaced by arc length, unit-box coordinates."""
    if digit not in PIECES:
        raise ValueError(f"digit must be 0..9, got {digit!r}")
    dense = np.concatenate([piece.points(200) for piece in PIECES[digit]])
    return resample_by_arc_length(dense, n)


def variant_path(path: np.ndarray, *, reversed_: bool = False, angle_deg: float = 0.0) -> np.ndarray:
    """The same shape traversed backwards and/or rotated anticlockwise by ``angle_deg`` about the box centre."""
    out = path[::-1] if reversed_ else path
    if angle_deg:
        a = math.radians(angle_deg)
        rotation = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        out = out @ rotation.T
    return np.ascontiguousarray(out)
