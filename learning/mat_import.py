"""Importer for the published pHRI-DIGI-TACT recordings (MATLAB .mat, v5 or v7.3/HDF5).

The files' exact variable layout is not known here, so the importer looks:
it lists every variable, finds the series (a 3-D numeric array with a
13- or 6-channel axis, a cell array of 2-D series, or one variable per
digit) and the labels (a vector of 0–9 / 1–10, numbers or strings, of the
right length), and resamples each series to 100 samples. When it cannot
tell, it fails with a message that lists what the file contains.

A file named ``…Reversed…`` or ``…Rotated…`` holds recordings and the paper's
augmented copies of them together; ``augmented_copies`` tells them apart, series
by series.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from digitact.learning.augmented_copies import find_augmented_copies
from digitact.service.recognition.online import CHANNEL_NAMES
from digitact.service.recognition.resampling import SEGMENT_LENGTH, resample_segment

__all__ = ["MatDataset", "MatImportError", "describe_variables", "import_mat", "read_mat_variables"]

WRENCH_NAMES = CHANNEL_NAMES[7:]
CHANNEL_COUNTS = (13, 6)


class MatImportError(ValueError):
    """A .mat file whose series or labels cannot be found; the message lists its variables."""


@dataclass(frozen=True)
class MatDataset:
    """Series found in a .mat file, resampled to (n, 100, channels), with labels."""

    X: np.ndarray
    digit: np.ndarray
    channels: tuple[str, ...]
    series_variable: str
    label_variable: str
    variant: str
    """The file's variant, from its name: ``standard``, ``reversed`` or ``rotated``."""
    case_variant: np.ndarray
    """(n,) each series' own variant (``standard``, ``reversed``, ``rot+90``, ``rot-90``, or the file's)."""
    case_angle_deg: np.ndarray
    """(n,) each series' rotation [deg] (NaN where a rotated file's series could not be placed)."""
    copies_summary: str = ""
    """How the recordings were told from the copies (empty for a standard file)."""


def read_mat_variables(path: str | Path) -> dict[str, object]:
    """Every top-level variable of a MATLAB file, v5 (scipy) or v7.3 (HDF5, h5py), as numpy values.

    Cell arrays become object arrays; character arrays become strings.
    """
    path = Path(path)
    if path.is_dir():
        raise MatImportError(f"{path}: is a folder, not a .mat file")
    if not path.is_file():
        raise MatImportError(f"{path}: no such file")
    try:
        path.open("rb").close()  # scipy and h5py hide why a file cannot be opened
    except OSError as error:
        raise MatImportError(f"{path}: cannot be read ({error.strerror})") from error
    if path.stat().st_size == 0:
        raise MatImportError(f"{path}: the file is empty")
    import h5py
    import scipy.io

    if h5py.is_hdf5(path):  # v7.3 files are HDF5 with a MATLAB header
        return _read_hdf5(path)
    try:
        data = scipy.io.loadmat(path, squeeze_me=False, chars_as_strings=True)
    except Exception as error:  # scipy raises several kinds (MatReadError, ValueError, TypeError)
        raise MatImportError(f"{path}: not a readable MATLAB file ({error})") from error
    return {key: _v5_value(value) for key, value in data.items() if not key.startswith("__")}


def _v5_value(value):
    """scipy's 1×1 struct (a record array) as a dict of its fields; other values unchanged."""
    if isinstance(value, np.ndarray) and value.dtype.names and value.size == 1:
        record = value.ravel()[0]
        return {name: _v5_value(record[name]) for name in value.dtype.names}
    return value


def _read_hdf5(path: Path) -> dict[str, object]:
    import h5py

    try:
        handle = h5py.File(path, "r")
    except OSError as error:
        raise MatImportError(f"{path}: not a readable MATLAB file ({error})") from error
    with handle:
        return {key: _hdf5_value(handle, handle[key]) for key in handle if not key.startswith("#")}


