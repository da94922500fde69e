"""Robot samples as a client sends them: one batch of rows, encoded columnar or per sample."""

from dataclasses import dataclass

import numpy as np

from digitact_client.generated import digitact_pb2 as pb

__all__ = ["OPTIONAL_COLUMNS", "RobotSampleBatch", "block_to_proto", "sample_list_to_proto", "samples_to_proto"]

OPTIONAL_COLUMNS = ("v", "tau_measured", "tau_ext", "q_commanded")
"""The batch's (n, 7) columns a message may leave out, named as the proto's fields."""


@dataclass(frozen=True)
class RobotSampleBatch:
    """Samples to send in one message: t (n,), q (n, 7), and optional v, tau_measured, tau_ext and
    q_commanded (n, 7): the position the robot's controller is commanded to [rad], which tells the
    service a commanded motion runs while it changes (recommended whenever the robot streams it)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None = None
    tau_measured: np.ndarray | None = None
    tau_ext: np.ndarray | None = None
    q_commanded: np.ndarray | None = None

    def rows(self, start: int, stop: int) -> "RobotSampleBatch":
        """Rows ``start:stop`` as a batch of their own (e.g. to send them one by one after a flush hint)."""

        def part(column: np.ndarray | None) -> np.ndarray | None:
            return None if column is None else column[start:stop]

        return RobotSampleBatch(
            self.t[start:stop],
            self.q[start:stop],
            *map(part, (self.v, self.tau_measured, self.tau_ext, self.q_commanded)),
        )


def block_to_proto(batch: RobotSampleBatch) -> pb.SampleBlock:
    """The batch as one columnar SampleBlock (cheaper to build and to read than per-sample messages)."""
    block = pb.SampleBlock(t=np.asarray(batch.t, float).tolist(), q=np.asarray(batch.q, float).ravel().tolist())
    for name in OPTIONAL_COLUMNS:
        value = getattr(batch, name)
        if value is not None:
            getattr(block, name).extend(np.asarray(value, float).ravel().tolist())
    return block


def samples_to_proto(batch: RobotSampleBatch) -> list[pb.RobotSample]:
    """The batch's rows as RobotSample messages."""
    out = []
    for k in range(len(batch.t)):
        sample = pb.RobotSample(t=float(batch.t[k]), q=batch.q[k].tolist())
        if batch.v is not None:
            sample.v.extend(batch.v[k].tolist())
        if batch.tau_measured is not None:
            sample.tau_measured.extend(batch.tau_measured[k].tolist())
        if batch.tau_ext is not None:
            sample.tau_ext.extend(batch.tau_ext[k].tolist())
        if batch.q_commanded is not None:
            sample.q_commanded.extend(batch.q_commanded[k].tolist())
        out.append(sample)
    return out


def sample_list_to_proto(batch: RobotSampleBatch) -> pb.SampleList:
    """The batch's rows as a SampleList, for ``RobotState.samples``."""
    return pb.SampleList(samples=samples_to_proto(batch))
