"""Digit classifiers on resampled touch series: the paper's Bi-LSTM and a 1-D CNN baseline.

Inputs are (n_cases, 100, n_channels) float arrays, channels chosen by a
``ChannelSet`` (``wrench``: Fx..Mz, as the paper; ``wrench+tau``: the 13
channels; ``touch``: the touch-point path x, y and the press −Fz; ``wrench+touch``: the wrench
and the touch path centred on the digit and scaled to its size). Each
model normalizes its input per channel with statistics stored alongside it.
"""

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from digitact.service.recognition.augmentation import centre_of_pressure
from digitact.service.recognition.online import CHANNEL_NAMES

__all__ = [
    "ARCHITECTURES",
    "CHANNEL_SETS",
    "BiLSTMNet",
    "CNNNet",
    "ClassifierConfig",
    "build_network",
    "normalized_path",
    "scale_cases",
    "select_channels",
]

CHANNEL_SETS = ("wrench", "wrench+tau", "touch", "wrench+touch")
ARCHITECTURES = ("bilstm", "cnn")
WRENCH = [CHANNEL_NAMES.index(name) for name in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]
CHANNEL_SET_FZ = {"wrench": 2, "wrench+touch": 2, "wrench+tau": CHANNEL_NAMES.index("Fz")}
# The touch path is read only where the finger presses at least this much [N]: below, M/Fz is noise.
MIN_PATH_PRESS_N = 0.2


@dataclass
class ClassifierConfig:
    """What network to build and on which channels."""

    architecture: str = "bilstm"
    """``bilstm`` (the paper's) or ``cnn`` (baseline)."""
    channels: str = "wrench"
    """``wrench`` (6, the paper's input), ``wrench+tau`` (13), ``touch`` (3: x, y, press) or
    ``wrench+touch`` (8: the wrench, and the path x, y relative to the digit's centre and size)."""
    hidden: int = 23
    """Bi-LSTM hidden units per direction (the paper's "23 hidden"); CNN base width ÷ 2."""
    classes: int = 10
    """Digit classes (0–9)."""
    no_digit_class: bool = False
    """One more output beyond the digits: "no digit" (a touch that draws none: part of a digit, two
    digits' pieces, a tap, noise), trained on such touches (learning's ``TrainingConfig.no_digit_share``)."""
    per_case_scale: bool = False
    """Divide each case by its own mean press (and, for ``touch``, centre and scale its path), so that
    how hard and how large a person writes does not change the input: forces scale with the press,
    moments with press × position."""

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {self.architecture!r}")
        if self.channels not in CHANNEL_SETS:
            raise ValueError(f"channels must be one of {CHANNEL_SETS}, got {self.channels!r}")
        if self.hidden < 1:
            raise ValueError(f"hidden must be at least 1, got {self.hidden}")

    @property
    def outputs(self) -> int:
        """The network's outputs: the digits, then "no digit" if it has that class."""
        return self.classes + int(self.no_digit_class)

    @property
    def n_inputs(self) -> int:
        return {"wrench": 6, "wrench+tau": 13, "touch": 3, "wrench+touch": 8}[self.channels]


def scale_cases(inputs: np.ndarray, channels: str) -> np.ndarray:
    """Per-case scaling of the model inputs (see ClassifierConfig.per_case_scale)."""
    if channels == "touch":
        press = inputs[..., 2:3]
        weights = np.clip(press, 0.0, None)
        total = np.maximum(weights.sum(axis=1, keepdims=True), 1e-9)
        centre = (inputs[..., :2] * weights).sum(axis=1, keepdims=True) / total
        path = inputs[..., :2] - centre
        radius = np.sqrt((np.sum(path**2, axis=-1, keepdims=True) * weights).sum(axis=1, keepdims=True) / total)
        mean_press = np.maximum(press.mean(axis=1, keepdims=True), 0.1)
        return np.concatenate([path / np.maximum(radius, 1e-3), press / mean_press], axis=-1)
    fz = inputs[..., CHANNEL_SET_FZ[channels]]
    mean_press = np.maximum(-fz.mean(axis=1), 0.1)[:, None, None]
    if channels == "wrench+touch":  # the path is already centred and scaled
        return np.concatenate([inputs[..., :6] / mean_press, inputs[..., 6:]], axis=-1)
    return inputs / mean_press


