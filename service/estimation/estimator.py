"""One robot's per-sample contact estimate: τ_ext → pad wrench → touch point → contact link."""

import math
from dataclasses import dataclass, field

import numpy as np

from digitact.service.estimation.isolation import ContactIsolationConfig, isolate_contact
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.estimation.split_observer import make_observer
from digitact.service.estimation.wrench import PadWrenchConfig, PadWrenchSolver, touch_point_from_wrench
from digitact.service.logs import RobotLog
from digitact.service.models import RobotModel
from digitact.service.samples import SampleBatch

__all__ = [
    "ESTIMATOR_MODES",
    "ContactEstimate",
    "ContactEstimator",
    "EstimateBlock",
    "EstimatorConfig",
    "estimate_log",
]

ESTIMATOR_MODES = ("observer", "passthrough")


@dataclass
class EstimatorConfig:
    """How external torques are obtained and turned into a pad contact."""

    mode: str = "observer"
    """``observer``: τ_ext from our momentum observer on the measured torques;
    ``passthrough``: use the τ_ext the robot itself provides."""
    observer: MomentumObserverConfig = field(default_factory=MomentumObserverConfig)
    wrench: PadWrenchConfig = field(default_factory=PadWrenchConfig)
    isolation: ContactIsolationConfig = field(default_factory=ContactIsolationConfig)

    def __post_init__(self) -> None:
        if self.mode not in ESTIMATOR_MODES:
            raise ValueError(f"mode must be one of {', '.join(ESTIMATOR_MODES)}; got {self.mode!r}")


class ContactEstimate:
    """The estimate after one sample.

    The touch point and the contact link are worked out when first read: the service sends only
    some samples' estimates back, and this is made for every sample of every robot.
    """

    __slots__ = ("_link", "_point", "_source", "motion", "residual", "t", "tau_ext", "wrench")

    def __init__(
        self,
        t: float,
        tau_ext: np.ndarray,
        wrench: np.ndarray,
        residual: float,
        *,
        contact_point: tuple[float, float] | None = None,
        contact_link: int | None = None,
        source: "ContactEstimator | None" = None,
        motion: float = 0.0,
    ) -> None:
        self.t = t
        """Sample time [s], on the stream's clock."""
        self.tau_ext = tau_ext
        """(7,) external joint torques [N·m], τ_ext = Jᵀ F_ext."""
        self.wrench = wrench
        """(6,) [Fx, Fy, Fz, Mx, My, Mz] the finger applies to the pad [N, N·m], in ``touchpad_surface``."""
        self.residual = residual
        """|τ_ext − J_Pᵀ F_P| [N·m]: what a pad wrench cannot explain."""
        self.motion = motion
        """How much the estimator took the arm to be moving, 0 (still) to 1 (``SplitObserver.motion_weight``)."""
        if (contact_point is None or contact_link is None) and source is None:
            raise ValueError("give contact_point and contact_link, or the estimator that made the estimate")
        self._point, self._link, self._source = contact_point, contact_link, source

    def with_contact_link(self, link: int) -> "ContactEstimate":
        """The same estimate with its contact link given (e.g. the online chain's, see RobotSession)."""
        return ContactEstimate(
            self.t,
            self.tau_ext,
            self.wrench,
            self.residual,
            contact_point=self._point,
            contact_link=int(link),
            source=self._source,
            motion=self.motion,
        )

    def is_finite(self) -> bool:
        """Whether τ_ext, the wrench and the residual are all finite numbers."""
        return bool(np.isfinite(self.tau_ext).all() and np.isfinite(self.wrench).all() and np.isfinite(self.residual))

    @property
    def contact_point(self) -> tuple[float, float]:
        """(x, y) touch point on the pad [m], in ``touchpad_surface``; NaN when |Fz| is below threshold."""
        if self._point is None:
            threshold = self._source.config.wrench.touch_force_threshold_n
            self._point = touch_point_from_wrench(self.wrench, threshold)
        return self._point

    @property
    def contact_link(self) -> int:
        """-1 none, 1..7 an arm link (iiwa_link_j), 8 the pad (see isolation.PAD_CONTACT)."""
        if self._link is None:
            source = self._source
            self._link = isolate_contact(
                self.tau_ext, self.wrench, self.residual, source.config.isolation, source._joint_threshold
            )
        return self._link


