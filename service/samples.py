"""The one sample type of the chain: n consecutive samples of one robot as arrays (a single sample is n = 1).

Every stage takes a ``SampleBatch``: the service checks a message into one (``core.samples``), a log
is read as one (``RobotLog.batches``), and the estimator, the online pipeline and the recognizer run
on it. The stages walk its samples in order themselves, so how a stream was cut into messages
changes nothing they compute.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["SampleBatch"]


@dataclass(frozen=True, slots=True)
class SampleBatch:
    """n samples: ``t`` (n,) [s], strictly increasing; the joint vectors (n, 7) in Drake's order and
    sign convention, the optional ones None when the stream does not send them."""

    t: np.ndarray
    """(n,) sample times [s], on the stream's clock."""
    q: np.ndarray
    """(n, 7) measured joint positions [rad]."""
    v: np.ndarray | None = None
    """(n, 7) joint velocities [rad/s]; None: the stream sends none (KUKA FRI), the estimator works
    without."""
    tau_measured: np.ndarray | None = None
    """(n, 7) measured joint torques [N·m] (the observer's input)."""
    tau_ext: np.ndarray | None = None
    """(n, 7) the robot's own external-torque estimate [N·m] (the ``passthrough`` estimator's input)."""
    q_commanded: np.ndarray | None = None
    """(n, 7) where the robot's controller is commanded to [rad] (``core.motion_hint`` reads motion
    from it)."""

    @staticmethod
    def one(
        t: float,
        q: np.ndarray,
        v: np.ndarray | None = None,
        tau_measured: np.ndarray | None = None,
        tau_ext: np.ndarray | None = None,
        q_commanded: np.ndarray | None = None,
    ) -> "SampleBatch":
        """A batch of the single sample at ``t`` [s]; the vectors are (7,)."""
        return SampleBatch(
            np.array([float(t)]),
            _row(q),
            None if v is None else _row(v),
            None if tau_measured is None else _row(tau_measured),
            None if tau_ext is None else _row(tau_ext),
            None if q_commanded is None else _row(q_commanded),
        )

    def __len__(self) -> int:
        return self.t.shape[0]

    def __getitem__(self, part: slice) -> "SampleBatch":
        """The samples ``part`` selects (a slice), as a batch: views of the same arrays."""
        if not isinstance(part, slice):
            raise TypeError(f"a SampleBatch is indexed by a slice, got {type(part).__name__}")
        return SampleBatch(*(None if a is None else a[part] for a in self._arrays()))

    def _arrays(self) -> tuple:
        return self.t, self.q, self.v, self.tau_measured, self.tau_ext, self.q_commanded

    def rows(self):
        """(t, q, v, tau_measured, tau_ext) per sample, the optional ones None when not sent."""
        v, tau, tau_ext = self.v, self.tau_measured, self.tau_ext
        for k, t in enumerate(self.t.tolist()):
            yield (
                t,
                self.q[k],
                None if v is None else v[k],
                None if tau is None else tau[k],
                None if tau_ext is None else tau_ext[k],
            )


def _row(vector) -> np.ndarray:
    return np.asarray(vector, dtype=float).reshape(1, -1)