def normalized_path(path: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(..., T, 2): the touch path ``path`` (..., T, 2) relative to its ``weights``-weighted centre, in
    units of its weighted RMS radius; 0 where the weight is 0. With ``centre_of_pressure``'s path and
    weights (the press, where it is firm), a shape descriptor that does not change with where on the pad,
    or how large, a person writes."""
    x, y = path[..., 0], path[..., 1]  # one component at a time: twice as fast as on (..., T, 2) here
    total = np.maximum(weights.sum(axis=-1, keepdims=True), 1e-9)
    dx = x - (x * weights).sum(axis=-1, keepdims=True) / total
    dy = y - (y * weights).sum(axis=-1, keepdims=True) / total
    radius = np.sqrt(((dx * dx + dy * dy) * weights).sum(axis=-1, keepdims=True) / total)
    scale = np.where(weights > 0, 1.0 / np.maximum(radius, 1e-3), 0.0)
    return np.stack([dx * scale, dy * scale], axis=-1)


def select_channels(X: np.ndarray, channels: str, source_channels: tuple[str, ...]) -> np.ndarray:
    """The model's input channels from a dataset's ``X`` (n, T, c) whose channels are ``source_channels``."""
    names = list(source_channels)
    if channels == "wrench+tau":
        if names != list(CHANNEL_NAMES):
            raise ValueError(f"channels 'wrench+tau' need the 13 channels {CHANNEL_NAMES}, the data has {names}")
        return X
    try:
        wrench = X[..., [names.index(n) for n in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]]
    except ValueError:
        raise ValueError(f"channels {channels!r} need Fx..Mz, the data has {names}") from None
    if channels == "wrench":
        return wrench
    if channels == "wrench+touch":
        path, weights = centre_of_pressure(wrench, min_press=MIN_PATH_PRESS_N)
        return np.concatenate([wrench, normalized_path(path, weights).astype(wrench.dtype)], axis=-1)
    fz = wrench[..., 2]
    safe = np.where(np.abs(fz) > MIN_PATH_PRESS_N, fz, -MIN_PATH_PRESS_N)
    x, y = -wrench[..., 4] / safe, wrench[..., 3] / safe
    return np.stack([x, y, -fz], axis=-1)


class BiLSTMNet(nn.Module):
    """Bi-LSTM over the series; the last states of both directions feed a linear softmax layer."""

    def __init__(self, n_inputs: int, hidden: int, classes: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(n_inputs, hidden, batch_first=True, bidirectional=True)
        self.head = nn.Linear(2 * hidden, classes)

    def pooled(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, 2·hidden): the pooled feature vector the head reads (both directions' last states)."""
        _, (h, _) = self.lstm(x)  # h: (2, batch, hidden), forward's end and backward's start
        return torch.cat([h[0], h[1]], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pooled(x))


class CNNNet(nn.Module):
    """Three 1-D convolutions, global average and max pooling, a linear layer."""

    def __init__(self, n_inputs: int, hidden: int, classes: int) -> None:
        super().__init__()
        width = 2 * hidden
        self.features = nn.Sequential(
            nn.Conv1d(n_inputs, width, 7, padding=3),
            nn.BatchNorm1d(width),
            nn.ReLU(),
            nn.Conv1d(width, 2 * width, 5, padding=2),
            nn.BatchNorm1d(2 * width),
            nn.ReLU(),
            nn.Conv1d(2 * width, 2 * width, 3, padding=1),
            nn.BatchNorm1d(2 * width),
            nn.ReLU(),
        )
        self.head = nn.Linear(4 * width, classes)

    def pooled(self, x: torch.Tensor) -> torch.Tensor:
        """(batch, 4·width): the pooled feature vector the head reads (average and max over time)."""
        z = self.features(x.transpose(1, 2))
        return torch.cat([z.mean(dim=2), z.amax(dim=2)], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pooled(x))


def build_network(config: ClassifierConfig) -> nn.Module:
    """The untrained network for ``config``."""
    network = BiLSTMNet if config.architecture == "bilstm" else CNNNet
    return network(config.n_inputs, config.hidden, config.outputs)
