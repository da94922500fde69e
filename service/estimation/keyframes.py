"""Drake's dynamics at keyframes: M(q) and τ_g(q) reused while the arm holds still.

People write on the pad while the arm holds still, so the joint positions wander only by the
encoders' noise and a compliant arm's small give under the finger. Over such a spell M(q) and
τ_g(q) hardly change, yet evaluating them costs most of an observer's time per sample. A
``Keyframe`` remembers where they were last evaluated; while q stays within a bound of that place
(``MomentumObserverConfig.keyframe_rad``) and the arm is still, the observers reuse them, and once
q strays further, or the arm moves, they evaluate exactly again. Velocity terms (C(q, v) v) are left
out while reusing, which is why the arm must be still as well as near: q alone does not bound v (two
samples a jittered clock puts 0.1 ms apart on a swing at 1 rad/s are 1e-4 rad apart, and C v there
is ~1 N·m). Still means |v| ≤ ``motion_velocity_rad_s`` for the momentum observer (C v ≤ 1.3 mN·m
there on the iiwa), the filtered joint speeds within it for the split estimator.
"""

import numpy as np

__all__ = ["Keyframe"]


class Keyframe:
    """The joint positions where Drake last evaluated the arm's dynamics, and what it found there.

    The observer keeps its plant context at the keyframe (it sets positions only when it moves the
    keyframe), so the mass matrix, needed only once a sample reuses the keyframe, is evaluated
    lazily there (``mass_matrix``): a moving arm, whose every sample is a keyframe, never pays it.
    """

    __slots__ = ("_off", "_speed2", "_tolerance2", "gravity", "mass", "q", "reused", "samples")

    def __init__(self, bound_rad: float, speed_rad_s: float = float("inf")) -> None:
        """``bound_rad``: how far q may be from the keyframe [rad] (0: never reused); ``speed_rad_s``:
        how fast the arm may move while reusing [rad/s] (|v|, for callers that pass v to ``near``)."""
        # Squared Euclidean norms: no square root per sample.
        self._tolerance2 = bound_rad * bound_rad
        self._speed2 = speed_rad_s * speed_rad_s
        self._off = not bound_rad > 0
        self.samples = 0
        """Samples asked about since the observer was made (``near`` calls)."""
        self.reused = 0
        """Of these, the ones that reused the keyframe (no Drake call for the dynamics)."""
        self.clear()

    def clear(self) -> None:
        """Forgets the keyframe: the next sample is evaluated exactly (and becomes the keyframe)."""
        self.q: np.ndarray | None = None
        """(7,) positions of the keyframe [rad] (None: none yet)."""
        self.gravity: np.ndarray | None = None
        """(7,) τ_g(q_key) [N·m], once evaluated."""
        self.mass: np.ndarray | None = None
        """(7, 7) M(q_key) [kg m²], once evaluated (see ``mass_matrix``)."""

    def near(self, q: np.ndarray, v: np.ndarray | None = None, still: bool = True) -> bool:
        """Whether the dynamics of the keyframe may be reused at ``q``: the arm is ``still`` (the
        caller's word), |v| within the speed bound (if v is given) and ``q`` within the bound of the
        keyframe. The cheap tests first: a moving arm's samples cost little here."""
        self.samples += 1
        key = self.q
        if key is None or not still or self._off or (v is not None and v @ v > self._speed2):
            return False
        moved = q - key
        if moved @ moved <= self._tolerance2:
            self.reused += 1
            return True
        return False

    def near_prefix(self, q: np.ndarray, v: np.ndarray | None = None) -> int:
        """How many leading rows of the (n, 7) ``q`` and ``v`` ``near`` would take as near, row after
        row, without counting them (``count_near`` does). The norms are summed for all rows at once,
        which may round differently from ``near``'s dot products in the last bit, so a row within 1e-9
        of a bound is decided by ``near``'s own arithmetic."""
        key = self.q
        if key is None or self._off:
            return 0
        band_low, band_high = 1.0 - 1e-9, 1.0 + 1e-9
        # The speed as near() tests it (it fails above the bound: a NaN passes), then the distance
        # (it passes within the bound: a NaN fails).
        ok = np.ones(len(q), dtype=bool)
        if v is not None:
            speed2 = np.einsum("ij,ij->i", v, v)
            ok = ~(speed2 > self._speed2 * band_low)
            for i in np.flatnonzero(~ok & ~(speed2 > self._speed2 * band_high)).tolist():
                ok[i] = not v[i] @ v[i] > self._speed2
        moved = q - key
        distance2 = np.einsum("ij,ij->i", moved, moved)
        close = distance2 <= self._tolerance2 * band_low
        for i in np.flatnonzero(~close & (distance2 <= self._tolerance2 * band_high)).tolist():
            close[i] = moved[i] @ moved[i] <= self._tolerance2
        ok &= close
        return len(ok) if ok.all() else int(np.argmin(ok))

    def count_near(self, asked: int, near: int) -> None:
        """Counts ``asked`` ``near`` calls, ``near`` of which reused the keyframe (``near_prefix``)."""
        self.samples += asked
        self.reused += near

    def move_to(self, q: np.ndarray, gravity: np.ndarray | None = None, mass: np.ndarray | None = None) -> None:
        """Makes ``q`` the keyframe (copied: callers' block views may be reused), with what is known there."""
        self.q = np.array(q, dtype=float)
        self.gravity = gravity
        self.mass = mass

    def mass_matrix(self, plant, context) -> np.ndarray:
        """M(q_key), evaluated on first use; ``context`` must hold the keyframe's positions."""
        if self.mass is None:
            self.mass = plant.CalcMassMatrix(context)
        return self.mass

    @property
    def reuse_fraction(self) -> float:
        """The fraction of samples that reused the keyframe (0 before any)."""
        return self.reused / self.samples if self.samples else 0.0
