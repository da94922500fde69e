"""Training a digit model: the settings (``TrainingConfig``), the split, the augmentation and the fit loop.

The runtime model (``digitact.service.recognition.model.DigitModel``) loads, predicts and saves; this module
makes one. Deterministic: the same data, classifier and ``TrainingConfig`` (its ``seed``) give the same
weights bit for bit on one machine and thread count (tests/test_recipes.py trains twice to check).
"""

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from digitact.learning.no_digit_cases import no_digit_cases
from digitact.learning.shape_warp import scale_friction, scale_press, warp_elastic, warp_shapes, warp_time
from digitact.service.recognition.augmentation import reverse_paper, reverse_physical, rotate_paper, rotate_physical
from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.model import (
    WRENCH_NAMES,
    DigitModel,
    check_inference_rotations,
    model_inputs,
    wrench_view,
)
from digitact.service.recognition.online import CHANNEL_NAMES

__all__ = [
    "AUGMENTATIONS",
    "LR_SCHEDULES",
    "TrainingConfig",
    "augment_dataset",
    "fit_model",
    "random_angles",
    "random_crop",
    "split_cases",
]

AUGMENTATIONS = ("none", "paper", "physical")
NO_DIGIT_SEED_STREAM = 10
"""Mixed with the seed for the no-digit cases' own generator."""
LR_SCHEDULES = ("constant", "cosine")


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
    rotation_step_deg: float = 0.0
    """Random rotations on a grid instead: multiples of this [deg] within ±``rotation_range_deg`` (every
    multiple alike), each plus a uniform jitter within ±``rotation_jitter_deg``. People write upright or
    turned as they stand at a side or a corner of the pad (multiples of 45°), not at any angle; a network
    that knows the orientation up to the grid tells a 1 from a 7 (the same stroke turned by ~20°), which
    one blind to every angle cannot. Inference rotations must then keep to the grid (360°/K a multiple
    of this). 0: uniform."""
    rotation_jitter_deg: float = 0.0
    """The grid's jitter [deg]: how far off the pad's axes a writer's digit may be turned."""
    crop_fraction: float = 0.0
    """Each epoch, half the cases lose a random share of up to this from their start and, apart, half
    from their end, stretched back to the series' length: writers begin and end a stroke differently
    (a 9 with or without its hook, a 1 with a short or long flick), and the network should not hang a
    digit on its ends. 0: none."""
    shape_log_scale: float = 0.0
    """Each epoch, every case's shape through a random affine map (``learning.shape_warp``): width and
    height scaled by e^u, u uniform within ±this, before any rotation. 0 (with ``shape_shear`` 0): none."""
    shape_shear: float = 0.0
    """The affine map's shear (slant), uniform within ±this."""
    elastic_warp: float = 0.0
    """Each epoch, every case's touch path through a smooth random distortion (``shape_warp.warp_elastic``)
    that bends parts of the digit on their own: displacement waves of up to this times the digit's RMS
    radius, before any rotation. 0: none."""
    friction_log_scale: float = 0.0
    """Each epoch, every case's friction (Fx, Fy, Mz while pressed) times e^u, u uniform within ±this: a
    finger grippier or slicker than the writer model's (μ 0.45; ``shape_warp.scale_friction``). 0: none."""
    press_log_scale: float = 0.0
    """Each epoch, every case's forces and moments times e^u, u uniform within ±this: a firmer or
    lighter press along the same path. 0: none."""
    time_warp: float = 0.0
    """Each epoch, every case's timing through a random smooth warp: the speed along the stroke varies
    by up to ±this share (a writer slowing at a corner, hurrying a straight). 0: none."""
    reject_threshold: float = 0.6
    """Below this softmax confidence a digit is reported as rejected ("please draw it again")."""
    no_digit_share: float = 0.0
    """Touches that are no digit added to the training split (``learning.no_digit_cases``: parts of
    digits, two digits' pieces, taps, garbage), as a share of its digits, labelled with the network's
    "no digit" class (the classifier needs ``no_digit_class``); augmented each epoch as the digits are.
    0: none."""
    no_digit_threshold: float = 0.5
    """Above this "no digit" probability the trained model rejects a touch as no digit."""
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
        if not (0 <= self.shape_log_scale <= 0.5 and 0 <= self.shape_shear <= 0.5 and 0 <= self.time_warp < 1):
            raise ValueError(
                "shape_log_scale and shape_shear must be within [0, 0.5] and time_warp within [0, 1), got "
                f"{self.shape_log_scale!r}, {self.shape_shear!r}, {self.time_warp!r}"
            )
        if not 0 <= self.elastic_warp <= 0.5:
            raise ValueError(f"elastic_warp must be within [0, 0.5], got {self.elastic_warp!r}")
        _check_rotation_grid(self)
        if not 0 <= self.friction_log_scale <= 1.5:
            raise ValueError(f"friction_log_scale must be within [0, 1.5], got {self.friction_log_scale!r}")
        if not 0 <= self.press_log_scale <= 1.5:
            raise ValueError(f"press_log_scale must be within [0, 1.5], got {self.press_log_scale!r}")
        if not 0 <= self.no_digit_share <= 2:
            raise ValueError(f"no_digit_share must be within [0, 2], got {self.no_digit_share!r}")
        if not 0 < self.no_digit_threshold <= 1:
            raise ValueError(f"no_digit_threshold must be within (0, 1], got {self.no_digit_threshold!r}")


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


