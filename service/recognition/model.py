"""A trained digit model: network + input normalization + classes + reject rules, saved as a folder.

Training is not here: ``digitact.learning.training.fit_model`` makes a DigitModel (the service never imports
the learning package). The folder holds ``weights.pt`` (tensors only, loaded with ``weights_only=True``:
no code runs on load) and ``model.json`` (configuration, channels,
normalization, classes, training summary and scores), and optionally ``novelty.pt``
(a ``NoveltyScorer``, tensors only too: without it only unsure digits are rejected). All are
written atomically; a missing, corrupt or mismatched file is a ModelFileError naming it.
"""

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.augmentation import rotations_physical
from digitact.service.recognition.classifiers import ClassifierConfig, build_network, scale_cases, select_channels
from digitact.service.recognition.novelty import NOVELTY_FILE, NoveltyScorer
from digitact.service.recognition.online import CHANNEL_NAMES

__all__ = [
    "FORMAT_VERSION",
    "WRENCH_NAMES",
    "DigitModel",
    "ModelFileError",
    "Prediction",
    "check_inference_rotations",
    "model_inputs",
    "wrench_view",
]

FORMAT_VERSION = 1
WRENCH_NAMES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
UNSURE = "unsure"
NOT_A_DIGIT = "not a digit"


class ModelFileError(ValueError):
    """A model folder that cannot be used; the message names the file and the problem."""


MAX_INFERENCE_ROTATIONS = 36


def check_inference_rotations(value: object, channels: str = "wrench") -> int:
    """``value`` as a count of inference rotations for a model on ``channels``; ValueError naming the
    field if it is not one."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_INFERENCE_ROTATIONS:
        raise ValueError(f"inference_rotations must be an integer in 1..{MAX_INFERENCE_ROTATIONS}, got {value!r}")
    if value > 1 and channels == "wrench+tau":
        # Rotating a digit changes its wrench; the joint torques that would follow depend on the pose.
        raise ValueError("inference_rotations > 1 needs a 'wrench' or 'touch' model, not 'wrench+tau'")
    return value


def wrench_view(channels: tuple[str, ...]) -> list[int]:
    """The indices of the wrench channels Fx..Mz in ``channels``; ValueError if one is missing."""
    try:
        return [channels.index(name) for name in WRENCH_NAMES]
    except ValueError:
        raise ValueError(f"augmentation needs the wrench channels Fx..Mz; the data has {channels}") from None


@dataclass(frozen=True)
class Prediction:
    """What a model reads in n series."""

    digits: np.ndarray
    """(n,) the most likely digit."""
    confidence: np.ndarray
    """(n,) its probability."""
    probabilities: np.ndarray
    """(n, classes): the digits' probabilities, given that the touch is a digit (they sum to 1)."""
    no_digit: np.ndarray
    """(n,) the network's probability that the touch is no digit; NaN for a network without that class."""
    novelty: np.ndarray
    """(n,) the NoveltyScorer's score (above 1: no digit); NaN without a scorer."""
    unsure: np.ndarray
    """(n,) bool: confidence below the reject threshold."""
    not_a_digit: np.ndarray
    """(n,) bool: the network's "no digit" probability above the model's ``no_digit_threshold``, or the
    novelty score above 1."""

    @property
    def rejected(self) -> np.ndarray:
        """(n,) bool: unsure or no digit ("please draw it again")."""
        return self.unsure | self.not_a_digit

    def reject_reason(self, index: int) -> str | None:
        """Why series ``index`` is rejected (``"not a digit"`` before ``"unsure"``), None if it is not."""
        if self.not_a_digit[index]:
            return NOT_A_DIGIT
        return UNSURE if self.unsure[index] else None


