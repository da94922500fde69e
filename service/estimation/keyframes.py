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

from digitact.service.compiled import compiled, warms_up

__all__ = ["Keyframe", "clearly_near_rows"]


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
        row, without counting them (``count_near`` does). The rows clearly near (``clearly_near_rows``,
        compiled: sums that may round differently from ``near``'s dot products in the last bit, held to
        bounds 1e-9 inside ``near``'s) are taken at once; the first row that is not is decided by
        ``near``'s own arithmetic, and the scan goes on past it if it is near after all."""
        key = self.q
        if key is None or self._off:
            return 0
        n, start = len(q), 0
        speed_bound, distance_bound = self._speed2 * (1.0 - 1e-9), self._tolerance2 * (1.0 - 1e-9)
        has_v = v is not None
        while True:
            rows = q[start:]
            start += clearly_near_rows(rows, key, v[start:] if has_v else rows, has_v, speed_bound, distance_bound)
            if start == n:
                return n
            # Near the bound (or beyond it, or not a number): near's own arithmetic decides.
            moved = q[start] - key
            if (has_v and v[start] @ v[start] > self._speed2) or not moved @ moved <= self._tolerance2:
                return start
            start += 1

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


def _clearly_near_rows_numpy(
    q: np.ndarray, key: np.ndarray, v: np.ndarray, has_v: bool, speed_bound: float, distance_bound: float
) -> int:
    """``clearly_near_rows`` in numpy (the compiled loops off)."""
    ok = ~(np.einsum("ij,ij->i", v, v) > speed_bound) if has_v else np.ones(len(q), dtype=bool)
    moved = q - key
    ok &= np.einsum("ij,ij->i", moved, moved) <= distance_bound
    return len(ok) if ok.all() else int(np.argmin(ok))


@compiled(
    "int64(float64[:, :], float64[:], float64[:, :], boolean, float64, float64)", fallback=_clearly_near_rows_numpy
)
def clearly_near_rows(
    q: np.ndarray, key: np.ndarray, v: np.ndarray, has_v: bool, speed_bound: float, distance_bound: float
) -> int:
    """How many leading rows of ``q`` (n, 7) lie within ``distance_bound`` (squared norm) of ``key`` with,
    if ``has_v``, the row of ``v`` within ``speed_bound`` (squared norm; a NaN speed passes it, a NaN
    distance fails): the rows ``Keyframe.near_prefix`` takes without a second look."""
    for i in range(q.shape[0]):
        if has_v:
            speed2 = 0.0
            for j in range(v.shape[1]):
                speed2 += v[i, j] * v[i, j]
            if speed2 > speed_bound:
                return i
        distance2 = 0.0
        for j in range(q.shape[1]):
            moved = q[i, j] - key[j]
            distance2 += moved * moved
        if not distance2 <= distance_bound:
            return i
    return q.shape[0]


@warms_up
def _warm_up_clearly_near_rows() -> None:
    clearly_near_rows(np.zeros((1, 7)), np.zeros(7), np.zeros((1, 7)), True, 1.0, 1.0)
