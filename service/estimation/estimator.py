"""One robot's per-sample contact estimate: τ_ext → pad wrench → touch point → contact link."""

from dataclasses import dataclass, field

import numpy as np

from digitact.service.estimation.isolation import ContactIsolationConfig, isolate_contact
from digitact.service.estimation.observer import MomentumObserver, MomentumObserverConfig
from digitact.service.estimation.wrench import PadWrenchConfig, PadWrenchSolver, touch_point_from_wrench
from digitact.service.logs import RobotLog
from digitact.service.models import RobotModel

__all__ = ["ESTIMATOR_MODES", "ContactEstimate", "ContactEstimator", "EstimatorConfig", "estimate_log"]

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


@dataclass(slots=True)
class ContactEstimate:
    """The estimate after one sample."""

    t: float
    """Sample time [s], on the stream's clock."""
    tau_ext: np.ndarray
    """(7,) external joint torques [N·m], τ_ext = Jᵀ F_ext."""
    wrench: np.ndarray
    """(6,) [Fx, Fy, Fz, Mx, My, Mz] the finger applies to the pad [N, N·m], in ``touchpad_surface``."""
    contact_point: tuple[float, float]
    """(x, y) touch point on the pad [m], in ``touchpad_surface``; NaN when |Fz| is below threshold."""
    residual: float
    """|τ_ext − J_Pᵀ F_P| [N·m]: what a pad wrench cannot explain."""
    contact_link: int
    """-1 none, 1..7 an arm link (iiwa_link_j), 8 the pad (see isolation.PAD_CONTACT)."""


class ContactEstimator:
    """Turns one robot's samples into contact estimates (one instance per robot stream)."""

    def __init__(self, model: RobotModel, config: EstimatorConfig | None = None) -> None:
        self.config = config or EstimatorConfig()
        self.model = model
        self.observer = MomentumObserver(model, self.config.observer)
        self.wrench_solver = PadWrenchSolver(model, self.config.wrench)
        self._joint_threshold = np.asarray(self.config.isolation.joint_threshold_nm, float)
        self._passthrough = self.config.mode == "passthrough"

    def reset(self) -> None:
        """Forgets the stream's history (observer state)."""
        self.observer.reset()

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
        context = self.observer.context
        if self._passthrough:
            if tau_ext is None:
                raise ValueError("tau_ext is required in passthrough mode")
            self.model.plant.SetPositions(context, q)
        else:
            if tau_measured is None:
                raise ValueError("tau_measured is required in observer mode")
            tau_ext = self.observer.step(t, q, v, tau_measured)
        wrench, residual = self.wrench_solver.solve(q, tau_ext, context)
        config = self.config
        point = touch_point_from_wrench(wrench, config.wrench.touch_force_threshold_n)
        link = isolate_contact(tau_ext, wrench, residual, config.isolation, self._joint_threshold)
        return ContactEstimate(t, tau_ext, wrench, point, residual, link)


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
