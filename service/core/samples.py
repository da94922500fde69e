"""Checks of one robot-state message before any of it reaches the estimator; errors name the field.

A message's samples are checked and converted together, as (n, 7) arrays: one
conversion per message, not per sample, on the path every robot sample takes.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import field as dataclass_field

import numpy as np

from digitact.service.compiled import compiled, warms_up
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.samples import SampleBatch

__all__ = ["PhysicalRanges", "SampleBatch", "channel_range", "check_channels", "validate_block", "validate_samples"]

JOINT_MARGIN_RAD = 0.2
"""How far past a joint's limit a reading may lie (calibration, a sensor's overshoot) [rad]."""
VELOCITY_FACTOR = 3.0
"""Joint speeds up to this many times the model's velocity limit are accepted."""
EFFORT_FACTOR = 3.0
"""Joint torques up to this many times the model's effort limit are accepted (a collision's peak)."""
MAX_ABS_TIME_S = 1e10
"""Sample times beyond ±this are refused [s] (Unix time is 1.7e9 s; beyond, steps lose precision)."""
MIN_STEP_S = 1e-7
"""The shortest step between samples [s]: the chain divides by it (10 MHz is no robot's rate)."""
_LARGEST = np.finfo(float).max

# (name, i, j) -> the path of field ``name`` at sample i, joint j (``samples[i].q[j]`` or ``block.q[i*7+j]``).
FieldAt = Callable[[str, int, int], str]


