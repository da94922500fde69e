"""What a real robot's sensors would make of the simulated signals.

``SensorModel.apply`` takes a clean log at the physics rate (1 kHz; its
``tau_measured`` already link side, see ``arm.link_side_torque``) and returns
what a robot would stream: samples at the sensor rate with timing jitter and
occasional drops; joint torques with white noise, an offset that changes
between touches and between poses and drifts slowly, the gear's transmission
ripple and quantization; positions with encoder noise and resolution;
velocities exact, as a controller's noisy estimate, or absent (KUKA FRI);
and optionally the vendor's own τ_ext, low-pass filtered as lbr-stack
publishes it. Ground-truth keys ride along, sampled at the same instants.
"""

from dataclasses import dataclass, field, replace
from itertools import pairwise
from typing import Optional

import numpy as np

from digitact.service.filters import first_order_run
from digitact.service.models import NUM_JOINTS

__all__ = ["IIWA_GEAR_RATIOS", "STREAM_KINDS", "VELOCITY_KINDS", "SensorConfig", "SensorModel", "stream_sensor"]

JOINT_KEYS = ("q", "v", "tau_measured", "tau_ext")
VELOCITY_KINDS = ("exact", "noisy", "none")
# The iiwa 14's gear ratios (drake_models/iiwa14_parameters.yaml): motor turns per joint turn.
IIWA_GEAR_RATIOS = (160.0, 160.0, 160.0, 160.0, 100.0, 160.0, 160.0)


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
    position_noise_rad: float = 2e-6
    """Std of white noise on each joint position [rad]: what a real encoder stream shows beyond its
    resolution (the order seen on the iiwa's joint readings; our estimator learns it)."""
    velocity: str = "noisy"
    """What the stream carries as v: ``exact`` (the simulation's own), ``noisy`` (a controller's
    estimate, as Drake's iiwa driver sends: exact plus white noise of ``velocity_noise_rad_s``) or
    ``none`` (KUKA FRI and lbr-stack's /lbr/state send positions only)."""
    velocity_noise_rad_s: float = 5e-4
    """Std of the noise of a ``noisy`` velocity [rad/s] (a filtered finite difference of
    micro-radian encoder noise at a few hundred Hz)."""
    ripple_nm: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05])
    """Amplitude of each joint's transmission ripple [N·m]: a torque periodic in the motor angle
    (Chawda & Niemeyer 2017 saw it in the iiwa's torque readings and external-torque estimate while
    a joint moves). The amplitudes are our assumption at that scale, not a published figure; 0 for
    none. A still joint shows a constant, which the baseline removes."""
    ripple_cycles_per_motor_turn: float = 2.0
    """Ripple cycles per motor revolution (a strain-wave gear deflects twice per turn of its wave
    generator)."""
    gear_ratios: list[float] = field(default_factory=lambda: list(IIWA_GEAR_RATIOS))
    """Motor turns per joint turn, per joint: the motor angle of the ripple is gear_ratio · q."""
    vendor_tau_ext: bool = False
    """Add the controller's own external-torque estimate ``tau_ext``: the true τ_ext plus its own
    offset (std 0.2 N·m) and noise (0.05 N·m), as a vendor's model-based estimate has, low-passed
    at ``vendor_tau_ext_cutoff_hz``."""
    vendor_tau_ext_cutoff_hz: Optional[float] = 10.0  # noqa: UP045 (Drake's YAML loader needs typing.Optional)
    """First-order low-pass of that channel [Hz]: lbr-stack filters the external torque at 10 Hz
    by default (``lbr_system_config.yaml``); None for unfiltered."""

    def __post_init__(self) -> None:
        if not 100.0 <= self.rate_hz <= 1000.0:
            raise ValueError(f"rate_hz must be within 100..1000 Hz, got {self.rate_hz}")
        if self.velocity not in VELOCITY_KINDS:
            raise ValueError(f"velocity must be one of {', '.join(VELOCITY_KINDS)}; got {self.velocity!r}")
        for name in ("ripple_nm", "gear_ratios"):
            if len(getattr(self, name)) != NUM_JOINTS:
                raise ValueError(f"{name} must have {NUM_JOINTS} values, got {len(getattr(self, name))}")
        for name in ("position_noise_rad", "velocity_noise_rad_s", "torque_noise_nm", "jitter_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be ≥ 0, got {getattr(self, name)!r}")
        if self.vendor_tau_ext_cutoff_hz is not None and not self.vendor_tau_ext_cutoff_hz > 0:
            raise ValueError(f"vendor_tau_ext_cutoff_hz must be positive or None, got {self.vendor_tau_ext_cutoff_hz}")


