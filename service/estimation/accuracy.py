"""How close an estimated pad contact is to a known one (simulation ground truth)."""

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["WrenchAccuracy", "wrench_accuracy"]


@dataclass(frozen=True)
class WrenchAccuracy:
    """Errors over a window of samples."""

    force_rms_error_n: float
    """RMS over samples of |F_est − F_true| [N]."""
    force_relative: float
    """force_rms_error_n / RMS of |F_true|."""
    moment_rms_error_nm: float
    """RMS over samples of |M_est − M_true| [N·m]."""
    moment_relative: float
    """moment_rms_error_nm / RMS of |M_true|."""
    touch_point_max_error_mm: float
    """Largest touch-point error where the true press exceeds the threshold [mm] (NaN: none)."""
    touch_point_rms_error_mm: float
    """RMS touch-point error there [mm]."""
    samples: int
    """Samples in the window."""

    def as_dict(self) -> dict[str, float]:
        """The figures as a plain dict (for JSON)."""
        return asdict(self)


def _rms_norm(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1)))) if len(x) else float("nan")


def wrench_accuracy(
    wrench: np.ndarray,
    contact_point: np.ndarray,
    wrench_true: np.ndarray,
    contact_point_true: np.ndarray,
    window: np.ndarray,
    *,
    press_threshold_n: float = 1.0,
) -> WrenchAccuracy:
    """Errors of ``wrench`` (N, 6) and ``contact_point`` (N, 2) against the truth, over the boolean ``window``.

    Touch points count where the true normal force |Fz| exceeds ``press_threshold_n``.
    """
    est, true = wrench[window], wrench_true[window]
    force_err, moment_err = _rms_norm(est[:, :3] - true[:, :3]), _rms_norm(est[:, 3:] - true[:, 3:])
    pressed = window & (np.abs(wrench_true[:, 2]) > press_threshold_n)
    point_err = np.linalg.norm(contact_point[pressed] - contact_point_true[pressed], axis=1) * 1e3
    # A NaN estimate where the truth is pressed counts as a miss, not as no error.
    point_err = np.where(np.isnan(point_err), np.inf, point_err)
    return WrenchAccuracy(
        force_rms_error_n=force_err,
        force_relative=force_err / _rms_norm(true[:, :3]),
        moment_rms_error_nm=moment_err,
        moment_relative=moment_err / _rms_norm(true[:, 3:]),
        touch_point_max_error_mm=float(point_err.max()) if point_err.size else float("nan"),
        touch_point_rms_error_mm=float(np.sqrt(np.mean(point_err**2))) if point_err.size else float("nan"),
        samples=int(window.sum()),
    )
