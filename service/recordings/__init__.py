"""Real robots' recordings as RobotLogs: Drake's iiwa driver (LCM logs) and lbr_fri_ros2_stack (ROS bags).

``load_recording`` tells the format by the content, never by the name:

- zip magic ``PK\\x03\\x04``: the project's ``.npz`` robot log (``logs.load_robot_log``);
- sync word 0xEDA1DA01 (big-endian) at offset 0: an LCM log (``lcm-logger``), ``lcmt_iiwa_status`` on a channel;
- a folder with ``metadata.yaml`` (or that file itself): a rosbag2; ``SQLite format 3\\0``: a bare ``.db3``;
  ``\\x89MCAP0\\r\\n``: a bare ``.mcap``; ``#ROSBAG V2.0``: a ROS 1 bag. In each, ``lbr_fri_idl/msg/LBRState``
  or ``sensor_msgs/msg/JointState`` on a topic.

Field mapping (the one place it is written down):

============  ==========================  ===============================================  ===============
RobotLog      lcmt_iiwa_status            LBRState                                         JointState
============  ==========================  ===============================================  ===============
t             utime [µs]                  time_stamp_sec + time_stamp_nano_sec (FRI clock)  header.stamp
q             joint_position_measured     measured_joint_position                          position
v             joint_velocity_estimated    (none)                                           velocity
tau_measured  joint_torque_measured       measured_torque                                  effort
tau_ext       joint_torque_external       external_torque                                  (none)
q_commanded   joint_position_commanded    commanded_joint_position                         (none)
============  ==========================  ===============================================  ===============

- ``t`` is in seconds from the first sample (float seconds since 1970 would lose the nanoseconds); the
  first sample's stamp is kept as ``extras["t0_ns"]`` [ns], and where the time came from as
  ``extras["time_source"]``. When the messages' stamps do not advance (all equal, e.g. 0 from a
  simulated driver), the logger's or bag's receive time is used instead and ``time_source`` says so.
  Repeated stamps (a sample published twice) are dropped, keeping the first, and counted in
  ``extras["duplicates_dropped"]``; a stamp that goes back is an error naming the message.
- ``v``: dropped with ``no_velocity``. Zeros from an unconnected ``IiwaStatusSender`` input count as
  absent: a ``tau_ext`` that is all 0, a ``v`` that is all 0 while q moves. lbr-stack's
  JointState velocity is a finite difference of the positions; ``digitact check-signals`` says
  whether it is clean enough to use.
- ``q_commanded``: where the robot's controller is commanded to; where it changes, a commanded motion
  runs (``service.core.motion_hint``). One equal to q in every sample is a sender's copy of the
  measured position (lcm_wire's default, a test's fake driver), not a command: absent.
- **Signs.** The project's ``tau_measured`` is Drake's actuation sign (at rest τ_measured = −τ_g(q) − Jᵀ F_ext,
  ``estimation.observer``), ``tau_ext`` is Jᵀ F_ext. Drake's driver path publishes them in that sign:
  its simulated iiwa feeds the actuation into ``IiwaStatusSender``'s torque_measured and the plant's
  generalized contact forces into torque_external, and the sender copies both unchanged
  (``tests/test_recordings.py`` checks the copy). Both are taken as they are. lbr-stack's measured_torque
  and external_torque are KUKA's own values and are taken with the same sign: an assumption, which
  ``digitact check-signals`` checks on an idle recording (it warns when the sign looks inverted).
"""

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from digitact.service.logs import RobotLog, RobotLogError, load_robot_log, validate_robot_log
from digitact.service.models import NUM_JOINTS
from digitact.service.recordings.formats import (
    DEFAULT_CHANNEL,
    DEFAULT_TOPIC,
    FIELDS,
    JOINT_KEYS,
    JOINT_STATE,
    LBR_STATE,
    LBR_STATE_MSG,
    detect_format,
)
from digitact.service.recordings.readers import Messages, read_bag, read_lcm

__all__ = [
    "DEFAULT_CHANNEL",
    "DEFAULT_TOPIC",
    "FIELDS",
    "JOINT_STATE",
    "LBR_STATE",
    "LBR_STATE_MSG",
    "detect_format",
    "load_recording",
]


