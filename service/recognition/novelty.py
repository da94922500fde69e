"""Is a touch a digit at all? A score that reads the input, not only the softmax.

The softmax is confident on almost anything (a constant segment reads "3" at 0.97), so a digit model can
carry a ``NoveltyScorer`` with two checks, each against a threshold chosen on real digits:

- **feature distance**: the network's pooled feature vector, as a direction (unit length), against a
  bank of training digits' vectors: 1 − the mean cosine similarity of its ``k`` nearest, averaged over
  the model's inference rotations. Digits lie near digits; noise, constants, taps and shuffled series
  land where no digit was trained. (Chosen by measurement over a Mahalanobis distance to the class
  means with a shared covariance, an energy score and the softmax: see tools/make_default_model.py.)
- **roughness**: a physical plausibility check on the wrench. A finger's stroke is smooth over a few
  hundredths of a touch; the share of each wrench channel that a short moving average does not explain
  (median over the channels) stays well below 1 for a drawn digit and near 1 for noise, a held press
  with only the sensor's noise on it, or samples out of order.

``score`` is the larger of the two ratios check / threshold: above 1, the touch is no digit. A check whose
threshold is infinite is off: the shipped model uses roughness alone (the feature distance turned away
one in eight digits of a writing style the network never saw; see its REPORT.md). Saved as
``novelty.pt`` (tensors only, read with ``weights_only=True``) beside a model's ``weights.pt``.
"""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from digitact.service.atomic_files import write_atomically

__all__ = ["NOVELTY_FILE", "NoveltyScorer", "roughness"]

NOVELTY_FILE = "novelty.pt"
SMOOTHING_BINS = 9
"""The moving average of ``roughness``, in samples of the resampled series (9 of 100)."""


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """``x`` (n, T, c) averaged over ``window`` samples along T, its ends padded with the end values."""
    half = window // 2
    padded = np.concatenate([np.repeat(x[:, :1], half, axis=1), x, np.repeat(x[:, -1:], half, axis=1)], axis=1)
    sums = np.cumsum(padded, axis=1, dtype=np.float64)
    sums = np.concatenate([np.zeros_like(sums[:, :1]), sums], axis=1)
    return (sums[:, window:] - sums[:, :-window]) / window


def roughness(wrench: np.ndarray, window: int = SMOOTHING_BINS) -> np.ndarray:
    """(n,): for series ``wrench`` (n, T, 6), the median over the channels of the share of each channel's
    spread that its ``window``-sample moving average leaves (0: smooth, about 1: noise)."""
    W = np.asarray(wrench, np.float64)
    left = (W - moving_average(W, window)).std(axis=1)
    spread = W.std(axis=1)
    # A channel that does not move at all (a constant series, never a real sensor's) is no stroke: 1.
    share = np.where(spread > 1e-9, left / np.maximum(spread, 1e-12), 1.0)
    return np.median(share, axis=1)


def _unit(features: np.ndarray) -> np.ndarray:
    return features / np.maximum(np.linalg.norm(features, axis=-1, keepdims=True), 1e-12)


