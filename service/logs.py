"""The robot-log file format (``.npz``): load with validation, save atomically.

A robot log holds one robot's samples:

- ``t`` (N,) seconds, strictly increasing (non-uniform steps allowed);
- ``q`` (N, 7) joint positions [rad];
- ``v`` (N, 7) joint velocities [rad/s], optional (estimated from q when absent);
- ``tau_measured`` (N, 7) joint torques [N·m] in the sign of Drake's actuation
  input: at rest, τ_measured = −τ_g(q) − Jᵀ F_ext;
- ``tau_ext`` (N, 7) the robot's own external-torque estimate [N·m], optional;
- ``q_commanded`` (N, 7) the position the robot's controller was commanded to [rad], optional: where
  it changes, a commanded motion runs (the estimator is told so, as the service is by a stream).

Other keys (a simulator's ground truth, labels) are kept as they are.
"""

import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from digitact.service.atomic_files import write_atomically
from digitact.service.models import NUM_JOINTS
from digitact.service.samples import SampleBatch

__all__ = [
    "JOINT_KEYS",
    "NpzFileError",
    "RobotLog",
    "RobotLogError",
    "load_robot_log",
    "read_npz",
    "save_npz_atomic",
    "validate_robot_log",
]

JOINT_KEYS = ("q", "v", "tau_measured", "tau_ext", "q_commanded")
OPTIONAL_KEYS = ("v", "tau_ext", "q_commanded")


ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip with members, an empty zip
# What a file that is not a zip most often is, by its first bytes: said in the error.
OTHER_FORMATS = (
    (b"\x93NUMPY", "a single-array .npy file (np.save); an .npz holds named arrays (np.savez)"),
    (b"\x89PNG", "a PNG image"),
    (b"%PDF", "a PDF document"),
    (b"\x89HDF", "an HDF5 file"),
    (b"MATLAB", "a MATLAB .mat file"),
)


class NpzFileError(ValueError):
    """A file that is not a readable .npz of plain arrays; the message starts with the file's name."""


class RobotLogError(ValueError):
    """A robot log that cannot be used; ``key`` names the offending entry (None: the file itself)."""

    def __init__(self, key: str | None, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"key '{key}': {problem}" if key else problem)


@dataclass(frozen=True)
class RobotLog:
    """A validated robot log (see the module docstring for the keys)."""

    t: np.ndarray
    q: np.ndarray
    tau_measured: np.ndarray | None
    v: np.ndarray | None = None
    tau_ext: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    q_commanded: np.ndarray | None = None

    @property
    def num_samples(self) -> int:
        """N, the number of samples."""
        return int(self.t.shape[0])

    def batch(self) -> SampleBatch:
        """The whole log as one SampleBatch (views of its arrays), what the chain's stages take."""
        return SampleBatch(self.t, self.q, self.v, self.tau_measured, self.tau_ext, self.q_commanded)

    def batches(self):
        """The log as the chain reads it offline: here one SampleBatch, the whole log (``HintedLog``
        cuts it where a commanded motion starts or ends)."""
        yield self.batch()

    def arrays(self) -> dict[str, np.ndarray]:
        """Every entry as a dict, ready for ``save_npz_atomic``."""
        out = {"t": self.t, "q": self.q}
        for key in ("tau_measured", "v", "tau_ext", "q_commanded"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        out.update(self.extras)
        return out


def _check_finite(key: str, array: np.ndarray) -> None:
    bad = ~np.isfinite(array)
    if bad.any():
        index = np.argwhere(bad)[0]
        where = f"sample {index[0]}" + (f", joint {index[1] + 1}" if array.ndim == 2 else "")
        raise RobotLogError(key, f"holds {int(bad.sum())} NaN/Inf value(s), the first at {where}")


def _as_float_array(key: str, value) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise RobotLogError(key, f"must hold numbers, got dtype {array.dtype}")
    return array.astype(float, copy=False)


def validate_robot_log(arrays: Mapping[str, np.ndarray], *, require_tau_measured: bool = True) -> RobotLog:
    """A RobotLog from raw arrays, or RobotLogError naming the first bad key and its problem.

    ``require_tau_measured=False`` accepts logs carrying only the robot's own
    ``tau_ext`` (for passthrough estimation).
    """
    if "t" not in arrays:
        raise RobotLogError("t", "missing (sample times in seconds)")
    t = _as_float_array("t", arrays["t"])
    if t.ndim != 1:
        raise RobotLogError("t", f"expected shape (N,), got {t.shape}")
    if t.shape[0] < 2:
        raise RobotLogError("t", f"needs at least 2 samples, got {t.shape[0]}")
    _check_finite("t", t)
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.argmax(steps <= 0)) + 1
        raise RobotLogError(
            "t", f"must be strictly increasing; sample {k} ({float(t[k])!r} s) follows {float(t[k - 1])!r} s"
        )
    n = t.shape[0]
    required = ["q", "tau_measured"] if require_tau_measured else ["q"]
    joint_arrays: dict[str, np.ndarray | None] = {}
    for key in JOINT_KEYS:
        if key not in arrays:
            if key in required:
                raise RobotLogError(key, f"missing (expected shape (N, {NUM_JOINTS}))")
            joint_arrays[key] = None
            continue
        array = _as_float_array(key, arrays[key])
        if array.ndim != 2 or array.shape[0] != n:
            raise RobotLogError(key, f"expected shape ({n}, {NUM_JOINTS}) to match t, got {array.shape}")
        if array.shape[1] != NUM_JOINTS:
            raise RobotLogError(key, f"has {array.shape[1]} joints, expected {NUM_JOINTS}")
        _check_finite(key, array)
        joint_arrays[key] = array
    if not require_tau_measured and joint_arrays["tau_measured"] is None and joint_arrays["tau_ext"] is None:
        raise RobotLogError("tau_ext", "missing, and so is tau_measured: one of them is needed")
    extras = {key: np.asarray(value) for key, value in arrays.items() if key != "t" and key not in JOINT_KEYS}
    return RobotLog(
        t=t,
        q=joint_arrays["q"],
        tau_measured=joint_arrays["tau_measured"],
        v=joint_arrays["v"],
        tau_ext=joint_arrays["tau_ext"],
        extras=extras,
        q_commanded=joint_arrays["q_commanded"],
    )


