"""Tell a published augmented file's recorded digits from the copies made of them.

The pHRI-DIGI-TACT files ``…_MultipleUsers_Reversed`` and ``…_MultipleUsers_Rotated``
hold the 1500 recorded series of ``…_MultipleUsers`` plus copies made from them by
the paper's Eq. (1) (reversal) or Eq. (2) (±90°). A copy is an exact function of
its original, so the pairs can be found by applying the equations to every series
and looking for a series that equals the result:

- rotated: a series whose +90° and −90° rotations are both in the file is a
  recording; the two matches are its ``rot+90`` and ``rot-90`` copies;
- reversed: a reversal is its own inverse, so a pair cannot say which of the two
  was recorded: the earlier in the file is taken as the recording (the files list
  the originals first), the later as its ``reversed`` copy.

Series that match nothing keep the file's variant. Matching is on the wrench
channels only, after resampling to 100 samples (a reversal and a rotation commute
with the resampling), within a relative tolerance well above float32 rounding.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from digitact.service.recognition.augmentation import reverse_paper, reverse_physical, rotate_paper

__all__ = ["MATCH_TOLERANCE", "AugmentedCopies", "find_augmented_copies"]

MATCH_TOLERANCE = 1e-3
"""Largest ‖copy − transform(original)‖ / ‖original‖ taken as a match (float32 rounding is ~1e-7;
two different recordings differ by tens of percent)."""
_DESCRIPTOR_SIZE = 16


@dataclass(frozen=True)
class AugmentedCopies:
    """Per-series variant and angle found in a file, and a one-line account of how."""

    variant: np.ndarray
    """(n,) ``standard``, ``reversed``, ``rot+90``, ``rot-90``, or the file's variant where nothing matched."""
    angle_deg: np.ndarray
    """(n,) 0 for standard and reversed, ±90 for the rotated copies, NaN where nothing matched in a rotated file."""
    summary: str


def find_augmented_copies(W: np.ndarray, file_variant: str) -> AugmentedCopies:
    """Finds originals and their copies in wrench series ``W`` (n, T, 6) of a ``reversed`` or ``rotated`` file."""
    if file_variant not in ("reversed", "rotated"):
        raise ValueError(f"file_variant must be 'reversed' or 'rotated', got {file_variant!r}")
    W = np.asarray(W, np.float64)
    if W.ndim != 3 or W.shape[2] != 6:
        raise ValueError(f"W must be (n, T, 6) wrench series, got shape {W.shape}")
    n = len(W)
    variant = np.full(n, file_variant, dtype=object)
    angle = np.full(n, np.nan if file_variant == "rotated" else 0.0)
    matcher = _Matcher(W)
    if file_variant == "rotated":
        plus, minus = matcher.find(rotate_paper(W, 90.0)), matcher.find(rotate_paper(W, -90.0))
        originals = np.flatnonzero((plus >= 0) & (minus >= 0))
        variant[originals], angle[originals] = "standard", 0.0
        variant[plus[originals]], angle[plus[originals]] = "rot+90", 90.0
        variant[minus[originals]], angle[minus[originals]] = "rot-90", -90.0
        how = "the paper's Eq. (2) at +90° and −90°"
    else:
        # Eq. (1) as printed, or with Mx kept (physics): whichever pairs more series.
        found = {name: matcher.find(reverse(W)) for name, reverse in _REVERSALS.items()}
        name = max(found, key=lambda key: int((found[key] >= 0).sum()))
        partner = found[name]
        originals = np.flatnonzero((partner > np.arange(n)) & (partner[np.maximum(partner, 0)] == np.arange(n)))
        variant[originals], angle[originals] = "standard", 0.0
        variant[partner[originals]], angle[partner[originals]] = "reversed", 0.0
        how = f"{name} (the earlier of each pair in the file taken as the recording)"
    unmatched = int((variant == file_variant).sum())
    summary = (
        f"{len(originals)} recorded series and their copies by {how}; "
        f"{unmatched} series matched nothing and stay '{file_variant}'"
    )
    return AugmentedCopies(variant=variant.astype(str), angle_deg=angle, summary=summary)


_REVERSALS = {"the paper's Eq. (1)": reverse_paper, "a reversal keeping Mx": reverse_physical}


class _Matcher:
    """Finds, for transformed series, the series of the file equal to each (−1 where none is)."""

    def __init__(self, W: np.ndarray) -> None:
        self._flat = W.reshape(len(W), -1)
        self._norm = np.linalg.norm(self._flat, axis=1)
        # A fixed random projection: equal series have equal descriptors, and near neighbours are checked in full.
        self._projection = np.random.default_rng(0).normal(size=(self._flat.shape[1], _DESCRIPTOR_SIZE))
        self._tree = cKDTree(self._flat @ self._projection)

    def find(self, transformed: np.ndarray) -> np.ndarray:
        flat = transformed.reshape(len(transformed), -1)
        neighbours = min(3, len(self._flat))
        _, candidates = self._tree.query(flat @ self._projection, k=neighbours)
        candidates = candidates.reshape(len(flat), neighbours)
        match = np.full(len(flat), -1)
        for i, row in enumerate(candidates):
            for j in row:
                scale = max(self._norm[j], 1e-12)
                if j != i and np.linalg.norm(flat[i] - self._flat[j]) <= MATCH_TOLERANCE * scale:
                    match[i] = j
                    break
        return match
