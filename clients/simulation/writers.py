"""Simulated writers: how one person draws a digit on the pad, in space, time and pressure.

A ``Writer`` holds one person's habits: a style family (``digits.STYLE_FAMILIES``)
and their own style-knob values drawn from it for each digit; size, aspect,
slant, where on the pad; speed and speed profile; pressure level and its
swing; tremor; their own small smooth deviations from the shapes, fixed per
digit; and how often they pause or lighten their press mid-stroke.
``Writer.plan`` turns a digit (and its variant) into a ``StrokePlan``: the
finger's path on the pad and the normal force over time, with trial-to-trial
variation of all of these, the shape included (knob jitter and a smooth
displacement field).

``Writer.random`` draws:

- the family uniformly among the training families (``digits.TRAINING_FAMILIES``;
  the held-out one only when asked for by name);
- the typical time per digit from a log-normal (median 1.8 s, σ of ln 0.5)
  truncated to 0.8–4 s: half of the writers take 1.35–2.4 s, about 8 % under
  1 s and 11 % over 3 s; each trial then takes ±10 % of it;
- the chance of a pause and of a pressure drop in a trial, each uniform in
  0–30 % (15 % on average). A pause: the finger decelerates to a stop, mostly at
  a corner or tight curve, stays still (still pressing) for 0.1–0.4 s, and goes
  on; the trial lasts that much longer. A drop: the press falls to 30–60 % of the
  trial's level for 50–200 ms and comes back; the finger never leaves the pad.

Coordinates are ``touchpad_surface``'s: metres, x to the writer's right, y up.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from digitact.clients.simulation.digits import (
    STYLE_FAMILIES,
    TRAINING_FAMILIES,
    resample_by_arc_length,
    stroke_path,
    variant_path,
)

__all__ = ["StrokePlan", "Variant", "Writer", "parse_variant"]

PAD_HALF_SIZE_M = 0.06
# Keep the fingertip this far inside the plate's edge [m].
EDGE_MARGIN_M = 0.008

DURATION_RANGE_S = (0.8, 4.0)
"""Writers' typical time per digit is drawn within this range [s] …"""
DURATION_MEDIAN_S = 1.8
"""… from a log-normal with this median [s] …"""
DURATION_LOG_SIGMA = 0.5
"""… and this standard deviation of its logarithm."""
PAUSE_S = (0.1, 0.4)
"""How long a mid-stroke pause keeps the finger still [s]."""
PAUSE_RAMP_S = 0.06
"""Time to slow into a pause, and to get going again after it [s]."""
DROP_S = (0.05, 0.2)
"""How long a pressure drop lasts, its fall and recovery included [s]."""
DROP_FRACTION = (0.3, 0.6)
"""The press at the bottom of a drop, as a fraction of the trial's level..."""
DROP_FLOOR_N = 0.45
"""...and never below this [N] (or 80 % of a lighter level): a finger that lightens mid-stroke still
presses; one that lets go lifts, which the protocol's one-stroke digits exclude. The segmenter's
release level is 0.15–0.25 N, so a lighter drop would split the digit."""
EVENT_CHANCE_MAX = 0.3
"""Writers' chances of a pause, and of a drop, in a trial are uniform in [0, this]."""


@dataclass(frozen=True)
class Variant:
    """How a digit is drawn: the protocol's way, reversed, and/or rotated about the pad normal."""

    reversed_: bool = False
    angle_deg: float = 0.0

    @property
    def name(self) -> str:
        """``standard``, ``reversed``, ``rot+90``, ``reversed+rot-45`` …"""
        parts = ["reversed"] if self.reversed_ else []
        if self.angle_deg:
            parts.append(f"rot{self.angle_deg:+g}")
        return "+".join(parts) or "standard"


