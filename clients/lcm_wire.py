"""Drake's iiwa driver messages on LCM: channel names, building and decoding them, and a thread that delivers them.

The driver (drake-iiwa-driver, and our simulator on the same wire) publishes
``lcmt_iiwa_status`` on ``IIWA_STATUS`` every 5 ms and takes
``lcmt_iiwa_command`` (joint positions, no torques here) on ``IIWA_COMMAND``.
A ``memq://`` LCM lives in one ``lcm.LCM`` object, so the parts of one process
that talk over it share that object and one ``LcmPump``.
"""

import logging
import struct
import threading

import lcm
import numpy as np
from drake import lcmt_iiwa_command, lcmt_iiwa_status

from digitact.service.models import NUM_JOINTS
from digitact.service.recordings import DEFAULT_CHANNEL

__all__ = [
    "COMMAND_CHANNEL",
    "STATUS_CHANNEL",
    "STATUS_PERIOD_S",
    "LcmPump",
    "LcmWireError",
    "command_message",
    "decode_command",
    "decode_status",
    "status_message",
]

log = logging.getLogger("digitact.lcm")

STATUS_CHANNEL = DEFAULT_CHANNEL
COMMAND_CHANNEL = "IIWA_COMMAND"
# KUKA FRI's send period as drake-iiwa-driver runs it [s].
STATUS_PERIOD_S = 0.005


class LcmWireError(ValueError):
    """A message on a channel that is not what the channel carries (one line naming both)."""


def status_message(
    utime: int,
    q: np.ndarray,
    v: np.ndarray,
    tau_measured: np.ndarray,
    *,
    q_commanded: np.ndarray | None = None,
    tau_commanded: np.ndarray | None = None,
) -> lcmt_iiwa_status:
    """An lcmt_iiwa_status as Drake's ``IiwaStatusSender`` fills it (no ipo position; τ_ext 0)."""
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = int(utime), NUM_JOINTS
    q_commanded = q if q_commanded is None else q_commanded
    msg.joint_position_measured = [float(x) for x in q]
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_position_commanded = [float(x) for x in q_commanded]
    msg.joint_position_ipo = [0.0] * NUM_JOINTS  # IiwaStatusSender leaves it zero too
    msg.joint_torque_measured = [float(x) for x in tau_measured]
    msg.joint_torque_commanded = [float(x) for x in (tau_measured if tau_commanded is None else tau_commanded)]
    msg.joint_torque_external = [0.0] * NUM_JOINTS  # our sensors do not estimate it; zeros read as "none"
    return msg


def command_message(utime: int, q: np.ndarray) -> lcmt_iiwa_command:
    """A position-only lcmt_iiwa_command; ``utime`` echoes the status it answers (as Drake's plan runner)."""
    msg = lcmt_iiwa_command()
    msg.utime, msg.num_joints = int(utime), NUM_JOINTS
    msg.joint_position = [float(x) for x in q]
    msg.num_torques, msg.joint_torque = 0, []
    return msg


def _decode(kind, channel: str, data: bytes):
    try:
        msg = kind.decode(data)
    except (ValueError, struct.error) as error:
        raise LcmWireError(f"channel '{channel}': a message that is not an {kind.__name__} ({error})") from error
    if msg.num_joints != NUM_JOINTS:
        raise LcmWireError(f"channel '{channel}': num_joints is {msg.num_joints}, expected {NUM_JOINTS}")
    return msg


def decode_status(channel: str, data: bytes) -> lcmt_iiwa_status:
    """The lcmt_iiwa_status in ``data``; LcmWireError naming the channel when it is something else."""
    msg = _decode(lcmt_iiwa_status, channel, data)
    for name in ("joint_position_measured", "joint_torque_measured"):
        values = np.asarray(getattr(msg, name), float)
        if not np.isfinite(values).all():
            raise LcmWireError(f"channel '{channel}': {name} has a value that is not finite ({values.tolist()})")
    return msg


def decode_command(channel: str, data: bytes) -> lcmt_iiwa_command:
    """The lcmt_iiwa_command in ``data``; LcmWireError naming the channel when it is something else."""
    msg = _decode(lcmt_iiwa_command, channel, data)
    if not np.isfinite(np.asarray(msg.joint_position, float)).all():
        raise LcmWireError(f"channel '{channel}': joint_position has a value that is not finite")
    return msg


class LcmPump:
    """Delivers one LCM object's messages to its subscribers, in a thread of its own, until ``stop``."""

    def __init__(self, lc: lcm.LCM, *, name: str = "lcm-pump") -> None:
        self.lc = lc
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> "LcmPump":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.lc.handle_timeout(50)
            except Exception:  # a subscriber's bug must not silence the wire for the others
                log.exception("an LCM subscriber failed")
