"""A trained digit model: network + input normalization + classes + reject rules, saved as a folder.

The folder holds ``weights.pt`` (tensors only, loaded with ``weights_only=True``:
no code runs on load) and ``model.json`` (configuration, channels,
normalization, classes, training summary and scores), and optionally ``novelty.pt``
(a ``NoveltyScorer``, tensors only too: without it only unsure digits are rejected). All are
written atomically; a missing, corrupt or mismatched file is a ModelFileError naming it.
"""

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.augmentation import (
    reverse_paper,
    reverse_physical,
    rotate_paper,
    rotate_physical,
    rotations_physical,
)
from digitact.service.recognition.classifiers import ClassifierConfig, build_network, scale_cases, select_channels
from digitact.service.recognition.novelty import NOVELTY_FILE, NoveltyScorer
from digitact.service.recognition.online import CHANNEL_NAMES

__all__ = [
    "FORMAT_VERSION",
    "LR_SCHEDULES",
    "DigitModel",
    "ModelFileError",
    "Prediction",
    "TrainingConfig",
    "augment_dataset",
    "split_cases",
]

FORMAT_VERSION = 1
WRENCH_NAMES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
AUGMENTATIONS = ("none", "paper", "physical")
UNSURE = "unsure"
NOT_A_DIGIT = "not a digit"
LR_SCHEDULES = ("constant", "cosine")


class ModelFileError(ValueError):
    """A model folder that cannot be used; the message names the file and the problem."""


@dataclass
class TrainingConfig:
    """How a model is trained (the paper's settings by default)."""

    epochs: int = 500
    learning_rate: float = 0.002
    lr_schedule: str = "constant"
    """``constant`` (the paper) or ``cosine``: the rate falls from ``learning_rate`` to 0 over the epochs
    along half a cosine, so the last epochs take small steps instead of full-rate ones."""
    batch_size: int = 64
    seed: int = 0
    test_fraction: float = 0.3
    """Held out for the offline accuracy (stratified by digit), as the paper's 70/30 split."""
    augment: str = "none"
    """Static augmentation of the training set: ``none``, ``paper`` (Eqs. 1–2) or ``physical`` (ours)."""
    reversed_copies: bool = False
    """Add a reversed copy of every training case (with ``augment``'s formulas)."""
    rotation_angles_deg: list[float] = field(default_factory=list)
    """Add a copy rotated by each of these angles (the paper: +90 and −90)."""
    random_rotation: bool = False
    """Rotate each training case by a fresh uniform angle every epoch (``augment``'s formula), and
    reverse half of them if ``reversed_copies``: robustness to any angle."""
    rotation_range_deg: float = 180.0
    """Random rotations are drawn uniformly within ±this [deg]."""
    crop_fraction: float = 0.0
    """Each epoch, half the cases lose a random share of up to this from their start and, apart, half
    from their end, stretched back to the series' length: writers begin and end a stroke differently
    (a 9 with or without its hook, a 1 with a short or long flick), and the network should not hang a
    digit on its ends. 0: none."""
    reject_threshold: float = 0.6
    """Below this softmax confidence a digit is reported as rejected ("please draw it again")."""
    inference_rotations: int = 1
    """The trained model classifies each series at this many rotations spread evenly over 360° and
    averages the probabilities (1: as drawn). Only for wrench or touch models trained with
    ``random_rotation``: averaging evens out the orientations the network learnt less well."""

    def __post_init__(self) -> None:
        if self.augment not in AUGMENTATIONS:
            raise ValueError(f"augment must be one of {AUGMENTATIONS}, got {self.augment!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        check_inference_rotations(self.inference_rotations)
        if self.epochs < 1 or self.batch_size < 1 or not 0 <= self.test_fraction < 1:
            raise ValueError("epochs and batch_size must be ≥ 1 and test_fraction within [0, 1)")
        if not 0 <= self.crop_fraction < 0.5:
            raise ValueError(f"crop_fraction must be within [0, 0.5), got {self.crop_fraction!r}")


def random_crop(X: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Each case of X (n, T, c) without a random share (up to ``fraction``) of its start for half of
    them and of its end for half (drawn apart), stretched back to T points by linear interpolation."""
    n, length = X.shape[:2]
    start = np.where(rng.random(n) < 0.5, rng.uniform(0.0, fraction, n), 0.0)
    end = np.where(rng.random(n) < 0.5, rng.uniform(0.0, fraction, n), 0.0)
    # Fractional sample positions of the kept span, T of them per case.
    positions = (start[:, None] + (1.0 - start - end)[:, None] * np.linspace(0.0, 1.0, length)) * (length - 1)
    low = np.clip(np.floor(positions).astype(int), 0, length - 2)
    weight = (positions - low)[..., None]
    rows = np.arange(n)[:, None]
    return ((1.0 - weight) * X[rows, low] + weight * X[rows, low + 1]).astype(X.dtype)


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


def split_cases(y: np.ndarray, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, test) index arrays, stratified by class."""
    rng = np.random.default_rng(seed)
    train, test = [], []
    for label in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == label))
        cut = round(len(idx) * test_fraction)
        test += list(idx[:cut])
        train += list(idx[cut:])
    return np.array(sorted(train), dtype=int), np.array(sorted(test), dtype=int)