def _hdf5_value(handle, item):
    import h5py

    if isinstance(item, h5py.Group):
        return {key: _hdf5_value(handle, item[key]) for key in item}
    value = item[()]
    matlab_class = item.attrs.get("MATLAB_class", b"")
    matlab_class = matlab_class.decode() if isinstance(matlab_class, bytes) else str(matlab_class)
    if item.dtype == h5py.ref_dtype:  # a cell array: each entry references another dataset
        out = np.empty(value.shape, dtype=object)
        for index in np.ndindex(value.shape):
            out[index] = _hdf5_value(handle, handle[value[index]])
        return out.T  # MATLAB stores column-major; h5py shows it transposed
    if matlab_class == "char":
        return "".join(chr(c) for c in np.asarray(value).ravel())
    return np.asarray(value).T if np.ndim(value) >= 2 else np.asarray(value)


def describe_variables(variables: dict[str, object]) -> str:
    """One line per variable: name, type and shape (for error messages)."""
    lines = []
    for name, value in variables.items():
        if isinstance(value, np.ndarray):
            kind = "cell" if value.dtype == object else str(value.dtype)
            lines.append(f"{name}: {kind} array {value.shape}")
        elif isinstance(value, dict):
            lines.append(f"{name}: struct with fields {', '.join(value)}")
        else:
            lines.append(f"{name}: {type(value).__name__}")
    return "; ".join(lines) or "(no variables)"


def _series_readings(value) -> list[list[np.ndarray]]:
    """Every way of reading ``value`` as series, the likeliest first: a 3-D array's two non-channel
    axes can be (cases, time) or (time, cases), and the labels' length decides between them."""
    first = _series_list(value)
    if first is None:
        return []
    if isinstance(value, np.ndarray) and value.dtype != object and len(first) != first[0].shape[0]:
        return [first, list(np.stack(first).transpose(1, 0, 2))]
    return [first]


def _series_list(value) -> list[np.ndarray] | None:
    """The series held by ``value`` as (time, channels) arrays, or None if it holds none."""
    if isinstance(value, np.ndarray) and value.dtype == object:
        items = [np.asarray(item) for item in value.ravel()]
        if items and all(item.ndim == 2 and item.dtype.kind in "fiu" for item in items):
            oriented = [_orient_2d(item) for item in items]
            if all(o is not None for o in oriented) and len({o.shape[1] for o in oriented}) == 1:
                return oriented
        return None
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.ndim == 3:
        axes = [a for a in range(3) if value.shape[a] in CHANNEL_COUNTS]
        if not axes:
            return None
        # The channel axis is the 13/6 one; of the other two, the longer-varying one is time
        # when it is ~100 (the published series are resampled to 100), else the case axis is the largest.
        channel_axis = axes[0] if len(axes) == 1 else min(axes, key=lambda a: abs(value.shape[a] - 13))
        others = [a for a in range(3) if a != channel_axis]
        time_axis = min(others, key=lambda a: abs(value.shape[a] - SEGMENT_LENGTH))
        case_axis = next(a for a in others if a != time_axis)
        arranged = np.transpose(value, (case_axis, time_axis, channel_axis)).astype(float)
        return list(arranged)
    return None


def _orient_2d(item: np.ndarray) -> np.ndarray | None:
    """A series as (time, channels): the channel axis is the one of size 13 or 6."""
    if item.shape[1] in CHANNEL_COUNTS and item.shape[0] not in CHANNEL_COUNTS:
        return item.astype(float)
    if item.shape[0] in CHANNEL_COUNTS and item.shape[1] not in CHANNEL_COUNTS:
        return item.T.astype(float)
    if item.shape[1] in CHANNEL_COUNTS:
        return item.astype(float)
    return None


def _labels(value, n: int) -> np.ndarray | None:
    """Digit labels 0..9 of length n from numbers (0–9 or 1–10 with 10 meaning 0) or strings, or None."""
    array = np.asarray(value)
    if array.dtype == object:
        array = np.array([np.asarray(item).ravel()[0] if np.size(item) else "" for item in array.ravel()])
    array = array.ravel()
    if array.size != n:
        return None
    if array.dtype.kind in "US":
        try:
            array = np.array([int(str(item).strip().lower().replace("digit", "").strip("_ ")) for item in array])
        except ValueError:
            return None
    if array.dtype.kind not in "fiu" or not np.all(np.isfinite(array)) or not np.all(array == np.round(array)):
        return None
    if np.abs(array).max(initial=0) > 10:  # no digit label; also keeps the cast below in range
        return None
    array = array.astype(np.int64)
    if array.min() >= 0 and array.max() <= 9:
        return array
    if array.min() >= 1 and array.max() <= 10:
        return array % 10  # MATLAB's 1-based classes, 10 standing for the digit 0
    return None