def _check_rotation_grid(config: TrainingConfig) -> None:
    """ValueError naming the field when the rotation grid is not one (see ``rotation_step_deg``)."""
    step, jitter = config.rotation_step_deg, config.rotation_jitter_deg
    if step == 0:
        if jitter:
            raise ValueError("rotation_jitter_deg needs rotation_step_deg > 0")
        return
    if not config.random_rotation:
        raise ValueError("rotation_step_deg needs random_rotation: the grid is where random rotations are drawn")
    steps = 360.0 / step if step > 0 else math.nan
    if not (steps >= 2 and abs(steps - round(steps)) < 1e-9):
        raise ValueError(f"rotation_step_deg must divide 360° into 2 or more steps, got {step!r}")
    if not 0 <= jitter < step / 2:
        raise ValueError(f"rotation_jitter_deg must be within [0, rotation_step_deg / 2), got {jitter!r}")
    if round(steps) % config.inference_rotations:
        raise ValueError(
            f"inference_rotations ({config.inference_rotations}) must keep to the rotation grid: 360° / "
            f"{config.inference_rotations} is no multiple of rotation_step_deg ({step}°)"
        )


def random_angles(training: TrainingConfig, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) random rotations [deg] as ``training`` draws them each epoch: uniform within
    ±``rotation_range_deg``, or on its grid (``rotation_step_deg``) with the jitter."""
    limit, step = training.rotation_range_deg, training.rotation_step_deg
    if not step:
        return rng.uniform(-limit, limit, size=n)
    if limit >= 180.0:
        multiples = rng.integers(0, round(360.0 / step), size=n)  # the whole circle, each once
    else:
        top = math.floor(limit / step + 1e-9)
        multiples = rng.integers(-top, top + 1, size=n)
    jitter = training.rotation_jitter_deg
    return step * multiples + (rng.uniform(-jitter, jitter, size=n) if jitter else 0.0)


def _warps(training: TrainingConfig) -> bool:
    """Whether the training warps shapes, timing or the press each epoch."""
    return bool(
        training.shape_log_scale
        or training.shape_shear
        or training.elastic_warp
        or training.time_warp
        or training.friction_log_scale
        or training.press_log_scale
    )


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


def augment_dataset(
    X: np.ndarray, y: np.ndarray, channels: tuple[str, ...], config: TrainingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The training set with the static copies of ``config`` appended (wrench channels only)."""
    if config.augment == "none" or (not config.reversed_copies and not config.rotation_angles_deg):
        return X, y
    if len(channels) != 6:
        raise ValueError("augmentation transforms the wrench only: train on channels derived from the wrench")
    index = wrench_view(channels)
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