def _not_a_zip(head: bytes) -> str:
    """Why a file starting with ``head`` is no .npz, in words (its format when it is a known one)."""
    if not head:
        return "the file is empty"
    for magic, what in OTHER_FORMATS:
        if head.startswith(magic):
            return f"it is {what}"
    if all(32 <= byte < 127 or byte in b"\t\r\n" for byte in head):
        return "it is text"
    return f"it starts with 0x{head[:8].hex()}"


def _unreadable(error: Exception) -> str:
    """A numpy/zipfile error as the reason a zip's arrays cannot be read, without numpy's advice."""
    text = str(error)
    if "allow_pickle" in text or "pickled" in text:
        # numpy suggests loading it unsafely; a log or dataset is data and is never unpickled.
        return "it holds Python objects (pickled), which are never loaded: save plain numeric or string arrays"
    return " ".join(f"{type(error).__name__}: {text}".split()) if text else type(error).__name__


def read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every array of an .npz file; NpzFileError (naming the file once, saying what it is instead) for a
    missing file, a folder, a file that is not a zip, a damaged one or one holding pickled objects."""
    path = Path(path)
    if path.is_dir():
        raise NpzFileError(f"{path}: is a folder, not an .npz file")
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except FileNotFoundError:
        raise NpzFileError(f"{path}: no such file") from None
    except OSError as error:
        raise NpzFileError(f"{path}: cannot be read ({error.strerror})") from error
    if not head.startswith(ZIP_MAGIC):
        raise NpzFileError(f"{path}: not an .npz (zip) file: {_not_a_zip(head)}")
    try:
        # allow_pickle=False: a log or a dataset is data; it must never run code.
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as error:
        raise NpzFileError(f"{path}: not a readable .npz file ({_unreadable(error)})") from error


def load_robot_log(path: str | os.PathLike, *, require_tau_measured: bool = True) -> RobotLog:
    """Reads and validates a robot log; RobotLogError on a missing, unreadable or malformed file."""
    try:
        arrays = read_npz(path)
    except NpzFileError as error:
        raise RobotLogError(None, str(error)) from error
    return validate_robot_log(arrays, require_tau_measured=require_tau_measured)


def save_npz_atomic(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> Path:
    """Writes ``arrays`` to ``path`` (.npz) so that readers see the old file or the whole new one, never a part."""
    converted = {key: np.asarray(value) for key, value in arrays.items()}
    return write_atomically(path, lambda handle: np.savez(handle, **converted))