def load_recording(
    path: str | os.PathLike,
    *,
    channel: str = DEFAULT_CHANNEL,
    topic: str = DEFAULT_TOPIC,
    no_velocity: bool = False,
    require_tau_measured: bool = True,
) -> RobotLog:
    """A robot recording in any supported format (see the package docstring) as a validated RobotLog.

    ``channel``: the LCM channel of lcmt_iiwa_status; ``topic``: the bag topic (LBRState or JointState);
    ``no_velocity``: ignore the recording's velocities; ``require_tau_measured=False`` accepts a
    recording whose only torques are the robot's own tau_ext. Raises RobotLogError, one line naming
    the file, what was expected and what was found.
    """
    path = Path(path)
    kind = detect_format(path)
    if kind == "npz":
        log = load_robot_log(path, require_tau_measured=require_tau_measured)
        return replace(log, v=None) if no_velocity else log
    if kind == "lcm":
        messages = read_lcm(path, channel)
    else:
        if kind == "rosbag2" and path.is_file():
            path = path.parent  # the bag's metadata.yaml stands for its folder
        messages = read_bag(path, kind, topic)
    return _to_robot_log(path, kind, messages, no_velocity, require_tau_measured)


def _stack(path: Path, messages: Messages, index: int) -> np.ndarray | None:
    """One RobotLog key's (N, 7) array; None when the message type has no such field or a message leaves it empty."""
    values = [row[index] for row in messages.rows]
    if any(value is None or len(value) == 0 for value in values):
        return None
    for k, value in enumerate(values):
        if len(value) != NUM_JOINTS:
            name = FIELDS[messages.msgtype][JOINT_KEYS[index]]
            raise RobotLogError(
                None, f"{path}: {messages.source}: message {k} has {len(value)} joints in {name}, expected {NUM_JOINTS}"
            )
    return np.asarray(values, float)


def _to_robot_log(path: Path, kind: str, messages: Messages, no_velocity: bool, require_tau: bool) -> RobotLog:
    """The messages as a validated RobotLog: times from their stamps (see the package docstring)."""
    joints = {key: _stack(path, messages, i) for i, key in enumerate(JOINT_KEYS)}
    if no_velocity:
        joints["v"] = None
    stamps, time_source = np.asarray(messages.stamp_ns, np.int64), FIELDS[messages.msgtype]["t"]
    if len(stamps) > 1 and (stamps == stamps[0]).all():
        stamps = np.asarray(messages.receive_ns, np.int64)
        time_source = "receive time (the messages' stamps do not advance)"
    steps = np.diff(stamps)
    if (steps < 0).any():
        k = int(np.argmax(steps < 0)) + 1
        raise RobotLogError(
            None,
            f"{path}: {messages.source}: time goes back at message {k} "
            f"({(stamps[k] - stamps[0]) * 1e-9:.9f} s after the first, message {k - 1} at "
            f"{(stamps[k - 1] - stamps[0]) * 1e-9:.9f} s)",
        )
    keep = np.r_[True, steps > 0]  # a repeated stamp is the same sample published again
    arrays: dict[str, np.ndarray] = {"t": (stamps[keep] - stamps[0]) * 1e-9}
    for key, values in joints.items():
        if values is not None and not _unconnected(key, values, joints["q"]):
            arrays[key] = values[keep]
    arrays |= {
        "t0_ns": np.int64(stamps[0]),
        "time_source": np.str_(time_source),
        "duplicates_dropped": np.int64((~keep).sum()),
        "recording_format": np.str_(kind),
    }
    try:
        return validate_robot_log(arrays, require_tau_measured=require_tau)
    except RobotLogError as error:
        name = FIELDS[messages.msgtype].get(error.key or "")
        origin = f"from {name}" if name else f"{messages.msgtype} has none"
        raise RobotLogError(
            None, f"{path}: {messages.source}: key '{error.key}' ({origin}): {error.problem}"
        ) from error


def _unconnected(key: str, values: np.ndarray, q: np.ndarray | None) -> bool:
    """Zeros where a sender's input was left unconnected (IiwaStatusSender writes zeros): no data.

    A real robot's τ_ext is never exactly 0; a zero v is one only while q moves (a still arm's is right).
    A commanded position that is the measured one, sample for sample, is a copy: no data either.
    """
    if key == "tau_ext":
        return not values.any()
    if key == "v":
        return not values.any() and q is not None and bool((q != q[0]).any())
    if key == "q_commanded":
        return q is not None and bool(np.array_equal(values, q))
    return False