def _digit_in_name(name: str) -> int | None:
    digits = [c for c in name if c.isdigit()]
    return int(digits[-1]) if len(digits) == 1 or (digits and name.rstrip()[-1].isdigit()) else None


def import_mat(path: str | Path) -> MatDataset:
    """Finds the series and labels in a pHRI-DIGI-TACT .mat file; MatImportError lists the file if it cannot."""
    path = Path(path)
    variables = read_mat_variables(path)
    flat = dict(variables)
    for name, value in variables.items():  # look one level into structs too
        if isinstance(value, dict):
            flat.update({f"{name}.{key}": item for key, item in value.items()})
    variant = next((v for v in ("reversed", "rotated") if v in path.stem.lower()), "standard")

    readings = {name: r for name, value in flat.items() if (r := _series_readings(value))}
    candidates = {name: r[0] for name, r in readings.items()}
    for name, series_readings in sorted(readings.items(), key=lambda item: -len(item[1][0])):
        for series in series_readings:
            for label_name, value in flat.items():
                if label_name == name:
                    continue
                labels = _labels(value, len(series))
                if labels is not None:
                    return _assemble(series, labels, name, label_name, variant)
    # One variable per digit ("digit0", "N_3", …): the name carries the label.
    per_digit = {name: s for name, s in candidates.items() if _digit_in_name(name.split(".")[-1]) is not None}
    if len(per_digit) >= 2 and len({len(s[0][0]) for s in per_digit.values()}) == 1:
        series, labels = [], []
        for name, items in per_digit.items():
            series += items
            labels += [_digit_in_name(name.split(".")[-1])] * len(items)
        return _assemble(series, np.array(labels), ",".join(per_digit), "(variable names)", variant)
    found = "series in " + ", ".join(candidates) if candidates else "no series (13 or 6 channels)"
    raise MatImportError(
        f"{path}: cannot find series with matching digit labels ({found}). The file contains: "
        f"{describe_variables(variables)}"
    )


def _assemble(series: list[np.ndarray], labels: np.ndarray, series_name: str, label_name: str, variant: str):
    short = [i for i, s in enumerate(series) if s.shape[0] < 2]
    if short:
        count = series[short[0]].shape[0]
        raise MatImportError(f"series '{series_name}': item {short[0]} has {count} sample(s), at least 2 are needed")
    bad = next((i for i, s in enumerate(series) if not np.isfinite(s).all()), None)
    if bad is not None:  # refused before resampling, which would only spread them (and warn)
        raise MatImportError(f"series '{series_name}': item {bad} holds NaN or Inf values")
    # Series of the paper's 100 samples are taken as they are; others are reduced as live touches are.
    X = np.stack(
        [
            s
            if s.shape[0] == SEGMENT_LENGTH
            else resample_segment(np.arange(s.shape[0], dtype=float), s, SEGMENT_LENGTH)
            for s in series
        ]
    )
    # Checked after the cast: values beyond float32's range (a corrupt file) would become Inf there.
    with np.errstate(over="ignore"):  # overflow becomes Inf, refused just below
        X = X.astype(np.float32)
    if not np.isfinite(X).all():
        raise MatImportError(f"series '{series_name}' holds NaN or Inf values (or values beyond ±3.4e38)")
    channels = CHANNEL_NAMES if X.shape[2] == 13 else WRENCH_NAMES
    if variant == "standard":
        case_variant, case_angle, summary = np.full(len(X), "standard"), np.zeros(len(X)), ""
    else:
        copies = find_augmented_copies(X[..., [channels.index(name) for name in WRENCH_NAMES]], variant)
        case_variant, case_angle, summary = copies.variant, copies.angle_deg, copies.summary
    return MatDataset(
        X=X,
        digit=labels,
        channels=channels,
        series_variable=series_name,
        label_variable=label_name,
        variant=variant,
        case_variant=case_variant,
        case_angle_deg=case_angle,
        copies_summary=summary,
    )
