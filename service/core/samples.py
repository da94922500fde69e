"""Checks of one robot-state message before any of it reaches the estimator; errors name the field."""

from dataclasses import dataclass
from math import isfinite

import numpy as np

from digitact.service.core.errors import InvalidArgumentError
from digitact.service.models import NUM_JOINTS

__all__ = ["Sample", "validate_samples"]


@dataclass(frozen=True, slots=True)
class Sample:
    """One checked sample: (7,) float arrays; v and tau_ext may be None (not sent)."""

    t: float
    q: np.ndarray
    v: np.ndarray | None
    tau_measured: np.ndarray | None
    tau_ext: np.ndarray | None


def _vector(name: str, values, *, required: bool) -> np.ndarray | None:
    if len(values) == 0:
        if required:
            raise InvalidArgumentError(name, f"required, expected {NUM_JOINTS} values, got none")
        return None
    if len(values) != NUM_JOINTS:
        raise InvalidArgumentError(name, f"expected {NUM_JOINTS} values, got {len(values)}")
    array = np.array(values, dtype=float)
    if not np.isfinite(array).all():
        bad = int(np.flatnonzero(~np.isfinite(array))[0])
        raise InvalidArgumentError(f"{name}[{bad}]", f"not a finite number ({array[bad]})")
    return array


def validate_samples(
    raw_samples, last_t: float | None, *, need_tau_measured: bool, need_tau_ext: bool, max_samples: int
) -> list[Sample]:
    """Checks a message's samples (objects with ``t, q, v, tau_measured, tau_ext`` sequences).

    ``last_t`` is the previous sample's time on this stream (None at its start): time must
    increase strictly. Raises InvalidArgumentError naming e.g. ``samples[3].q``; nothing of
    a message is used unless all of it is valid.
    """
    n = len(raw_samples)
    if n == 0:
        raise InvalidArgumentError("samples", "empty: a message carries at least one sample")
    if n > max_samples:
        raise InvalidArgumentError("samples", f"{n} samples in one message, the limit is {max_samples}")
    checked = []
    for i, raw in enumerate(raw_samples):
        name = f"samples[{i}]"
        t = float(raw.t)
        if not isfinite(t):
            raise InvalidArgumentError(f"{name}.t", f"not a finite number ({t})")
        if last_t is not None and t <= last_t:
            raise InvalidArgumentError(f"{name}.t", f"time went backwards or stood still ({t!r} after {last_t!r})")
        checked.append(
            Sample(
                t=t,
                q=_vector(f"{name}.q", raw.q, required=True),
                v=_vector(f"{name}.v", raw.v, required=False),
                tau_measured=_vector(f"{name}.tau_measured", raw.tau_measured, required=need_tau_measured),
                tau_ext=_vector(f"{name}.tau_ext", raw.tau_ext, required=need_tau_ext),
            )
        )
        last_t = t
    return checked
