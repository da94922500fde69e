"""Joint-torque based estimation: momentum observer, pad wrench, touch point, contact isolation.

The plain classes are for the hot path (one call per sample); the Drake
systems in ``digitact.service.estimation.systems`` wrap the same math for diagrams.
"""

from digitact.service.estimation.estimator import ContactEstimate, ContactEstimator, EstimatorConfig, estimate_log
from digitact.service.estimation.isolation import NO_CONTACT, PAD_CONTACT, ContactIsolationConfig, isolate_contact
from digitact.service.estimation.observer import MomentumObserver, MomentumObserverConfig
from digitact.service.estimation.wrench import PadWrenchConfig, PadWrenchSolver, touch_point_from_wrench

__all__ = [
    "NO_CONTACT",
    "PAD_CONTACT",
    "ContactEstimate",
    "ContactEstimator",
    "ContactIsolationConfig",
    "EstimatorConfig",
    "MomentumObserver",
    "MomentumObserverConfig",
    "PadWrenchConfig",
    "PadWrenchSolver",
    "estimate_log",
    "isolate_contact",
    "touch_point_from_wrench",
]
