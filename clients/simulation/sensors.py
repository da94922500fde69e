"""What a real robot's sensors would make of the simulated signals.

``SensorModel.apply`` takes a clean log at the physics rate (1 kHz) and
returns what a robot would stream: samples at the sensor rate with timing
jitter and occasional drops, joint torques with white noise, an offset that
changes between touches and between poses and drifts slowly, quantization,
positions with encoder resolution, and optionally the vendor's own τ_ext.
Ground-truth keys ride along, sampled at the same instants.
"""

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from digitact.service.models import NUM_JOINTS

__all__ = ["SensorConfig", "SensorModel"]

JOINT_KEYS = ("q", "v", "tau_measured", "tau_ext")


@dataclass
class SensorConfig:
    """Sensor properties; defaults and why."""

    rate_hz: float = 500.0
    """Sample rate [Hz]. 500 Hz: a common streaming rate for torque-sensing arms (KUKA's
    Sunrise/KST streams, as in the paper, run below FRI's 1 kHz); anything from 100 Hz to 1 kHz."""
    jitter_s: float = 0.0002
    """Std of the sampling instants' jitter [s] (a non-real-time host polling the controller); the
    timestamps are the true instants, so steps are non-uniform but honest."""
    drop_probability: float = 0.002
    """Chance that a sample never arrives (network, busy host)."""
    torque_noise_nm: float = 0.05
    """Std of white torque noise per joint [N·m]: the order of the iiwa's torque sensor resolution."""
    offset_pose_nm: float = 0.3
    """Std of each joint's torque offset, drawn anew for every pose [N·m]: model error, which the
    paper saw change with the pose."""
    offset_touch_nm: float = 0.05
    """Std of the change of that offset between touches [N·m] (gear hysteresis after a contact)."""
    drift_nm: float = 0.03
    """Amplitude of the slow drift of the offset [N·m] (thermal)."""
    drift_period_s: float = 120.0
    """Period of that drift [s]."""
    torque_quantum_nm: float = 0.01
    """Torque resolution [N·m]."""
    position_quantum_rad: float = 1e-6
    """Encoder resolution [rad]."""
    velocity: bool = True
    """Stream v (False: like KUKA FRI, positions only)."""
    vendor_tau_ext: bool = False
    """Add the controller's own external-torque estimate ``tau_ext``: the true τ_ext plus its own
    offset (std 0.2 N·m) and noise (0.05 N·m), as a vendor's model-based estimate has."""


class SensorModel:
    """Applies a SensorConfig with a seeded generator (same seed, same stream)."""

    def __init__(self, config: SensorConfig | None = None, *, seed: int = 0) -> None:
        self.config = config or SensorConfig()
        if not 100.0 <= self.config.rate_hz <= 1000.0:
            raise ValueError(f"rate_hz must be within 100..1000 Hz, got {self.config.rate_hz}")
        self._rng = np.random.default_rng(seed)

    def apply(
        self, clean: dict[str, np.ndarray], *, touches_s: np.ndarray | None = None, tau_ext_true=None
    ) -> dict[str, np.ndarray]:
        """The streamed log from a clean one (``t`` and (N, …) arrays at the physics rate).

        ``touches_s`` (m, 2): [start, end] of each touch; the offset moves in the pause between
        two touches. ``tau_ext_true`` (N, 7): the true external torque, for the vendor channel.
        """
        config, rng = self.config, self._rng
        t_clean = clean["t"]
        nominal = np.arange(t_clean[0], t_clean[-1], 1.0 / config.rate_hz)
        t = nominal + rng.normal(0.0, config.jitter_s, size=nominal.size)
        t = np.clip(t, t_clean[0], t_clean[-1])
        keep = rng.random(t.size) >= config.drop_probability
        t = np.sort(t[keep])
        t = t[np.r_[True, np.diff(t) > 1e-6]]  # jitter may not reorder or repeat samples
        # The controller samples at its own (jittery) instants and stamps them truly: the joint signals
        # are interpolated there; the ground truth is the physics step in progress.
        index = np.clip(np.searchsorted(t_clean, t, side="right") - 1, 0, t_clean.size - 1)
        out = {"t": t}
        for key, value in clean.items():
            if key == "t" or key == "tau_ext":
                continue
            if key in JOINT_KEYS:
                out[key] = np.stack([np.interp(t, t_clean, value[:, j]) for j in range(value.shape[1])], axis=1)
            else:
                out[key] = value[index]
        offset = self._offset(t, touches_s)
        noise = rng.normal(0.0, config.torque_noise_nm, size=(t.size, NUM_JOINTS))
        out["tau_measured"] = _quantize(out["tau_measured"] + offset + noise, config.torque_quantum_nm)
        out["q"] = _quantize(out["q"], config.position_quantum_rad)
        if not config.velocity:
            out.pop("v", None)
        if config.vendor_tau_ext:
            if tau_ext_true is None:
                raise ValueError("vendor_tau_ext needs the true external torque")
            bias = rng.normal(0.0, 0.2, size=NUM_JOINTS)
            out["tau_ext"] = _quantize(
                tau_ext_true[index] + bias + rng.normal(0.0, 0.05, size=(t.size, NUM_JOINTS)),
                config.torque_quantum_nm,
            )
        out["sensor_offset_true"] = offset
        return out

    def _offset(self, t: np.ndarray, touches_s: np.ndarray | None) -> np.ndarray:
        """Per-joint torque offset over time: a pose offset, a change between touches, a slow drift."""
        config, rng = self.config, self._rng
        offset = np.tile(rng.normal(0.0, config.offset_pose_nm, size=NUM_JOINTS), (t.size, 1))
        if touches_s is not None and len(touches_s) > 1:
            touches = np.asarray(touches_s, float)
            touches = touches[np.argsort(touches[:, 0])]
            for (_, end), (start, _) in pairwise(touches):
                # The offset settles to its new value over the middle half of the pause.
                middle, length = 0.5 * (end + start), 0.5 * max(start - end, 0.0)
                if length <= 0.0:
                    continue
                ramp = np.clip((t - (middle - 0.5 * length)) / length, 0.0, 1.0)
                offset += ramp[:, None] * rng.normal(0.0, config.offset_touch_nm, size=NUM_JOINTS)
        phase = rng.uniform(0.0, 2 * np.pi, size=NUM_JOINTS)
        offset += config.drift_nm * np.sin(2 * np.pi * t[:, None] / config.drift_period_s + phase)
        return offset


def _quantize(x: np.ndarray, quantum: float) -> np.ndarray:
    return np.round(x / quantum) * quantum if quantum > 0 else x