class DigitModel:
    """A classifier ready to use: ``predict_proba`` takes resampled series with the dataset's channels."""

    def __init__(
        self,
        config: ClassifierConfig,
        network: nn.Module,
        mean: np.ndarray,
        std: np.ndarray,
        *,
        reject_threshold: float = 0.6,
        no_digit_threshold: float = 0.5,
        inference_rotations: int = 1,
        summary: dict | None = None,
        novelty: NoveltyScorer | None = None,
    ) -> None:
        if not 0.0 < no_digit_threshold <= 1.0:
            raise ValueError(f"no_digit_threshold must be within (0, 1], got {no_digit_threshold!r}")
        self.config = config
        self.network = network.eval()
        self.mean_ = np.asarray(mean, np.float32)
        self.std_ = np.asarray(std, np.float32)
        self.reject_threshold = reject_threshold
        self.no_digit_threshold = no_digit_threshold
        """Above this "no digit" probability (networks with that class) a touch is rejected as no digit."""
        self.inference_rotations = inference_rotations
        self.summary = summary or {}
        self.novelty = novelty
        """Rejects touches that are no digit; None: only the softmax threshold rejects."""

    @property
    def inference_rotations(self) -> int:
        """Rotations each series is classified at, probabilities averaged (learning's TrainingConfig field)."""
        return self._inference_rotations

    @inference_rotations.setter
    def inference_rotations(self, value: int) -> None:
        self._inference_rotations = check_inference_rotations(value, self.config.channels)

    # --- use ---------------------------------------------------------------------------------

    @property
    def source_channels(self) -> tuple[str, ...]:
        """The stream channels it reads, by name, in this order (its inputs are derived from them)."""
        return CHANNEL_NAMES if self.config.channels == "wrench+tau" else WRENCH_NAMES

    def predict_proba(self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES) -> np.ndarray:
        """(n, 10) digit probabilities for series ``X`` (n, T, c) whose channels are ``source_channels``
        (given a digit: a network's "no digit" share is taken out and the rest scaled to sum to 1).

        With ``inference_rotations`` K > 1 the mean over the series rotated by 0, 360/K, … degrees
        (our physical rotation), run as one batch of K·n."""
        outputs = self._forward(np.asarray(X, np.float32), tuple(source_channels), features=False)[0]
        return self._split_no_digit(outputs)[0]

    def _split_no_digit(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(digit probabilities (n, classes) summing to 1, "no digit" probability (n,) or NaN) from the
        network's averaged outputs ``p`` (n, outputs)."""
        if not self.config.no_digit_class:
            return p, np.full(len(p), np.nan)
        digits = p[:, : self.config.classes]
        return digits / np.maximum(digits.sum(axis=1, keepdims=True), 1e-12), p[:, self.config.classes]

    def pooled_features(
        self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES, *, rotations: bool = True
    ) -> np.ndarray:
        """(K, n, d): the network's pooled feature vectors (what its head reads) for series ``X`` at each
        of the K inference rotations (K = 1 with ``rotations=False``: as given)."""
        return self._forward(np.asarray(X, np.float32), tuple(source_channels), features=True, rotate=rotations)[1]

    def _forward(
        self, X: np.ndarray, source: tuple[str, ...], *, features: bool, rotate: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(the network's output probabilities (n, outputs) averaged over the rotations, pooled features
        (K, n, d) or None)."""
        rotations = self.inference_rotations if rotate else 1
        n = len(X)
        if rotations > 1:
            W = X[..., wrench_view(source)]
            turned = rotations_physical(W, 360.0 / rotations * np.arange(rotations))  # (K, n, T, 6)
            X, source = turned.reshape(rotations * n, *W.shape[1:]).astype(np.float32), WRENCH_NAMES
        inputs = model_inputs(X, self.config, source)
        tensor = torch.from_numpy(((inputs - self.mean_) / self.std_).astype(np.float32))
        pooled = None
        with torch.inference_mode():
            if features:
                pooled = self.network.pooled(tensor)
                logits = self.network.head(pooled)
            else:
                logits = self.network(tensor)
            p = torch.softmax(logits, dim=1).numpy()
        if pooled is not None:
            pooled = pooled.numpy().reshape(rotations, n, -1)
        return p.reshape(rotations, n, -1).mean(axis=0), pooled

    def classify(self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES) -> Prediction:
        """The digits in series ``X`` (n, T, c) whose channels are ``source_channels``, with why any is
        rejected: unsure (confidence below ``reject_threshold``) or no digit (the network's "no digit"
        probability above ``no_digit_threshold``, or ``novelty``'s score above 1)."""
        X = np.asarray(X, np.float32)
        source = tuple(source_channels)
        outputs, features = self._forward(X, source, features=self.novelty is not None and self.novelty.uses_features)
        p, no_digit = self._split_no_digit(outputs)
        confidence = p.max(axis=1)
        if self.novelty is None:
            novelty = np.full(len(X), np.nan)
        else:
            novelty = self.novelty.score(features, X[..., wrench_view(source)])
        return Prediction(
            digits=p.argmax(axis=1),
            confidence=confidence,
            probabilities=p,
            no_digit=no_digit,
            novelty=novelty,
            unsure=confidence < self.reject_threshold,
            not_a_digit=(no_digit > self.no_digit_threshold) | (novelty > 1.0),  # NaN compares False
        )

    def predict(self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES):
        """(digits (n,), confidence (n,), rejected (n,) bool, probabilities (n, 10)); ``classify`` says why."""
        prediction = self.classify(X, source_channels)
        return prediction.digits, prediction.confidence, prediction.rejected, prediction.probabilities

    # --- files -------------------------------------------------------------------------------

    def save(self, folder: str | os.PathLike, *, extra: dict | None = None) -> Path:
        """Writes ``weights.pt`` and ``model.json`` into ``folder`` (each atomically), and ``novelty.pt``
        if the model has a novelty scorer."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        state = {key: value.detach().cpu() for key, value in self.network.state_dict().items()}
        state["input_mean"] = torch.from_numpy(self.mean_)
        state["input_std"] = torch.from_numpy(self.std_)
        write_atomically(folder / "weights.pt", lambda handle: torch.save(state, handle))
        document = {
            "format_version": FORMAT_VERSION,
            "classifier": asdict(self.config),
            "input_channels": list(_input_names(self.config.channels)),
            "classes": list(range(self.config.classes)),
            "reject_threshold": self.reject_threshold,
            "no_digit_threshold": self.no_digit_threshold,
            "inference_rotations": self.inference_rotations,
            "input_mean": self.mean_.tolist(),
            "input_std": self.std_.tolist(),
            "summary": self.summary,
            **(extra or {}),
        }
        text = json.dumps(document, indent=2, default=float)
        write_atomically(folder / "model.json", lambda handle: handle.write(text.encode()))
        if self.novelty is not None:
            self.novelty.save(folder / NOVELTY_FILE)
        return folder

    @staticmethod
    def load(folder: str | os.PathLike) -> "DigitModel":
        """Reads a model folder; ModelFileError names a missing, corrupt or mismatched file."""
        folder = Path(folder)
        meta_path, weights_path = folder / "model.json", folder / "weights.pt"
        for path in (meta_path, weights_path):
            if not path.is_file():
                raise ModelFileError(f"{path}: missing (a model folder holds model.json and weights.pt)")
        try:
            document = json.loads(meta_path.read_text())
            if document.get("format_version") != FORMAT_VERSION:
                raise ModelFileError(
                    f"{meta_path}: format_version {document.get('format_version')!r}, expected {FORMAT_VERSION}"
                )
            config = ClassifierConfig(**document["classifier"])
            reject = float(document["reject_threshold"])
            no_digit = float(document.get("no_digit_threshold", 0.5))  # older folders: no such class
            rotations = check_inference_rotations(document.get("inference_rotations", 1))
        except ModelFileError:
            raise
        except (ValueError, KeyError, TypeError) as error:
            raise ModelFileError(f"{meta_path}: not a valid model description ({error})") from error
        try:
            state = torch.load(weights_path, map_location="cpu", weights_only=True)
        except Exception as error:  # torch raises several kinds on a corrupt file
            raise ModelFileError(f"{weights_path}: not a readable weights file ({error})") from error
        if not isinstance(state, dict) or "input_mean" not in state or "input_std" not in state:
            raise ModelFileError(f"{weights_path}: no input normalization in it")
        mean, std = state.pop("input_mean").numpy(), state.pop("input_std").numpy()
        if mean.shape != (config.n_inputs,) or std.shape != (config.n_inputs,):
            raise ModelFileError(
                f"{weights_path}: normalization for {mean.shape[0]} channels, but model.json says "
                f"{config.n_inputs} ({config.channels})"
            )
        network = build_network(config)
        try:
            network.load_state_dict(state)
        except RuntimeError as error:
            raise ModelFileError(f"{weights_path}: weights do not match model.json's network ({error})") from error
        novelty = None
        if (folder / NOVELTY_FILE).is_file():  # optional: older folders reject unsure digits only
            try:
                novelty = NoveltyScorer.load(folder / NOVELTY_FILE)
            except ValueError as error:
                raise ModelFileError(str(error)) from error
            width = 2 * config.hidden if config.architecture == "bilstm" else 8 * config.hidden
            if novelty.bank.shape[1] != width:
                raise ModelFileError(
                    f"{folder / NOVELTY_FILE}: features of {novelty.bank.shape[1]} values, the network gives {width}"
                )
        try:
            return DigitModel(
                config,
                network,
                mean,
                std,
                reject_threshold=reject,
                no_digit_threshold=no_digit,
                inference_rotations=rotations,
                summary=document.get("summary", {}),
                novelty=novelty,
            )
        except ValueError as error:
            raise ModelFileError(f"{meta_path}: {error}") from error


def model_inputs(X: np.ndarray, config: ClassifierConfig, source: tuple[str, ...]) -> np.ndarray:
    """The network's inputs before normalization: the chosen channels, scaled per case if asked."""
    inputs = select_channels(X, config.channels, source)
    return scale_cases(inputs, config.channels).astype(np.float32) if config.per_case_scale else inputs


def _input_names(channels: str) -> tuple[str, ...]:
    if channels == "wrench":
        return WRENCH_NAMES
    if channels == "touch":
        return ("x", "y", "press")
    if channels == "wrench+touch":
        return (*WRENCH_NAMES, "path_x", "path_y")
    return CHANNEL_NAMES