@dataclass
class NoveltyScorer:
    """The two checks of the module docstring and their thresholds."""

    bank: np.ndarray
    """(m, d) unit feature vectors of training digits."""
    k: int = 5
    feature_threshold: float = float("inf")
    roughness_threshold: float = float("inf")

    @staticmethod
    def fit(features: np.ndarray, *, bank_size: int = 1000, k: int = 5, seed: int = 0) -> "NoveltyScorer":
        """A scorer whose bank is ``bank_size`` of the training digits' feature vectors ``features`` (n, d),
        drawn at random; its thresholds stay infinite (nothing rejected) until ``calibrate``."""
        features = np.asarray(features, np.float32)
        if features.ndim != 2 or len(features) < k:
            raise ValueError(f"need (n, d) features with n ≥ k = {k}, got {features.shape}")
        rng = np.random.default_rng(seed)
        pick = rng.choice(len(features), size=min(bank_size, len(features)), replace=False)
        return NoveltyScorer(bank=_unit(features[np.sort(pick)]).astype(np.float32), k=k)

    def feature_distance(self, features: np.ndarray) -> np.ndarray:
        """(n,): 1 − the mean cosine similarity to the ``k`` nearest bank vectors, averaged over the
        rotations, for ``features`` (K rotations, n, d)."""
        similarity = _unit(np.asarray(features, np.float32)) @ self.bank.T  # (K, n, m)
        nearest = np.partition(similarity, similarity.shape[-1] - self.k, axis=-1)[..., -self.k :]
        return 1.0 - nearest.mean(axis=-1).mean(axis=0)

    @property
    def uses_features(self) -> bool:
        """Whether the feature-distance check is on (its threshold finite): the network's pooled features
        are then needed."""
        return bool(np.isfinite(self.feature_threshold))

    def checks(self, features: np.ndarray | None, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(feature distance (n,), roughness (n,)) for ``features`` (K, n, d) and the series' ``wrench``
        (n, T, 6); the distance is 0 when ``features`` is None (the check off)."""
        rough = roughness(wrench)
        distance = np.zeros_like(rough) if features is None else self.feature_distance(features)
        return distance, rough

    def score(self, features: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """(n,): the larger of distance / its threshold and roughness / its threshold: above 1, no digit."""
        distance, rough = self.checks(features if self.uses_features else None, wrench)
        return np.maximum(distance / self.feature_threshold, rough / self.roughness_threshold)

    def calibrate(
        self,
        features: np.ndarray | None,
        wrench: np.ndarray,
        *,
        rejected: float = 0.01,
        roughness_quantile: float = 0.999,
    ) -> None:
        """Sets the thresholds on real digits only (``features`` (K, n, d), ``wrench`` (n, T, 6)): the
        roughness threshold at its ``roughness_quantile`` there (the check catches gross garbage and takes
        little of the budget), then the distance threshold so that the two together turn away a share
        ``rejected`` of these digits. With ``features`` None the distance check is off and roughness
        takes the whole share."""
        if features is None:
            self.roughness_threshold = float(np.quantile(roughness(wrench), 1.0 - rejected))
            self.feature_threshold = float("inf")
            return
        distance, rough = self.checks(features, wrench)
        self.roughness_threshold = float(np.quantile(rough, roughness_quantile))
        smooth = rough <= self.roughness_threshold
        # Of the budget, what the roughness check has not used goes to the distance, on the digits it passes.
        left = max(rejected * len(distance) - (~smooth).sum(), 0.0) / max(smooth.sum(), 1)
        self.feature_threshold = float(np.quantile(distance[smooth], 1.0 - left))

    # --- files -------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the scorer as tensors (atomically)."""
        path = Path(path)
        state = {
            "bank": torch.from_numpy(np.ascontiguousarray(self.bank, np.float32)),
            "k": torch.tensor(self.k),
            "feature_threshold": torch.tensor(self.feature_threshold, dtype=torch.float64),
            "roughness_threshold": torch.tensor(self.roughness_threshold, dtype=torch.float64),
        }
        write_atomically(path, lambda handle: torch.save(state, handle))
        return path

    @staticmethod
    def load(path: str | os.PathLike) -> "NoveltyScorer":
        """Reads a scorer written by ``save``; ValueError names the file and what is wrong with it."""
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
            bank = state["bank"].numpy().astype(np.float32)
            scorer = NoveltyScorer(
                bank=bank,
                k=int(state["k"]),
                feature_threshold=float(state["feature_threshold"]),
                roughness_threshold=float(state["roughness_threshold"]),
            )
        except Exception as error:  # torch raises several kinds on a corrupt file
            raise ValueError(f"{path}: not a readable novelty scorer ({error})") from error
        if bank.ndim != 2 or not 1 <= scorer.k <= len(bank):
            raise ValueError(f"{path}: a bank of shape {tuple(bank.shape)} for k = {scorer.k}")
        return scorer