def _wrench_view(channels: tuple[str, ...]) -> list[int]:
    try:
        return [channels.index(name) for name in WRENCH_NAMES]
    except ValueError:
        raise ValueError(f"augmentation needs the wrench channels Fx..Mz; the data has {channels}") from None


def augment_dataset(
    X: np.ndarray, y: np.ndarray, channels: tuple[str, ...], config: TrainingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The training set with the static copies of ``config`` appended (wrench channels only)."""
    if config.augment == "none" or (not config.reversed_copies and not config.rotation_angles_deg):
        return X, y
    if len(channels) != 6:
        raise ValueError("augmentation transforms the wrench only: train on channels derived from the wrench")
    index = _wrench_view(channels)
    W = X[..., index]
    reverse = reverse_paper if config.augment == "paper" else reverse_physical
    rotate = rotate_paper if config.augment == "paper" else rotate_physical
    parts, labels = [W], [y]
    if config.reversed_copies:
        parts.append(reverse(W))
        labels.append(y)
    for angle in config.rotation_angles_deg:
        parts.append(rotate(W, angle))
        labels.append(y)
    return np.concatenate(parts).astype(np.float32), np.concatenate(labels)


@dataclass(frozen=True)
class Prediction:
    """What a model reads in n series."""

    digits: np.ndarray
    """(n,) the most likely digit."""
    confidence: np.ndarray
    """(n,) its probability."""
    probabilities: np.ndarray
    """(n, classes)."""
    novelty: np.ndarray
    """(n,) the NoveltyScorer's score (above 1: no digit); NaN without a scorer."""
    unsure: np.ndarray
    """(n,) bool: confidence below the reject threshold."""
    not_a_digit: np.ndarray
    """(n,) bool: the novelty score above 1."""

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
        inference_rotations: int = 1,
        summary: dict | None = None,
        novelty: NoveltyScorer | None = None,
    ) -> None:
        self.config = config
        self.network = network.eval()
        self.mean_ = np.asarray(mean, np.float32)
        self.std_ = np.asarray(std, np.float32)
        self.reject_threshold = reject_threshold
        self.inference_rotations = inference_rotations
        self.summary = summary or {}
        self.novelty = novelty
        """Rejects touches that are no digit; None: only the softmax threshold rejects."""

    @property
    def inference_rotations(self) -> int:
        """Rotations each series is classified at, probabilities averaged (TrainingConfig's field)."""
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
        """(n, 10) class probabilities for series ``X`` (n, T, c) whose channels are ``source_channels``.

        With ``inference_rotations`` K > 1 the mean over the series rotated by 0, 360/K, … degrees
        (our physical rotation), run as one batch of K·n."""
        return self._forward(np.asarray(X, np.float32), tuple(source_channels), features=False)[0]

    def pooled_features(
        self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES, *, rotations: bool = True
    ) -> np.ndarray:
        """(K, n, d): the network's pooled feature vectors (what its head reads) for series ``X`` at each
        of the K inference rotations (K = 1 with ``rotations=False``: as given)."""
        return self._forward(np.asarray(X, np.float32), tuple(source_channels), features=True, rotate=rotations)[1]

    def _forward(
        self, X: np.ndarray, source: tuple[str, ...], *, features: bool, rotate: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(probabilities (n, classes) averaged over the rotations, pooled features (K, n, d) or None)."""
        rotations = self.inference_rotations if rotate else 1
        n = len(X)
        if rotations > 1:
            W = X[..., _wrench_view(source)]
            turned = rotations_physical(W, 360.0 / rotations * np.arange(rotations))  # (K, n, T, 6)
            X, source = turned.reshape(rotations * n, *W.shape[1:]).astype(np.float32), WRENCH_NAMES
        inputs = _model_inputs(X, self.config, source)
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
        rejected: unsure (confidence below ``reject_threshold``) or no digit (``novelty``'s score above 1)."""
        X = np.asarray(X, np.float32)
        source = tuple(source_channels)
        p, features = self._forward(X, source, features=self.novelty is not None and self.novelty.uses_features)
        confidence = p.max(axis=1)
        if self.novelty is None:
            novelty = np.full(len(X), np.nan)
        else:
            novelty = self.novelty.score(features, X[..., _wrench_view(source)])
        return Prediction(
            digits=p.argmax(axis=1),
            confidence=confidence,
            probabilities=p,
            novelty=novelty,
            unsure=confidence < self.reject_threshold,
            not_a_digit=novelty > 1.0,  # NaN (no scorer) compares False
        )

    def predict(self, X: np.ndarray, source_channels: tuple[str, ...] = CHANNEL_NAMES):
        """(digits (n,), confidence (n,), rejected (n,) bool, probabilities (n, 10)); ``classify`` says why."""
        prediction = self.classify(X, source_channels)
        return prediction.digits, prediction.confidence, prediction.rejected, prediction.probabilities

    # --- training ----------------------------------------------------------------------------

    @staticmethod
    def fit(
        X: np.ndarray,
        y: np.ndarray,
        *,
        source_channels: tuple[str, ...] = CHANNEL_NAMES,
        classifier: ClassifierConfig | None = None,
        training: TrainingConfig | None = None,
        progress: Callable[[int, float], None] | None = None,
    ) -> "DigitModel":
        """Trains on (X, y) split as ``training.test_fraction`` says (the paper's 70/30 by default); the
        summary holds train/test accuracy (test NaN when nothing is held out).

        ``progress(epoch, loss)`` is called after each epoch. Deterministic for a seed.
        """
        classifier = classifier or ClassifierConfig()
        training = training or TrainingConfig()
        check_inference_rotations(training.inference_rotations, classifier.channels)  # before, not after, training
        torch.manual_seed(training.seed)
        rng = np.random.default_rng(training.seed)
        started = time.perf_counter()
        X = np.asarray(X, np.float32)
        y = np.asarray(y, np.int64)
        train, test = split_cases(y, training.test_fraction, training.seed)
        source = tuple(source_channels)
        if training.augment != "none" or training.random_rotation or training.crop_fraction:
            # Augment on the wrench, then select the model's channels.
            W = X[..., _wrench_view(source)]
            Xa, ya = augment_dataset(W[train], y[train], WRENCH_NAMES, training)
            fit_source = WRENCH_NAMES
        else:
            Xa, ya, fit_source = X[train], y[train], source
        inputs = _model_inputs(Xa, classifier, fit_source)
        mean = inputs.reshape(-1, inputs.shape[-1]).mean(axis=0)
        std = inputs.reshape(-1, inputs.shape[-1]).std(axis=0) + 1e-6
        network = build_network(classifier)
        optimizer = torch.optim.Adam(network.parameters(), lr=training.learning_rate)
        schedule = (
            torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=training.epochs)
            if training.lr_schedule == "cosine"
            else None
        )
        loss_fn = nn.CrossEntropyLoss()
        rotate = rotate_paper if training.augment == "paper" else rotate_physical
        reverse = reverse_paper if training.augment == "paper" else reverse_physical
        targets = torch.from_numpy(ya)
        loss_value = math.nan
        for epoch in range(training.epochs):
            network.train()
            if training.random_rotation or training.crop_fraction:
                W_epoch = Xa.copy()
                if training.random_rotation:
                    # A fresh angle per case and epoch, and reversal for half of them.
                    if training.reversed_copies:
                        flip = rng.random(len(W_epoch)) < 0.5
                        W_epoch[flip] = reverse(W_epoch[flip])
                    limit = training.rotation_range_deg
                    W_epoch = rotate(W_epoch, rng.uniform(-limit, limit, size=len(W_epoch)))
                if training.crop_fraction:
                    W_epoch = random_crop(W_epoch, training.crop_fraction, rng)
                epoch_inputs = _model_inputs(W_epoch, classifier, WRENCH_NAMES)
            else:
                epoch_inputs = inputs
            tensor = torch.from_numpy(((epoch_inputs - mean) / std).astype(np.float32))
            order = torch.from_numpy(rng.permutation(len(tensor)))
            total = 0.0
            for start in range(0, len(order), training.batch_size):
                batch = order[start : start + training.batch_size]
                optimizer.zero_grad()
                loss = loss_fn(network(tensor[batch]), targets[batch])
                loss.backward()
                optimizer.step()
                total += float(loss.detach()) * len(batch)
            loss_value = total / len(order)
            if schedule is not None:
                schedule.step()
            if progress is not None:
                progress(epoch + 1, loss_value)
        model = DigitModel(
            classifier,
            network,
            mean,
            std,
            reject_threshold=training.reject_threshold,
            inference_rotations=training.inference_rotations,
        )
        train_accuracy = float((model.predict(X[train], source)[0] == y[train]).mean())
        test_accuracy = float((model.predict(X[test], source)[0] == y[test]).mean()) if len(test) else math.nan
        model.summary = {
            "training": asdict(training),
            "cases": len(y),
            "train_cases": len(train),
            "augmented_train_cases": len(ya),
            "test_cases": len(test),
            "train_accuracy": train_accuracy,
            "offline_test_accuracy": test_accuracy,
            "final_loss": loss_value,
            "training_seconds": time.perf_counter() - started,
        }
        return model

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
                inference_rotations=rotations,
                summary=document.get("summary", {}),
                novelty=novelty,
            )
        except ValueError as error:
            raise ModelFileError(f"{meta_path}: {error}") from error


def _model_inputs(X: np.ndarray, config: ClassifierConfig, source: tuple[str, ...]) -> np.ndarray:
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