class EstimateBlock:
    """The estimates of n consecutive samples, as arrays (``estimate(k)`` gives one as a ContactEstimate)."""

    __slots__ = ("_source", "motion", "raw", "resets", "residual", "t", "tau_measured")

    def __init__(
        self,
        t: np.ndarray,
        raw: np.ndarray,
        residual: np.ndarray,
        source: "ContactEstimator",
        motion: np.ndarray | None = None,
        tau_measured: np.ndarray | None = None,
    ) -> None:
        self.t = t
        """(n,) sample times [s]."""
        self.raw = raw
        """(n, 13) [τ_ext (7) | pad wrench (6)] per sample: the online chain's input, in one array."""
        self.residual = residual
        """(n,) what a pad wrench cannot explain [N·m]."""
        self.motion = np.zeros(len(t)) if motion is None else motion
        """(n,) how much the estimator took the arm to be moving after each sample, 0..1."""
        self.tau_measured = tau_measured
        """(n, 7) the measured joint torques the estimates came from [N·m] (None in passthrough mode):
        with τ_ext they give the torques the model attributes to the arm's weight and motion."""
        self.resets: list[int] = []
        """Indices of the samples whose estimate was not finite; the observer restarted after each."""
        self._source = source

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def tau_ext(self) -> np.ndarray:
        """(n, 7) external joint torques [N·m]."""
        return self.raw[:, :7]

    @property
    def wrench(self) -> np.ndarray:
        """(n, 6) pad wrenches [N, N·m], in ``touchpad_surface``."""
        return self.raw[:, 7:]

    def finite(self) -> np.ndarray:
        """(n,) bool: which samples' estimates are all finite numbers (τ_ext, wrench and residual)."""
        return np.isfinite(self.raw).all(axis=1) & np.isfinite(self.residual)

    def estimate(self, k: int, *, contact_link: int | None = None) -> ContactEstimate:
        """Sample ``k``'s estimate; its contact link isolated from that sample alone unless given."""
        raw = self.raw[k]
        return ContactEstimate(
            float(self.t[k]),
            raw[:7],
            raw[7:],
            float(self.residual[k]),
            contact_link=contact_link,
            source=self._source,
            motion=float(self.motion[k]),
        )