class SensorModel:
    """Applies a SensorConfig with a seeded generator (same seed, same stream)."""

    def __init__(self, config: SensorConfig | None = None, *, seed: int = 0) -> None:
        self.config = config or SensorConfig()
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
        ripple = self._ripple(out["q"])
        out["tau_measured"] = _quantize(out["tau_measured"] + offset + ripple + noise, config.torque_quantum_nm)
        position_noise = rng.normal(0.0, config.position_noise_rad, size=out["q"].shape)
        out["q"] = _quantize(out["q"] + position_noise, config.position_quantum_rad)
        if config.velocity == "none":
            out.pop("v", None)
        elif config.velocity == "noisy" and "v" in out:
            out["v"] = out["v"] + rng.normal(0.0, config.velocity_noise_rad_s, size=out["v"].shape)
        if config.vendor_tau_ext:
            if tau_ext_true is None:
                raise ValueError("vendor_tau_ext needs the true external torque")
            bias = rng.normal(0.0, 0.2, size=NUM_JOINTS)
            vendor = tau_ext_true + bias + rng.normal(0.0, 0.05, size=tau_ext_true.shape)
            if config.vendor_tau_ext_cutoff_hz is not None:
                # The controller filters at its own rate (the physics rate here), then the stream samples it.
                vendor = _low_pass(t_clean, vendor, config.vendor_tau_ext_cutoff_hz)
            out["tau_ext"] = _quantize(vendor[index], config.torque_quantum_nm)
        out["sensor_offset_true"] = offset
        out["sensor_ripple_true"] = ripple
        return out

    def _ripple(self, q: np.ndarray) -> np.ndarray:
        """(N, 7) transmission ripple at the joint positions ``q`` (N, 7) [N·m], phases drawn per stream."""
        config, rng = self.config, self._rng
        phase = rng.uniform(0.0, 2 * np.pi, size=NUM_JOINTS)
        motor_angle = q * np.asarray(config.gear_ratios, float)
        return np.asarray(config.ripple_nm, float) * np.sin(config.ripple_cycles_per_motor_turn * motor_angle + phase)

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


def _low_pass(t: np.ndarray, x: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """A first-order low-pass of (N, m) samples at times ``t`` (N,), starting at the first sample."""
    weights = -np.expm1(-2 * np.pi * cutoff_hz * np.diff(t))
    return np.vstack([x[:1], first_order_run(x[0], x[1:], weights)])


def _quantize(x: np.ndarray, quantum: float) -> np.ndarray:
    return np.round(x / quantum) * quantum if quantum > 0 else x


STREAM_KINDS = ("exact", "noisy_v", "no_v")
"""The kinds of joint stream a robot sends: ``exact`` (q and v as simulated, q still quantized: what
our simulator streamed before), ``noisy_v`` (encoder noise on q, a controller's noisy v: Drake's iiwa
driver), ``no_v`` (encoder noise on q, no v: KUKA FRI, lbr-stack)."""


def stream_sensor(base: SensorConfig, kind: str, rate_hz: float | None = None) -> SensorConfig:
    """``base`` set for one kind of joint stream (STREAM_KINDS), at ``rate_hz`` if given."""
    if kind not in STREAM_KINDS:
        raise ValueError(f"stream kind must be one of {', '.join(STREAM_KINDS)}; got {kind!r}")
    changes: dict = {"rate_hz": base.rate_hz if rate_hz is None else float(rate_hz)}
    if kind == "exact":
        changes |= {"position_noise_rad": 0.0, "velocity": "exact"}
    else:
        changes["velocity"] = "noisy" if kind == "noisy_v" else "none"
    return replace(base, **changes)