def with_no_digit_cases(
    Xa: np.ndarray,
    ya: np.ndarray,
    digits: np.ndarray,
    labels: np.ndarray,
    source: tuple[str, ...],
    fit_source: tuple[str, ...],
    classifier: ClassifierConfig,
    training: TrainingConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(Xa, ya) with ``training.no_digit_share`` × len(digits) no-digit cases appended, made from the
    training split's ``digits`` (channels ``source``, the datasets' 13) and brought to ``fit_source``'s
    channels, labelled ``classifier.classes`` (the network's last output)."""
    if tuple(source) != CHANNEL_NAMES:
        raise ValueError(f"no-digit cases are made from the datasets' channels {CHANNEL_NAMES}; the data has {source}")
    # Their own generator: a recipe without them draws the same random numbers as before.
    rng = np.random.default_rng([training.seed, NO_DIGIT_SEED_STREAM])
    cases = no_digit_cases(digits, labels, round(training.no_digit_share * len(digits)), rng)
    cases = cases[..., [source.index(name) for name in fit_source]]
    return np.concatenate([Xa, cases]).astype(np.float32), np.concatenate([ya, np.full(len(cases), classifier.classes)])


def fit_model(
    X: np.ndarray,
    y: np.ndarray,
    *,
    source_channels: tuple[str, ...] = CHANNEL_NAMES,
    classifier: ClassifierConfig | None = None,
    training: TrainingConfig | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> DigitModel:
    """Trains on (X, y) split as ``training.test_fraction`` says (the paper's 70/30 by default); the
    summary holds train/test accuracy (test NaN when nothing is held out).

    ``progress(epoch, loss)`` is called after each epoch. Deterministic for a seed.
    """
    classifier = classifier or ClassifierConfig()
    training = training or TrainingConfig()
    check_inference_rotations(training.inference_rotations, classifier.channels)  # before, not after, training
    if bool(training.no_digit_share) != classifier.no_digit_class:
        raise ValueError(
            "no_digit_share > 0 (training) and no_digit_class (classifier) go together: the class needs its "
            f"cases; got no_digit_share={training.no_digit_share}, no_digit_class={classifier.no_digit_class}"
        )
    torch.manual_seed(training.seed)
    rng = np.random.default_rng(training.seed)
    started = time.perf_counter()
    X = np.asarray(X, np.float32)
    y = np.asarray(y, np.int64)
    train, test = split_cases(y, training.test_fraction, training.seed)
    source = tuple(source_channels)
    if training.augment != "none" or training.random_rotation or training.crop_fraction or _warps(training):
        # Augment on the wrench, then select the model's channels.
        W = X[..., wrench_view(source)]
        Xa, ya = augment_dataset(W[train], y[train], WRENCH_NAMES, training)
        fit_source = WRENCH_NAMES
    else:
        Xa, ya, fit_source = X[train], y[train], source
    if training.no_digit_share:
        Xa, ya = with_no_digit_cases(Xa, ya, X[train], y[train], source, fit_source, classifier, training)
    inputs = model_inputs(Xa, classifier, fit_source)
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
        if training.random_rotation or training.crop_fraction or _warps(training):
            W_epoch = Xa.copy()
            if training.shape_log_scale or training.shape_shear:
                # Before the rotation: the shear slants the digit as drawn upright.
                W_epoch = warp_shapes(W_epoch, rng, log_scale=training.shape_log_scale, shear=training.shape_shear)
            if training.elastic_warp:
                W_epoch = warp_elastic(W_epoch, rng, amount=training.elastic_warp)
            if training.random_rotation:
                # A fresh angle per case and epoch, and reversal for half of them.
                if training.reversed_copies:
                    flip = rng.random(len(W_epoch)) < 0.5
                    W_epoch[flip] = reverse(W_epoch[flip])
                W_epoch = rotate(W_epoch, random_angles(training, len(W_epoch), rng))
            if training.crop_fraction:
                W_epoch = random_crop(W_epoch, training.crop_fraction, rng)
            if training.time_warp:
                W_epoch = warp_time(W_epoch, rng, amount=training.time_warp)
            if training.friction_log_scale:
                W_epoch = scale_friction(W_epoch, rng, log_scale=training.friction_log_scale)
            if training.press_log_scale:
                W_epoch = scale_press(W_epoch, rng, log_scale=training.press_log_scale)
            epoch_inputs = model_inputs(W_epoch, classifier, WRENCH_NAMES)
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
        no_digit_threshold=training.no_digit_threshold,
        inference_rotations=training.inference_rotations,
    )
    train_accuracy = float((model.predict(X[train], source)[0] == y[train]).mean())
    test_accuracy = float((model.predict(X[test], source)[0] == y[test]).mean()) if len(test) else math.nan
    model.summary = {
        "training": asdict(training),
        "cases": len(y),
        "train_cases": len(train),
        "augmented_train_cases": len(ya),
        "no_digit_train_cases": int((ya == classifier.classes).sum()) if classifier.no_digit_class else 0,
        "test_cases": len(test),
        "train_accuracy": train_accuracy,
        "offline_test_accuracy": test_accuracy,
        "final_loss": loss_value,
        "training_seconds": time.perf_counter() - started,
    }
    return model
