"""One robot's per-sample contact estimate: τ_ext → pad wrench → touch point → contact link."""

from dataclasses import dataclass, field

import numpy as np

from digitact.service.estimation.isolation import ContactIsolationConfig, isolate_contact
from digitact.service.estimation.observer import MomentumObserverConfig
from digitact.service.estimation.split_observer import make_observer
from digitact.service.estimation.wrench import PadWrenchConfig, PadWrenchSolver, touch_point_from_wrench
from digitact.service.logs import RobotLog
from digitact.service.models import RobotModel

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

    __slots__ = ("_source", "motion", "raw", "residual", "t")

    def __init__(
        self,
        t: np.ndarray,
        raw: np.ndarray,
        residual: np.ndarray,
        source: "ContactEstimator",
        motion: np.ndarray | None = None,
    ) -> None:
        self.t = t
        """(n,) sample times [s]."""
        self.raw = raw
        """(n, 13) [τ_ext (7) | pad wrench (6)] per sample: the online chain's input, in one array."""
        self.residual = residual
        """(n,) what a pad wrench cannot explain [N·m]."""
        self.motion = np.zeros(len(t)) if motion is None else motion
        """(n,) how much the estimator took the arm to be moving after each sample, 0..1."""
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

    def step(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray | None = None,
        tau_measured: np.ndarray | None = None,
        tau_ext: np.ndarray | None = None,
    ) -> ContactEstimate:
        """The estimate after the sample at ``t`` [s].

        q [rad], v [rad/s] (None: estimated from q), tau_measured [N·m] (needed in
        observer mode), tau_ext [N·m] (needed in passthrough mode): (7,) float
        arrays, already validated (finite, right length); they are kept until
        the next step, so pass fresh arrays.
        """
        self._check_inputs(tau_measured, tau_ext)
        if self._passthrough:
            wrench, residual = self.wrench_solver.solve(q, tau_ext)
        else:
            tau_ext = self.observer.step(t, q, v, tau_measured)
            wrench, residual = self.wrench_solver.solve(q, tau_ext, self.observer.sample_context)
        return ContactEstimate(t, tau_ext, wrench, residual, source=self, motion=self.motion_weight)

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
        return 0.0 if self._passthrough else float(getattr(self.observer, "motion_weight", 0.0))

    def _check_inputs(self, tau_measured, tau_ext) -> None:
        if self._passthrough and tau_ext is None:
            raise ValueError("tau_ext is required in passthrough mode")
        if not self._passthrough and tau_measured is None:
            raise ValueError("tau_measured is required in observer mode")

    def estimate_block(
        self,
        t: np.ndarray,
        q: np.ndarray,
        v: np.ndarray | None = None,
        tau_measured: np.ndarray | None = None,
        tau_ext: np.ndarray | None = None,
    ) -> EstimateBlock:
        """``step`` for n consecutive samples: t (n,), the others (n, 7) (validated, as for ``step``).

        The same estimates as n calls of ``step``, at a fraction of the interpreter's cost per sample
        (the observer's filter and the wrench fit run on whole arrays)."""
        self._check_inputs(tau_measured, tau_ext)
        motion = None
        if not self._passthrough:
            tau_ext = self.observer.step_block(t, q, v, tau_measured)
            motion = getattr(self.observer, "block_motion_weights", None)
        wrench, residual = self.wrench_solver.solve_block(q, tau_ext)
        return EstimateBlock(t, np.hstack([tau_ext, wrench]), residual, self, motion)


def estimate_log(estimator: ContactEstimator, log: RobotLog) -> dict[str, np.ndarray]:
    """Runs ``estimator`` over every sample of ``log`` (from a fresh start).

    Returns ``t`` (N,), ``tau_ext`` (N, 7), ``wrench`` (N, 6), ``contact_point``
    (N, 2) (NaN when no contact), ``residual`` (N,), ``contact_link`` (N,) int.
    """
    estimator.reset()
    n = log.num_samples
    tau_ext = np.empty((n, 7))
    wrench = np.empty((n, 6))
    point = np.empty((n, 2))
    residual = np.empty(n)
    link = np.empty(n, dtype=np.int64)
    for k, sample in enumerate(log.samples()):
        estimate = estimator.step(*sample)
        tau_ext[k] = estimate.tau_ext
        wrench[k] = estimate.wrench
        point[k] = estimate.contact_point
        residual[k] = estimate.residual
        link[k] = estimate.contact_link
    return {
        "t": log.t.copy(),
        "tau_ext": tau_ext,
        "wrench": wrench,
        "contact_point": point,
        "residual": residual,
        "contact_link": link,
    }
