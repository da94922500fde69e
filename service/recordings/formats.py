"""What the recordings hold: their message types, the field mapping (see the package docstring) and
the magic numbers that tell the formats apart."""

import os
from pathlib import Path

from digitact.service.logs import RobotLogError

__all__ = [
    "DEFAULT_CHANNEL",
    "DEFAULT_TOPIC",
    "FIELDS",
    "JOINT_KEYS",
    "JOINT_STATE",
    "LBR_STATE",
    "LBR_STATE_MSG",
    "STAMP_NS",
    "detect_format",
]

DEFAULT_CHANNEL = "IIWA_STATUS"
DEFAULT_TOPIC = "/lbr/state"
LBR_STATE = "lbr_fri_idl/msg/LBRState"
JOINT_STATE = "sensor_msgs/msg/JointState"
LBR_STATE_MSG = """\
float64 sample_time
int8 session_state
int8 connection_quality
int8 safety_state
int8 operation_mode
int8 drive_state
int8 client_command_mode
int8 overlay_type
int8 control_mode
uint32 time_stamp_sec
uint32 time_stamp_nano_sec
float64[7] measured_joint_position
float64[7] commanded_joint_position
float64[7] measured_torque
float64[7] commanded_torque
float64[7] external_torque
float64[7] ipo_joint_position
float64 tracking_performance
"""
"""lbr_fri_idl/msg/LBRState as lbr_fri_ros2_stack defines it (bags from ROS 2 Humble carry no definitions)."""

# The field mapping of the package docstring, as the readers use it.
FIELDS = {
    "lcmt_iiwa_status": {
        "t": "utime",
        "q": "joint_position_measured",
        "v": "joint_velocity_estimated",
        "tau_measured": "joint_torque_measured",
        "tau_ext": "joint_torque_external",
        "q_commanded": "joint_position_commanded",
    },
    LBR_STATE: {
        "t": "time_stamp_sec/time_stamp_nano_sec",
        "q": "measured_joint_position",
        "tau_measured": "measured_torque",
        "tau_ext": "external_torque",
        "q_commanded": "commanded_joint_position",
    },
    JOINT_STATE: {"t": "header.stamp", "q": "position", "v": "velocity", "tau_measured": "effort"},
}
STAMP_NS = {
    "lcmt_iiwa_status": lambda msg: int(msg.utime) * 1000,
    LBR_STATE: lambda msg: int(msg.time_stamp_sec) * 1_000_000_000 + int(msg.time_stamp_nano_sec),
    JOINT_STATE: lambda msg: int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec),
}
JOINT_KEYS = ("q", "v", "tau_measured", "tau_ext", "q_commanded")

MAGIC = (
    (b"PK\x03\x04", "npz"),
    (b"PK\x05\x06", "npz"),  # an empty zip
    (b"\xed\xa1\xda\x01", "lcm"),
    (b"SQLite format 3\x00", "db3"),
    (b"\x89MCAP0\r\n", "mcap"),
    (b"#ROSBAG V2.0", "ros1"),
    (b"rosbag2_bagfile_information:", "metadata.yaml"),
)


def detect_format(path: str | os.PathLike) -> str:
    """``npz``, ``lcm``, ``rosbag2`` (a folder), ``db3``, ``mcap`` or ``ros1``, from the content; else RobotLogError."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        raise RobotLogError(None, f"{path}: a folder without metadata.yaml (expected a rosbag2 folder)")
    if not path.exists():
        raise RobotLogError(None, f"{path}: no such file or folder")
    try:
        with path.open("rb") as handle:
            head = handle.read(32)
    except OSError as error:
        raise RobotLogError(None, f"{path}: cannot be read ({error.strerror})") from error
    for magic, kind in MAGIC:
        if head.startswith(magic):
            return "rosbag2" if kind == "metadata.yaml" else kind
    if path.suffix == ".npz":
        return "npz"  # a damaged .npz: np.load's own error says more than "unknown format"
    found = f"the file starts with 0x{head[:8].hex()}" if head else "the file is empty"
    raise RobotLogError(
        None, f"{path}: not a robot recording (expected .npz, an LCM log, a rosbag2 or ROS 1 bag; {found})"
    )