class ContactEstimator:
    """Turns one robot's samples into contact estimates (one instance per robot stream)."""

    def __init__(self, model: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self.model = model
        self.observer = make_observer(model, self.config.observer)
        self.wrench_solver = PadWrenchSolver(model, self.config.wrench)
        self._joint_threshold = np.asarray(self.config.isolation.joint_threshold_nm, float)
        self._passthrough = self.config.mode == "passthrough"

    def reset(self) -> None:
        """Forgets the stream's history (observer state)."""
        self.observer.reset()

    def set_motion_hint(self, moving: bool) -> None:
        """Tells the observer that a commanded motion runs (True) or has ended (False); observers
        that need no such hint (the momentum observer, passthrough) ignore it."""
        hint = getattr(self.observer, "set_motion_hint", None)
        if hint is not None:
            hint(moving)

    def estimate(self, batch: SampleBatch) -> EstimateBlock:
        """The estimates after each of the batch's samples (validated: finite, right lengths; in observer
        mode ``tau_measured`` is needed, in passthrough mode ``tau_ext``).

        A sample whose estimate is not finite (inputs in range can still meet a singular fit or an
        overflow) restarts the observer, so the next sample is estimated from a fresh start, as after
        a gap; its index is in the block's ``resets``."""
        self._check_inputs(batch.tau_measured, batch.tau_ext)
        # One buffer, [τ_ext (7) | wrench (6) | residual]: each stage writes its columns, one check reads all.
        values = np.empty((len(batch), 14))
        raw, residual = values[:, :13], values[:, 13]
        tau_ext = raw[:, :7]
        if self._passthrough:
            tau_ext[:], motion = batch.tau_ext, np.zeros(len(batch))
        else:
            motion = self.observer.estimate(batch, out=tau_ext)[1]
        context = None if self._passthrough else self.observer.sample_context
        self.wrench_solver.solve(batch.q, tau_ext, wrench_out=raw[:, 7:], residual_out=residual, last_context=context)
        block = EstimateBlock(batch.t, raw, residual, self, motion, None if self._passthrough else batch.tau_measured)
        # One sum first: finite numbers of a robot's size never add up to inf or NaN.
        if math.isfinite(values.sum()):
            return block
        finite = block.finite()
        if finite.all():
            return block
        if self._passthrough:  # no state to restart: the bad samples are only marked
            block.resets = np.flatnonzero(~finite).tolist()
            return block
        # Sample j went non-finite: what the observer made after it came from that state. From a fresh
        # start at sample j + 1 instead, the rest one sample at a time, each bad one restarting it again
        # (a stream that stays bad is slow, not wrong, and costs no more than one pass).
        j = int(np.argmin(finite))
        self.observer.reset()
        block.resets = [j]
        for k in range(j + 1, len(batch)):
            one = self.estimate(batch[k : k + 1])
            raw[k], residual[k], block.motion[k] = one.raw[0], one.residual[0], one.motion[0]
            if one.resets:
                block.resets.append(k)
        return block

    @property
    def keyframe_counts(self) -> tuple[int, int]:
        """(samples, of which reused a keyframe's dynamics instead of calling Drake) since the estimator
        was made (``MomentumObserverConfig.keyframe_rad``), over its observers' keyframes (``auto``
        runs two while it learns the stream's noise); (0, 0) in passthrough mode."""
        if self._passthrough:
            return 0, 0
        keyframes = getattr(self.observer, "keyframes", None) or [self.observer.keyframe]
        return sum(key.samples for key in keyframes), sum(key.reused for key in keyframes)

    @property
    def keyframe_reuse(self) -> float:
        """The fraction of ``keyframe_counts``' samples that reused a keyframe (0 before any)."""
        samples, reused = self.keyframe_counts
        return reused / samples if samples else 0.0

    @property
    def motion_weight(self) -> float:
        """0 while the observer takes the arm to hold still, 1 while moving (0 for observers that do
        not tell: the momentum observer, passthrough)."""
        return 0.0 if self._passthrough else float(self.observer.motion_weight)

    def _check_inputs(self, tau_measured, tau_ext) -> None:
        if self._passthrough and tau_ext is None:
            raise ValueError("tau_ext is required in passthrough mode")
        if not self._passthrough and tau_measured is None:
            raise ValueError("tau_measured is required in observer mode")


def estimate_log(estimator: ContactEstimator, log: RobotLog) -> dict[str, np.ndarray]:
    """Runs ``estimator`` over every sample of ``log`` (from a fresh start; ``log.batches()``, so a
    ``HintedLog`` tells its motion hints on the way).

    Returns ``t`` (N,), ``tau_ext`` (N, 7), ``wrench`` (N, 6), ``contact_point``
    (N, 2) (NaN when no contact), ``residual`` (N,), ``contact_link`` (N,) int.
    """
    estimator.reset()
    blocks = [estimator.estimate(batch) for batch in log.batches()]
    estimates = [block.estimate(k) for block in blocks for k in range(len(block))]
    return {
        "t": log.t.copy(),
        "tau_ext": np.concatenate([block.tau_ext for block in blocks]),
        "wrench": np.concatenate([block.wrench for block in blocks]),
        "contact_point": np.array([e.contact_point for e in estimates]).reshape(-1, 2),
        "residual": np.concatenate([block.residual for block in blocks]),
        "contact_link": np.array([e.contact_link for e in estimates], dtype=np.int64),
    }