def parse_variant(text: str) -> Variant:
    """``standard``, ``reversed``, ``rot+90``, ``rot-90``, ``rot:θ`` (θ in degrees), or ``reversed+rot…``."""
    text = text.strip()
    if text == "standard":
        return Variant()
    if text == "reversed":
        return Variant(reversed_=True)
    reversed_, rest = (True, text[len("reversed+") :]) if text.startswith("reversed+") else (False, text)
    if not rest.startswith("rot"):
        raise ValueError(f"variant {text!r}: expected standard, reversed, rot+90, rot-90, rot:θ or reversed+rot…")
    number = rest[4:] if rest.startswith("rot:") else rest[3:]
    try:
        angle = float(number)
    except ValueError:
        raise ValueError(f"variant {text!r}: cannot read the angle {number!r} (degrees)") from None
    if not np.isfinite(angle):
        raise ValueError(f"variant {text!r}: the angle must be finite")
    return Variant(reversed_=reversed_, angle_deg=angle)


@dataclass(frozen=True)
class StrokePlan:
    """One digit as a writer means to draw it: where the finger is and how hard it presses, over time."""

    t: np.ndarray
    """(n,) seconds from touch-down."""
    point: np.ndarray
    """(n, 2) finger position on the pad [m] (touchpad_surface x, y)."""
    press: np.ndarray
    """(n,) normal force the finger intends [N] (≥ 0; the force on the pad is −press along z)."""
    digit: int
    variant: Variant
    writer: str
    pauses: tuple[tuple[float, float], ...] = ()
    """(start, end) [s] of each stretch where the finger stands still, pressing."""
    drops: tuple[tuple[float, float], ...] = ()
    """(start, end) [s] of each pressure drop, its fall and recovery included."""

    @property
    def duration(self) -> float:
        """Touch-down to lift-off [s]."""
        return float(self.t[-1])

    def velocity(self) -> np.ndarray:
        """(n, 2) finger velocity along the pad [m/s]."""
        return np.gradient(self.point, self.t, axis=0)


