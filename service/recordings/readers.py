"""Reading one channel of an LCM log or one topic of a ROS bag into per-message fields (our glue around
the ``lcm`` and ``rosbags`` packages)."""

import contextlib
import logging
import os
import struct
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from digitact.service.logs import RobotLogError
from digitact.service.recordings.formats import FIELDS, JOINT_KEYS, JOINT_STATE, LBR_STATE, LBR_STATE_MSG, STAMP_NS

__all__ = ["Messages", "read_bag", "read_lcm"]

logger = logging.getLogger(__name__)

# rosbags picks its reader by the name's suffix; a folder has none.
_SUFFIX = {"rosbag2": "", "db3": ".db3", "mcap": ".mcap", "ros1": ".bag"}


@dataclass
class Messages:
    """One channel's or topic's messages, field by field, before validation."""

    source: str  # e.g. "topic '/lbr/state' (lbr_fri_idl/msg/LBRState)"
    msgtype: str
    stamp_ns: list[int] = field(default_factory=list)  # the messages' own stamps
    receive_ns: list[int] = field(default_factory=list)  # when the logger or the bag got them
    rows: list[list] = field(default_factory=list)  # per message: JOINT_KEYS' fields (None: no such field)

    def add(self, msg, receive_ns: int) -> None:
        """Appends one decoded message and when it was received [ns]."""
        fields = FIELDS[self.msgtype]
        self.stamp_ns.append(STAMP_NS[self.msgtype](msg))
        self.receive_ns.append(int(receive_ns))
        self.rows.append([getattr(msg, fields[key]) if key in fields else None for key in JOINT_KEYS])


@contextlib.contextmanager
def _native_stderr_captured() -> Iterator[list[str]]:
    """Captures what C code writes to the process's stderr meanwhile (the lcm library prints a damaged
    log's problem there and stops reading); the list yielded holds that text once the block is over."""
    sys.stderr.flush()
    saved = os.dup(2)
    captured: list[str] = []
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.append(" ".join(sink.read().decode(errors="replace").split()))


def read_lcm(path: Path, channel: str) -> Messages:
    """The lcmt_iiwa_status messages on ``channel`` of an LCM log; RobotLogError when there are none."""
    with _native_stderr_captured() as complaint:
        messages, others = _read_lcm_events(path, channel)
    if complaint[0] and not messages.rows:
        raise RobotLogError(None, f"{path}: a damaged LCM log ({complaint[0]})")
    if complaint[0]:
        # The library stops at the damage: what came before it is used, and the loss said.
        logger.warning("%s: read up to message %d only: %s", path, len(messages.rows), complaint[0])
    if not messages.rows:
        found = ", ".join(sorted(others)) or "none"
        raise RobotLogError(None, f"{path}: an LCM log with no {channel} messages (channels found: {found})")
    return messages


def _read_lcm_events(path: Path, channel: str) -> tuple[Messages, set[str]]:
    """The messages on ``channel`` and the names of the other channels, in the order logged."""
    # Imported here: only LCM logs need the lcm package.
    import lcm
    from drake import lcmt_iiwa_status

    messages = Messages(f"channel '{channel}' (lcmt_iiwa_status)", "lcmt_iiwa_status")
    others: set[str] = set()
    try:
        log = lcm.EventLog(str(path), "r")
    except OSError as error:
        raise RobotLogError(None, f"{path}: cannot be read ({error.strerror})") from error
    try:
        for event in log:
            if event.channel != channel:
                others.add(event.channel)
                continue
            try:
                msg = lcmt_iiwa_status.decode(event.data)
            except (ValueError, struct.error) as error:
                k = len(messages.rows)
                raise RobotLogError(
                    None, f"{path}: message {k} on {messages.source} is not an lcmt_iiwa_status ({error})"
                ) from error
            messages.add(msg, event.timestamp * 1000)  # lcm-logger's receive time is in µs
    finally:
        log.close()
    return messages, others


@contextlib.contextmanager
def _named_for_rosbags(path: Path, kind: str) -> Iterator[Path]:
    """``path``, or a symlink to it whose name has the suffix rosbags expects of this kind."""
    suffix = _SUFFIX[kind]
    if path.suffix == suffix:
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="digitact-recording-") as folder:
        link = Path(folder) / f"recording{suffix}"
        link.symlink_to(path.resolve(), target_is_directory=path.is_dir())
        yield link


def read_bag(path: Path, kind: str, topic: str) -> Messages:
    """The LBRState or JointState messages on ``topic`` of a bag (``kind`` from ``detect_format``)."""
    # Imported here: only bags need rosbags.
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    # Used only for bags that carry no type definitions (ROS 2 Humble's .db3), with LBRState added.
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    typestore.register(get_types_from_msg(LBR_STATE_MSG, LBR_STATE))
    what = {"rosbag2": "rosbag2", "db3": "rosbag2 .db3", "mcap": "rosbag2 .mcap", "ros1": "ROS 1 bag"}[kind]
    with _named_for_rosbags(path, kind) as bag_path:
        reader = AnyReader([bag_path], default_typestore=typestore)
        try:
            reader.open()
        except Exception as error:  # a damaged bag fails in many ways inside rosbags and sqlite3
            raise RobotLogError(None, f"{path}: an unreadable {what} ({_one_line(error)})") from error
        try:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                found = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
                raise RobotLogError(None, f"{path}: topic '{topic}' not found (topics: {found})")
            messages = Messages(f"topic '{topic}' ({connections[0].msgtype})", connections[0].msgtype)
            if messages.msgtype not in FIELDS:
                raise RobotLogError(None, f"{path}: {messages.source}: expected {LBR_STATE} or {JOINT_STATE}")
            try:
                for connection, receive_ns, raw in reader.messages(connections=connections):
                    messages.add(reader.deserialize(raw, connection.msgtype), receive_ns)
            except Exception as error:
                k = len(messages.rows)
                raise RobotLogError(None, f"{path}: {messages.source}: message {k}: {_one_line(error)}") from error
        finally:
            reader.close()
    if not messages.rows:
        raise RobotLogError(None, f"{path}: {messages.source}: no messages")
    return messages


def _one_line(error: BaseException) -> str:
    return " ".join(f"{type(error).__name__}: {error}".split())
