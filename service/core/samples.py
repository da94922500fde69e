"""Checks of one robot-state message before any of it reaches the estimator; errors name the field.

A message's samples are checked and converted together, as (n, 7) arrays: one
conversion per message, not per sample, on the path every robot sample takes.
"""

from dataclasses import dataclass

import numpy as np

from digitact.service.core.errors import InvalidArgumentError
from digitact.service.models import NUM_JOINTS

__all__ = ["SampleBatch", "validate_block", "validate_samples"]


@dataclass(frozen=True, slots=True)
class SampleBatch:
    """One checked message: t (n,), q (n, 7); v, tau_measured, tau_ext (n, 7) or None (not sent)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    tau_measured: np.ndarray | None
    tau_ext: np.ndarray | None

    def __len__(self) -> int:
        return self.t.shape[0]

    def rows(self):
        """(t, q, v, tau_measured, tau_ext) per sample, the optional ones None when not sent."""
        v, tau, tau_ext = self.v, self.tau_measured, self.tau_ext
        for k, t in enumerate(self.t.tolist()):
            yield (
                t,
                self.q[k],
                None if v is None else v[k],
                None if tau is None else tau[k],
                None if tau_ext is None else tau_ext[k],
            )


def _vectors(raw_samples, name: str, *, required: bool) -> np.ndarray | None:
    """The field ``name`` of every sample as (n, 7), or None when no sample has it."""
    lengths = [len(getattr(sample, name)) for sample in raw_samples]
    if not any(lengths):
        if required:
            raise InvalidArgumentError(f"samples[0].{name}", f"required, expected {NUM_JOINTS} values, got none")
        return None
    for i, length in enumerate(lengths):
        if length != NUM_JOINTS:
            problem = "missing while other samples of the message have it" if length == 0 else "wrong length"
            raise InvalidArgumentError(
                f"samples[{i}].{name}", f"expected {NUM_JOINTS} values, got {length} ({problem})"
            )
    # list() first: numpy reads a protobuf repeated field element by element, twice as slowly.
    array = np.array([list(getattr(sample, name)) for sample in raw_samples], dtype=float)
    return _finite(array, lambda i, j: (f"samples[{i}].{name}[{j}]", f"not a finite number ({array[i, j]})"))


def _finite(array: np.ndarray, error_at) -> np.ndarray:
    """``array`` (n, 7) if all finite; else InvalidArgumentError(*error_at(i, j)) for the first bad value."""
    finite = np.isfinite(array)
    if not finite.all():
        i, j = (int(x) for x in np.argwhere(~finite)[0])
        raise InvalidArgumentError(*error_at(i, j))
    return array


def _times(values, last_t: float | None, field) -> np.ndarray:
    """Sample times as an array, finite and strictly increasing after ``last_t``; ``field(i)`` names sample i."""
    t = np.array(values, dtype=float)
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InvalidArgumentError(field(i), f"not a finite number ({t[i]})")
    previous = np.concatenate([[-np.inf if last_t is None else last_t], t[:-1]])
    backwards = t <= previous
    if backwards.any():
        i = int(np.flatnonzero(backwards)[0])
        raise InvalidArgumentError(field(i), f"time went backwards or stood still ({t[i]!r} after {previous[i]!r})")
    return t


def validate_samples(
    raw_samples, last_t: float | None, *, need_tau_measured: bool, need_tau_ext: bool, max_samples: int
) -> SampleBatch:
    """Checks a message's samples (objects with ``t, q, v, tau_measured, tau_ext`` sequences).

    ``last_t`` is the previous sample's time on this stream (None at its start): time must
    increase strictly. A message gives an optional vector for all its samples or for none.
    Raises InvalidArgumentError naming e.g. ``samples[3].q``; nothing of a message is used
    unless all of it is valid.
    """
    n = len(raw_samples)
    if n == 0:
        raise InvalidArgumentError("samples", "empty: a message carries at least one sample")
    if n > max_samples:
        raise InvalidArgumentError("samples", f"{n} samples in one message, the limit is {max_samples}")
    t = _times([sample.t for sample in raw_samples], last_t, lambda i: f"samples[{i}].t")
    return SampleBatch(
        t=t,
        q=_vectors(raw_samples, "q", required=True),
        v=_vectors(raw_samples, "v", required=False),
        tau_measured=_vectors(raw_samples, "tau_measured", required=need_tau_measured),
        tau_ext=_vectors(raw_samples, "tau_ext", required=need_tau_ext),
    )


def _block_vectors(block, name: str, n: int, *, required: bool) -> np.ndarray | None:
    values = getattr(block, name)
    if len(values) == 0:
        if required:
            raise InvalidArgumentError(f"block.{name}", f"required, expected {n} x {NUM_JOINTS} values, got none")
        return None
    if len(values) != n * NUM_JOINTS:
        raise InvalidArgumentError(
            f"block.{name}", f"{len(values)} values for {n} samples, expected {n} x {NUM_JOINTS} = {n * NUM_JOINTS}"
        )
    array = np.array(list(values), dtype=float).reshape(n, NUM_JOINTS)
    return _finite(
        array, lambda i, j: (f"block.{name}[{i * NUM_JOINTS + j}]", f"not a finite number (sample {i}, joint {j + 1})")
    )


def validate_block(
    block, last_t: float | None, *, need_tau_measured: bool, need_tau_ext: bool, max_samples: int
) -> SampleBatch:
    """Checks a columnar block of samples (``t`` (n,), joint vectors flattened n × 7), as validate_samples."""
    n = len(block.t)
    if n == 0:
        raise InvalidArgumentError("block.t", "empty: a block carries at least one sample")
    if n > max_samples:
        raise InvalidArgumentError("block.t", f"{n} samples in one message, the limit is {max_samples}")
    t = _times(list(block.t), last_t, lambda i: f"block.t[{i}]")
    return SampleBatch(
        t=t,
        q=_block_vectors(block, "q", n, required=True),
        v=_block_vectors(block, "v", n, required=False),
        tau_measured=_block_vectors(block, "tau_measured", n, required=need_tau_measured),
        tau_ext=_block_vectors(block, "tau_ext", n, required=need_tau_ext),
    )