@dataclass(frozen=True)
class PhysicalRanges:
    """What a real arm can report, per joint [rad, rad/s, N·m]; inf where the model gives no limit."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    v_limit: np.ndarray
    tau_limit: np.ndarray
    _bounds: dict = dataclass_field(default_factory=dict, init=False, repr=False, compare=False)

    @staticmethod
    def from_model(model: RobotModel) -> "PhysicalRanges":
        """Ranges from ``model``'s joint limits: position ± JOINT_MARGIN_RAD, velocity and effort × their factors."""
        return PhysicalRanges(
            q_lower=np.asarray(model.position_lower, float) - JOINT_MARGIN_RAD,
            q_upper=np.asarray(model.position_upper, float) + JOINT_MARGIN_RAD,
            v_limit=_positive_or_inf(model.plant.GetVelocityUpperLimits()) * VELOCITY_FACTOR,
            tau_limit=_positive_or_inf(model.effort_limits) * EFFORT_FACTOR,
        )

    def fields(self) -> dict[str, tuple[np.ndarray, np.ndarray, str, str]]:
        """{field: (lower, upper, unit, where the range comes from)} for every joint vector a sample carries."""
        tau = (-self.tau_limit, self.tau_limit, "N·m", f"{EFFORT_FACTOR:g} × the effort limit")
        position = (self.q_lower, self.q_upper, "rad", f"joint limit ± {JOINT_MARGIN_RAD:g}")
        return {
            "q": position,
            "q_commanded": position,
            "v": (-self.v_limit, self.v_limit, "rad/s", f"{VELOCITY_FACTOR:g} × the velocity limit"),
            "tau_measured": tau,
            "tau_ext": tau,
        }

    def check(self, batch: "SampleBatch", field_at: FieldAt) -> None:
        """InvalidArgumentError naming the first value of ``batch`` outside its range: field, value and range."""
        for name, (lower, upper, unit, why) in self.fields().items():
            values = getattr(batch, name)
            if values is not None:
                _within(values, lower, upper, lambda i, j, name=name: field_at(name, i, j), unit, why)

    def block_bounds(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) as (len(names), 1, 7) arrays for the block fields ``names`` (``validate_block``'s
        one comparison), infinite bounds as ±the largest float so that ±inf and NaN values fail them."""
        found = self._bounds.get(names)
        if found is None:
            fields, shape = self.fields(), (len(names), 1, NUM_JOINTS)
            lower, upper = (
                np.clip(np.array([fields[name][side] for name in names]).reshape(shape), -_LARGEST, _LARGEST)
                for side in (0, 1)
            )
            found = self._bounds[names] = (lower, upper)
        return found


def _positive_or_inf(limits) -> np.ndarray:
    """Limits as an array, a missing one (0, negative or not finite) as unbounded."""
    limits = np.asarray(limits, float)
    return np.where(np.isfinite(limits) & (limits > 0), limits, np.inf)


def _within(values: np.ndarray, lower: np.ndarray, upper: np.ndarray, field_at, unit: str, why: str) -> None:
    """Raises for the first value of ``values`` (n, 7) outside [lower, upper] (per joint, (7,) each);
    ``field_at(i, j)`` names sample i, joint j; ``why`` says where the range comes from."""
    outside = (values < lower) | (values > upper)
    if outside.any():
        i, j = (int(x) for x in np.argwhere(outside)[0])
        value, bounds = f"{values[i, j]:.4g} {unit}", f"[{lower[j]:.3g}, {upper[j]:.3g}] {unit}"
        raise InvalidArgumentError(field_at(i, j), f"{value} is outside {bounds} ({why})")


def _vectors(raw_samples, name: str, *, required: bool, field: str = "samples") -> np.ndarray | None:
    """The field ``name`` of every sample as (n, 7), or None when no sample has it."""
    # An object without the field (a caller's own sample type) has none of it, as an empty one.
    lengths = [len(getattr(sample, name, ())) for sample in raw_samples]
    if not any(lengths):
        if required:
            raise InvalidArgumentError(f"{field}[0].{name}", f"required, expected {NUM_JOINTS} values, got none")
        return None
    for i, length in enumerate(lengths):
        if length != NUM_JOINTS:
            problem = "missing while other samples of the message have it" if length == 0 else "wrong length"
            raise InvalidArgumentError(
                f"{field}[{i}].{name}", f"expected {NUM_JOINTS} values, got {length} ({problem})"
            )
    # list() first: numpy reads a protobuf repeated field element by element, twice as slowly.
    array = np.array([list(getattr(sample, name)) for sample in raw_samples], dtype=float)
    return _finite(array, lambda i, j: (f"{field}[{i}].{name}[{j}]", f"not a finite number ({array[i, j]})"))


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
    far = np.abs(t) >= MAX_ABS_TIME_S
    if far.any():
        i = int(np.flatnonzero(far)[0])
        raise InvalidArgumentError(field(i), f"{t[i]:.4g} s is outside (-{MAX_ABS_TIME_S:g}, {MAX_ABS_TIME_S:g}) s")
    previous = np.concatenate([[-np.inf if last_t is None else last_t], t[:-1]])
    step = t - previous
    backwards = step <= 0
    if backwards.any():
        i = int(np.flatnonzero(backwards)[0])
        raise InvalidArgumentError(
            field(i), f"time went backwards or stood still ({float(t[i])!r} after {float(previous[i])!r})"
        )
    short = step < MIN_STEP_S
    if short.any():
        i = int(np.flatnonzero(short)[0])
        raise InvalidArgumentError(
            field(i), f"a step of {step[i]:.3g} s after {float(previous[i])!r} is below {MIN_STEP_S:g} s (the shortest)"
        )
    return t


def validate_samples(
    raw_samples,
    last_t: float | None,
    *,
    need_tau_measured: bool,
    need_tau_ext: bool,
    max_samples: int,
    ranges: PhysicalRanges | None = None,
    field: str = "samples",
) -> SampleBatch:
    """Checks a message's samples (objects with ``t, q, v, tau_measured, tau_ext, q_commanded`` sequences).

    ``last_t`` is the previous sample's time on this stream (None at its start): time must
    increase strictly. A message gives an optional vector for all its samples or for none.
    Raises InvalidArgumentError naming e.g. ``samples[3].q`` (``field`` is the list's path: the
    API's is ``samples.samples``); nothing of a message is used unless all of it is valid. With
    ``ranges``, values a real arm cannot report are refused too.
    """
    n = len(raw_samples)
    if n == 0:
        raise InvalidArgumentError(field, "empty: a message carries at least one sample")
    if n > max_samples:
        raise InvalidArgumentError(field, f"{n} samples in one message, the limit is {max_samples}")
    t = _times([sample.t for sample in raw_samples], last_t, lambda i: f"{field}[{i}].t")
    batch = SampleBatch(
        t=t,
        q=_vectors(raw_samples, "q", required=True, field=field),
        v=_vectors(raw_samples, "v", required=False, field=field),
        tau_measured=_vectors(raw_samples, "tau_measured", required=need_tau_measured, field=field),
        tau_ext=_vectors(raw_samples, "tau_ext", required=need_tau_ext, field=field),
        q_commanded=_vectors(raw_samples, "q_commanded", required=False, field=field),
    )
    if ranges is not None:
        ranges.check(batch, lambda name, i, j: f"{field}[{i}].{name}[{j}]")
    return batch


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
    block,
    last_t: float | None,
    *,
    need_tau_measured: bool,
    need_tau_ext: bool,
    max_samples: int,
    ranges: PhysicalRanges | None = None,
) -> SampleBatch:
    """Checks a columnar block of samples (``t`` (n,), joint vectors flattened n × 7), as validate_samples."""
    n = len(block.t)
    if n == 0:
        raise InvalidArgumentError("block.t", "empty: a block carries at least one sample")
    if n > max_samples:
        raise InvalidArgumentError("block.t", f"{n} samples in one message, the limit is {max_samples}")
    accepted = _accepted_block(block, n, last_t, need_tau_measured, need_tau_ext, ranges)
    if accepted is not None:
        return accepted
    # Something is wrong: the field by field checks below find the first bad value and name it.
    t = _times(list(block.t), last_t, lambda i: f"block.t[{i}]")
    batch = SampleBatch(
        t=t,
        q=_block_vectors(block, "q", n, required=True),
        v=_block_vectors(block, "v", n, required=False),
        tau_measured=_block_vectors(block, "tau_measured", n, required=need_tau_measured),
        tau_ext=_block_vectors(block, "tau_ext", n, required=need_tau_ext),
        q_commanded=_block_vectors(block, "q_commanded", n, required=False),
    )
    if ranges is not None:
        ranges.check(batch, lambda name, i, j: f"block.{name}[{i * NUM_JOINTS + j}]")
    return batch


def _accepted_block(
    block, n: int, last_t: float | None, need_tau_measured: bool, need_tau_ext: bool, ranges: PhysicalRanges | None
) -> SampleBatch | None:
    """The block as a SampleBatch when every check of ``validate_block`` passes, else None (without saying
    why). The fast path every good message takes: the packed doubles read straight from the block's wire
    form, the joint vectors held against every bound at once (a bound of ±the largest float refuses ±inf
    and NaN too)."""
    packed = _packed_doubles(block)
    if packed is None:
        return None
    t = packed.pop("t")
    if "q" not in packed or (need_tau_measured and "tau_measured" not in packed):
        return None
    if need_tau_ext and "tau_ext" not in packed:
        return None
    size = n * NUM_JOINTS
    if any(values.size != size for values in packed.values()):
        return None
    present = tuple(packed)
    lower, upper = _block_bounds(ranges, present)
    joined = np.concatenate(tuple(packed.values())).reshape(len(present), n, NUM_JOINTS)
    if not block_within(t, math.nan if last_t is None else last_t, joined, lower, upper):
        return None
    return SampleBatch(t=t, **{name: values.reshape(n, NUM_JOINTS) for name, values in packed.items()})


def _block_within_numpy(t: np.ndarray, last_t: float, joined: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """``block_within`` in numpy (the compiled loops off)."""
    step_ok = math.isnan(last_t) or t[0] - last_t >= MIN_STEP_S
    if not (step_ok and np.abs(t).max() < MAX_ABS_TIME_S and (t.size == 1 or np.diff(t).min() >= MIN_STEP_S)):
        return False  # NaN fails every comparison here too
    return bool(((joined >= lower) & (joined <= upper)).all())


@compiled(
    "boolean(float64[:], float64, float64[:, :, :], float64[:, :, :], float64[:, :, :])", fallback=_block_within_numpy
)
def block_within(t: np.ndarray, last_t: float, joined: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether a block passes every check of its values at once: times within ±``MAX_ABS_TIME_S``, each
    at least ``MIN_STEP_S`` after the one before (``last_t``, NaN for none, before the first), and every
    value of ``joined`` (fields, n, 7) within its field's and joint's [lower, upper] (fields, 1, 7). NaN
    fails every comparison. One compiled pass instead of eight numpy calls on a message's small arrays."""
    for i in range(t.shape[0]):
        if not (-MAX_ABS_TIME_S < t[i] < MAX_ABS_TIME_S):
            return False
        previous = t[i - 1] if i > 0 else last_t
        if (i > 0 or last_t == last_t) and not (t[i] - previous >= MIN_STEP_S):
            return False
    for f in range(joined.shape[0]):
        for k in range(joined.shape[1]):
            for j in range(joined.shape[2]):
                value = joined[f, k, j]
                if not (lower[f, 0, j] <= value <= upper[f, 0, j]):
                    return False
    return True


@warms_up
def _warm_up_block_within() -> None:
    block_within(
        np.zeros(1), math.nan, np.zeros((1, 1, NUM_JOINTS)), np.zeros((1, 1, NUM_JOINTS)), np.ones((1, 1, NUM_JOINTS))
    )


_PACKED_FIELD_NAMES = {1: "t", 2: "q", 3: "v", 4: "tau_measured", 5: "tau_ext", 6: "q_commanded"}
"""SampleBlock's field numbers: each a packed ``repeated double`` (length-delimited, wire type 2)."""


def _packed_doubles(block) -> dict[str, np.ndarray] | None:
    """{field name: (m,) float64} of the block's non-empty fields, read from its wire form (re-serialized
    here, so always packed, in field order) without a Python float per value; None when the wire form
    holds anything else (an unknown field), which the field by field path then reads."""
    data = bytearray(block.SerializeToString())  # writable, so the arrays over it are too
    out: dict[str, np.ndarray] = {}
    pos, end = 0, len(data)
    while pos < end:
        tag = data[pos]
        name = _PACKED_FIELD_NAMES.get(tag >> 3)
        if name is None or tag & 0x7 != 2:
            return None
        pos += 1
        length, shift = 0, 0
        while True:  # the payload's length, a varint
            byte = data[pos]
            pos += 1
            length |= (byte & 0x7F) << shift
            if byte < 0x80:
                break
            shift += 7
        if length % 8 or pos + length > end:
            return None
        out[name] = np.frombuffer(data, "<f8", length // 8, pos)
        pos += length
    return out if "t" in out else None


_UNBOUNDED: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}


def _block_bounds(ranges: PhysicalRanges | None, present: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper), (k, 1, 7) for the ``present`` fields; infinite bounds as ±the largest float."""
    if ranges is not None:
        return ranges.block_bounds(present)
    found = _UNBOUNDED.get(present)
    if found is None:
        lower = np.full((len(present), 1, NUM_JOINTS), -_LARGEST)
        found = _UNBOUNDED[present] = (lower, -lower)
    return found


FORCE_LIMIT_N = 1e4
"""A Classify series' force channels (Fx, Fy, Fz) beyond ±this are refused [N]: no hand, no arm."""
MOMENT_LIMIT_NM = 1e3
"""A Classify series' moment channels (Mx, My, Mz) beyond ±this are refused [N·m]."""


def channel_range(name: str, ranges: PhysicalRanges) -> tuple[float, str, str] | None:
    """(bound, unit, why) for a Classify channel by name (``tau1``..``tau7``, ``Fx``..``Mz``); None if unknown."""
    if name in ("Fx", "Fy", "Fz"):
        return FORCE_LIMIT_N, "N", "a force on the pad"
    if name in ("Mx", "My", "Mz"):
        return MOMENT_LIMIT_NM, "N·m", "a moment on the pad"
    if name.startswith("tau") and name[3:].isdigit() and 1 <= int(name[3:]) <= NUM_JOINTS:
        return float(ranges.tau_limit[int(name[3:]) - 1]), "N·m", f"{EFFORT_FACTOR:g} × the effort limit"
    return None


def check_channels(values: np.ndarray, channels: list[str], columns: list[int], ranges: PhysicalRanges) -> None:
    """InvalidArgumentError for the first value of ``values`` (n, c) outside its channel's range, looking
    at the ``columns`` the model reads; the field is its index in the request's row-major ``values``."""
    for column in columns:
        found = channel_range(channels[column], ranges)
        if found is None:
            continue
        bound, unit, why = found
        outside = np.flatnonzero(np.abs(values[:, column]) > bound)
        if outside.size:
            i = int(outside[0])
            raise InvalidArgumentError(
                f"values[{i * len(channels) + column}]",
                f"{values[i, column]:.4g} {unit} (sample {i}, {channels[column]}) is outside "
                f"[{-bound:.3g}, {bound:.3g}] {unit} ({why})",
            )
