"""Simulated writers: how one person draws a digit on the pad, in space, time and pressure.

A ``Writer`` holds one person's habits (size, aspect, slant, where on the
pad, speed and speed profile, pressure level and its swing, tremor, and their
own small deviations from the protocol, fixed per digit). ``Writer.plan``
turns a digit (and its variant) into a ``StrokePlan``: the finger's path on
the pad and the normal force over time, with trial-to-trial variation.

Coordinates are ``touchpad_surface``'s: metres, x to the writer's right, y up.
"""

from dataclasses import dataclass, field

import numpy as np

from digitact.clients.simulation.digits import resample_by_arc_length, stroke_path, variant_path

__all__ = ["StrokePlan", "Variant", "Writer", "parse_variant"]

PAD_HALF_SIZE_M = 0.06
# Keep the fingertip this far inside the plate's edge [m].
EDGE_MARGIN_M = 0.008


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
    """Typical time for one digit [s]."""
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
    seed: int = 0
    """Seeds their personal deviations, so the same writer keeps them."""
    _deviations: dict = field(default_factory=dict, repr=False)

    @staticmethod
    def random(name: str, rng: np.random.Generator) -> "Writer":
        """A plausible writer drawn from the ranges above."""
        return Writer(
            name=name,
            height_m=float(rng.uniform(0.04, 0.09)),
            aspect=float(rng.uniform(0.8, 1.25)),
            slant=float(rng.uniform(-0.15, 0.3)),
            centre_m=(float(rng.uniform(-0.01, 0.01)), float(rng.uniform(-0.01, 0.01))),
            duration_s=float(rng.uniform(1.6, 2.5)),
            speed_shape=float(rng.uniform(0.5, 2.0)),
            corner_slowing=float(rng.uniform(0.005, 0.03)),
            press_n=float(rng.uniform(0.8, 4.0)),
            press_swing=float(rng.uniform(0.1, 0.45)),
            tremor_m=float(rng.uniform(0.0001, 0.0008)),
            tremor_hz=float(rng.uniform(6.0, 11.0)),
            ramp_s=float(rng.uniform(0.025, 0.07)),
            deviation=float(rng.uniform(0.02, 0.06)),
            seed=int(rng.integers(2**31)),
        )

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
        # Shape: the protocol, bent by this writer's habits, then scaled, slanted, placed.
        unit = stroke_path(digit) + self._personal_offsets(digit) + rng.normal(0.0, 0.01, size=2)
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
        t = np.arange(0.0, duration, 1.0 / rate_hz)
        point = np.stack([np.interp(t, t_path, path[:, 0]), np.interp(t, t_path, path[:, 1])], axis=1)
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
        swing = self.press_swing * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t / duration + rng.uniform(0, 2 * np.pi))
        envelope = _smoothstep(t / self.ramp_s) * _smoothstep((duration - t) / self.ramp_s)
        press = np.maximum(level * (1.0 + swing) * envelope, 0.0)
        return StrokePlan(t=t, point=point, press=press, digit=digit, variant=variant, writer=self.name)

    def _place(self, shape: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Centres the shape where this writer writes, shrunk if needed to stay on the plate."""
        shape = shape - (shape.max(axis=0) + shape.min(axis=0)) / 2.0
        reach = PAD_HALF_SIZE_M - EDGE_MARGIN_M
        half_extent = np.abs(shape).max(axis=0)
        centre = np.asarray(self.centre_m) + rng.normal(0.0, 0.003, size=2)
        room = reach - np.abs(centre)
        scale = min(1.0, float(np.min(room / np.maximum(half_extent, 1e-9))))
        return shape * scale + centre


def _curvature(path: np.ndarray) -> np.ndarray:
    """Curvature [1/m] at each point of an evenly spaced path."""
    d1 = np.gradient(path, axis=0)
    d2 = np.gradient(d1, axis=0)
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    return cross / np.maximum(np.linalg.norm(d1, axis=1) ** 3, 1e-18)