def _smoothstep(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class Writer:
    """One person's way of drawing. ``Writer.random(name, rng)`` draws a plausible person."""

    name: str
    height_m: float = 0.06
    """Height of their digits [m] (people: about 40–90 mm)."""
    aspect: float = 1.0
    """Width scale against the protocol's shapes."""
    slant: float = 0.1
    """Shear x += slant · y (positive: leaning right)."""
    centre_m: tuple[float, float] = (0.0, 0.0)
    """Where on the pad they write [m]."""
    duration_s: float = 2.0
    """Typical time for one digit [s] (``Writer.random``: 0.8–4 s)."""
    speed_shape: float = 1.0
    """Exponent of the bell of their speed profile (higher: slower start and end)."""
    corner_slowing: float = 0.02
    """How much they slow in tight curves (metres of radius at which speed halves)."""
    press_n: float = 2.0
    """Typical normal force [N] (people: about 0.5–5 N)."""
    press_swing: float = 0.3
    """Relative swing of the force along a stroke."""
    tremor_m: float = 0.0004
    """Tremor amplitude [m]."""
    tremor_hz: float = 8.0
    """Tremor frequency [Hz]."""
    ramp_s: float = 0.04
    """Time the force takes to rise at touch-down and fall at lift-off [s]."""
    deviation: float = 0.04
    """Size of their personal, per-digit departures from the protocol's shapes (relative)."""
    style_family: str = "school"
    """The style family (``digits.STYLE_FAMILIES``) their knob values come from."""
    style_jitter: float = 0.03
    """Trial-to-trial standard deviation of each style knob (knob units, range [0, 1])."""
    wobble: float = 0.015
    """Trial-to-trial smooth displacement of the shape (box heights, about its RMS)."""
    pause_chance: float = 0.0
    """Chance that a trial has a mid-stroke pause."""
    drop_chance: float = 0.0
    """Chance that a trial has a mid-stroke pressure drop."""
    seed: int = 0
    """Seeds their personal deviations and knob values, so the same writer keeps them."""
    _deviations: dict = field(default_factory=dict, repr=False)
    _styles: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if self.style_family not in STYLE_FAMILIES:
            raise ValueError(f"unknown style family {self.style_family!r}; known: {', '.join(STYLE_FAMILIES)}")

    @staticmethod
    def random(name: str, rng: np.random.Generator, *, families: Sequence[str] | None = None) -> "Writer":
        """A plausible writer drawn from the ranges above, in a style family picked from ``families``.

        ``families`` defaults to the training families (all but ``digits.HELD_OUT_FAMILY``); name the
        held-out family here to draw its writers.
        """
        names = TRAINING_FAMILIES if families is None else tuple(families)
        if not names:
            raise ValueError("families must name at least one style family")
        unknown = [f for f in names if f not in STYLE_FAMILIES]
        if unknown:
            raise ValueError(f"unknown style families {unknown}; known: {', '.join(STYLE_FAMILIES)}")
        return Writer(
            name=name,
            style_family=names[int(rng.integers(len(names)))],
            height_m=float(rng.uniform(0.04, 0.09)),
            aspect=float(rng.uniform(0.8, 1.25)),
            slant=float(rng.uniform(-0.15, 0.3)),
            centre_m=(float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.01, 0.01))),
            duration_s=_typical_duration(rng),
            speed_shape=float(rng.uniform(0.5, 2.0)),
            corner_slowing=float(rng.uniform(0.005, 0.03)),
            press_n=float(rng.uniform(0.8, 4.0)),
            press_swing=float(rng.uniform(0.1, 0.45)),
            tremor_m=float(rng.uniform(0.0001, 0.0008)),
            tremor_hz=float(rng.uniform(6.0, 11.0)),
            ramp_s=float(rng.uniform(0.025, 0.07)),
            deviation=float(rng.uniform(0.02, 0.06)),
            style_jitter=float(rng.uniform(0.015, 0.05)),
            wobble=float(rng.uniform(0.005, 0.025)),
            pause_chance=float(rng.uniform(0.0, EVENT_CHANCE_MAX)),
            drop_chance=float(rng.uniform(0.0, EVENT_CHANCE_MAX)),
            seed=int(rng.integers(2**31)),
        )

    def style_for(self, digit: int) -> dict[str, float]:
        """This writer's own knob values for ``digit`` (drawn once from their family, then kept)."""
        if digit not in self._styles:
            rng = np.random.default_rng([self.seed, digit, 1])  # a stream apart from the deviations'
            self._styles[digit] = STYLE_FAMILIES[self.style_family].draw(digit, rng)
        return dict(self._styles[digit])

    def _personal_offsets(self, digit: int) -> np.ndarray:
        """A smooth displacement along the stroke, the same every time this writer draws ``digit``."""
        if digit not in self._deviations:
            rng = np.random.default_rng([self.seed, digit])
            s = np.linspace(0.0, 1.0, 400)[:, None]
            harmonics = np.arange(1, 4)[None, :]
            coefficients = rng.normal(0.0, self.deviation / harmonics, size=(2, 3))
            phases = rng.uniform(0, 2 * np.pi, size=(2, 3))
            self._deviations[digit] = np.stack(
                [(coefficients[i] * np.sin(np.pi * harmonics * s + phases[i])).sum(axis=1) for i in range(2)], axis=1
            )
        return self._deviations[digit]

    def plan(self, digit: int, variant: Variant, rng: np.random.Generator, *, rate_hz: float = 1000.0) -> StrokePlan:
        """How this writer draws ``digit`` this time, sampled at ``rate_hz``."""
        # Shape: their style with this trial's jitter, bent by their habits and this trial's wobble,
        # then scaled, slanted, placed.
        style = {
            knob: float(np.clip(value + rng.normal(0.0, self.style_jitter), 0.0, 1.0))
            for knob, value in self.style_for(digit).items()
        }
        unit = stroke_path(digit, style) + self._personal_offsets(digit)
        unit = unit + _smooth_field(unit, rng, self.wobble)
        height = self.height_m * rng.uniform(0.93, 1.07)
        shape = unit * np.array([self.aspect * rng.uniform(0.95, 1.05), 1.0]) * height
        shape[:, 0] += self.slant * shape[:, 1]
        shape = variant_path(shape, reversed_=variant.reversed_, angle_deg=variant.angle_deg)
        shape = self._place(shape, rng)

        # Timing: a bell-shaped speed profile, slower in tight curves.
        duration = self.duration_s * rng.uniform(0.9, 1.1)
        path = resample_by_arc_length(shape, 1000)
        step = np.linalg.norm(np.diff(path, axis=0), axis=1)
        # Curvature smoothed over ~3 % of the path: people slow down into a curve, not at one point.
        curvature = np.convolve(_curvature(path), np.ones(31) / 31, mode="same")
        s_mid = (np.arange(len(step)) + 0.5) / len(step)
        slowing = np.clip(1.0 / (1.0 + self.corner_slowing * curvature[1:]), 0.35, 1.0)
        speed = (0.25 + np.sin(np.pi * s_mid) ** self.speed_shape) * slowing
        time_per_step = step / speed
        t_path = np.r_[0.0, np.cumsum(time_per_step)]
        t_path *= duration / t_path[-1]

        # A pause: the writer's own clock along the path stops for a while (slowing in and out of it).
        pauses: tuple[tuple[float, float], ...] = ()
        total = duration
        if rng.random() < self.pause_chance:
            hold = float(rng.uniform(*PAUSE_S))
            # Slowing in costs half a ramp of path time: start the halt that much later, so the finger
            # stops at the chosen point of the path.
            stop = float(t_path[_pause_index(curvature, rng)]) + PAUSE_RAMP_S / 2
            pauses = ((stop, stop + hold),)
            total = duration + hold + PAUSE_RAMP_S
        t = np.arange(0.0, total, 1.0 / rate_hz)
        clock = _path_clock(t, pauses)
        point = np.stack([np.interp(clock, t_path, path[:, 0]), np.interp(clock, t_path, path[:, 1])], axis=1)
        # Tremor: a small wobble at the writer's frequency, with a random phase each time.
        phase = rng.uniform(0, 2 * np.pi, size=2)
        point += self.tremor_m * np.stack(
            [
                np.sin(2 * np.pi * self.tremor_hz * t + phase[0]),
                np.cos(2 * np.pi * self.tremor_hz * 1.13 * t + phase[1]),
            ],
            axis=1,
        )

        # Pressure: the writer's level, swinging along the stroke, rising and falling at the ends.
        level = self.press_n * rng.uniform(0.85, 1.15)
        swing = self.press_swing * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t / total + rng.uniform(0, 2 * np.pi))
        envelope = _smoothstep(t / self.ramp_s) * _smoothstep((total - t) / self.ramp_s)
        press = level * (1.0 + swing)
        drops: tuple[tuple[float, float], ...] = ()
        if rng.random() < self.drop_chance:
            length = float(rng.uniform(*DROP_S))
            floor = max(level * float(rng.uniform(*DROP_FRACTION)), min(DROP_FLOOR_N, 0.8 * level))
            # Well inside the stroke, clear of touch-down and lift-off.
            earliest = max(0.15 * total, self.ramp_s + length)
            latest = max(earliest, min(0.85 * total, total - self.ramp_s - length))
            start = float(rng.uniform(earliest, latest)) - length / 2
            drops = ((start, start + length),)
            # Flat-bottomed: a quarter of the length to fall, half at the floor, a quarter to recover.
            edge = length / 4
            weight = _smoothstep((t - start) / edge) * _smoothstep((start + length - t) / edge)
            press = press * (1.0 - weight) + floor * weight
        press = np.maximum(press * envelope, 0.0)
        return StrokePlan(
            t=t, point=point, press=press, digit=digit, variant=variant, writer=self.name, pauses=pauses, drops=drops
        )

    def _place(self, shape: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Centres the shape where this writer writes, shrunk if needed to stay on the plate."""
        shape = shape - (shape.max(axis=0) + shape.min(axis=0)) / 2.0
        reach = PAD_HALF_SIZE_M - EDGE_MARGIN_M
        half_extent = np.abs(shape).max(axis=0)
        centre = np.asarray(self.centre_m) + rng.normal(0.0, 0.003, size=2)
        room = reach - np.abs(centre)
        scale = min(1.0, float(np.min(room / np.maximum(half_extent, 1e-9))))
        return shape * scale + centre


def _typical_duration(rng: np.random.Generator) -> float:
    """A writer's typical time per digit [s]: log-normal, truncated to ``DURATION_RANGE_S`` by redrawing."""
    low, high = DURATION_RANGE_S
    while True:
        duration = float(np.exp(rng.normal(np.log(DURATION_MEDIAN_S), DURATION_LOG_SIGMA)))
        if low <= duration <= high:
            return duration


def _smooth_field(points: np.ndarray, rng: np.random.Generator, amplitude: float) -> np.ndarray:
    """A random smooth displacement (n, 2) of ``points`` (unit box), about ``amplitude`` RMS.

    A few plane waves of at most ~one cycle per box height: the shape bends as a whole, and points that
    coincide (an 8's crossing, a 0's closure) move together.
    """
    waves = 3
    angle = rng.uniform(0.0, 2 * np.pi, size=waves)
    frequency = rng.uniform(0.3, 0.9, size=waves)  # cycles per box height
    phase = rng.uniform(0.0, 2 * np.pi, size=waves)
    # sin² averages ½, so √(2 / waves) makes the sum's RMS about ``amplitude``.
    vectors = rng.normal(0.0, amplitude * np.sqrt(2.0 / waves) / np.sqrt(2.0), size=(waves, 2))
    wave_vectors = 2 * np.pi * frequency[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return np.sin(points @ wave_vectors.T + phase) @ vectors


def _pause_index(curvature: np.ndarray, rng: np.random.Generator) -> int:
    """Where along the path (an index of it) a writer pauses: mostly at corners and tight curves.

    Chosen in the middle 80 % of the path, with probability growing with the curvature.
    """
    n = len(curvature)
    inner = np.arange(int(0.1 * n), int(0.9 * n))
    weight = curvature[inner] + 0.2 * curvature[inner].mean() + 1e-12
    return int(rng.choice(inner, p=weight / weight.sum()))


def _path_clock(t: np.ndarray, pauses: tuple[tuple[float, float], ...]) -> np.ndarray:
    """The time along the planned path at each wall time ``t``: ``t`` itself, but stopped during each pause.

    The clock slows to a halt over ``PAUSE_RAMP_S`` before each pause and gets going over as long after
    it, so the finger decelerates and accelerates instead of stopping dead; each pause (start, end)
    costs end − start + ``PAUSE_RAMP_S`` of path time.
    """
    if not pauses:
        return t
    rate = np.ones_like(t)
    for start, end in pauses:
        rate -= _smoothstep((t - start + PAUSE_RAMP_S) / PAUSE_RAMP_S) * _smoothstep(
            (end + PAUSE_RAMP_S - t) / PAUSE_RAMP_S
        )
    return np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))]


def _curvature(path: np.ndarray) -> np.ndarray:
    """Curvature [1/m] at each point of an evenly spaced path."""
    d1 = np.gradient(path, axis=0)
    d2 = np.gradient(d1, axis=0)
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    return cross / np.maximum(np.linalg.norm(d1, axis=1) ** 3, 1e-18)
