"""Real robots' recordings: Drake's LCM logs and lbr-stack's ROS bags read back as the robot log they hold.

One simulated session (digits 3, 1, 4, an arm tap and a double tap) is written in each format the way
the robot's stack writes it; each must come back with the same t, q, v and torques, tell its format by
content, and give the same digits and touches; every bad file gives one error line and exit code 2.
"""

import gzip
import json
import shutil
from pathlib import Path

import lcm
import numpy as np
import pytest
from drake import lcmt_iiwa_status
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaStatusSender
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from digitact.cli import main
from digitact.clients.simulation.scenarios import home_pose
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.logs import RobotLog, RobotLogError, save_npz_atomic, validate_robot_log
from digitact.service.models import RobotModel
from digitact.service.recordings import JOINT_STATE, LBR_STATE, LBR_STATE_MSG, load_recording

T0_NS = 1_797_240_600 * 10**9 + 123_456_789  # 2026-12-14 09:30 UTC: a wall-clock stamp, as robots write
RECEIVE_DELAY_NS = 150_000  # the logger receives each message a little after its stamp


@pytest.fixture(scope="module")
def source() -> tuple[RobotLog, dict]:
    """The session as the simulator logs it, plus a stand-in for the robot's own tau_ext."""
    log, labels = fast_session_log(
        home_pose(RobotModel()), [3, 1, 4], seed=2, arm_touches=(("tap", 4), ("double_tap", 3))
    )
    # Distinct values in every sample and joint check the mapping; the fast path's arm stands still
    # (v = 0), and 1e-9 rad/s changes nothing the estimator does.
    v = log.v + np.random.default_rng(0).normal(0.0, 1e-9, log.v.shape)
    tau_ext = 0.1 * log.tau_measured + 0.5
    return validate_robot_log({**log.arrays(), "v": v, "tau_ext": tau_ext}), labels


def stamps_ns(log: RobotLog) -> np.ndarray:
    return T0_NS + np.round(log.t * 1e9).astype(np.int64)


def status_message(utime: int, q, v, tau, tau_ext, joints: int = 7) -> lcmt_iiwa_status:
    zero = np.zeros(joints)
    v, tau_ext = (zero if x is None else x for x in (v, tau_ext))
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = int(utime), joints
    msg.joint_position_measured = list(q)
    msg.joint_velocity_estimated = list(v)
    msg.joint_position_commanded = list(q)
    msg.joint_position_ipo = list(q)
    msg.joint_torque_measured = list(tau)
    msg.joint_torque_commanded = list(tau)
    msg.joint_torque_external = list(tau_ext)
    return msg


def write_lcm(path: Path, log: RobotLog, *, channel: str = "IIWA_STATUS", utime=None) -> Path:
    """An lcm-logger file: lcmt_iiwa_status per sample, with another channel's messages in between."""
    events = lcm.EventLog(str(path), "w", overwrite=True)
    utimes = (stamps_ns(log) // 1000) if utime is None else utime
    for k, (_, q, v, tau, tau_ext) in enumerate(log.batch().rows()):
        receive_us = int(utimes[k]) + RECEIVE_DELAY_NS // 1000
        events.write_event(receive_us, channel, status_message(utimes[k], q, v, tau, tau_ext).encode())
        if k % 50 == 0:
            events.write_event(receive_us + 10, "OTHER_ROBOT_NOISE", bytes(range(k % 200)))
    events.close()
    return path


def ros2_typestore():
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    typestore.register(get_types_from_msg(LBR_STATE_MSG, LBR_STATE))
    return typestore


def lbr_states(typestore, log: RobotLog, stamps=None):
    """(receive ns, LBRState) per sample, as lbr_fri_ros2_stack publishes /lbr/state."""
    LBRState = typestore.types[LBR_STATE]
    stamps = stamps_ns(log) if stamps is None else stamps
    for k, (_, q, _v, tau, tau_ext) in enumerate(log.batch().rows()):
        sec, nsec = divmod(int(stamps[k]), 10**9)
        zero = np.zeros(7)
        yield (
            int(stamps[k]) + RECEIVE_DELAY_NS,
            LBRState(0.001, 4, 4, 0, 2, 1, 1, 0, 1, sec, nsec, q, q, tau, zero, tau_ext, q, 0.0),
        )


def joint_states(typestore, log: RobotLog, *, joints: int = 7, stamps=None, effort: bool = True):
    """(receive ns, JointState) per sample, as lbr-stack's joint_state_broadcaster publishes."""
    types = typestore.types
    stamps = stamps_ns(log) if stamps is None else stamps
    names = [f"lbr_A{j + 1}" for j in range(joints)]
    for k, (_, q, v, tau, _tau_ext) in enumerate(log.batch().rows()):
        sec, nsec = divmod(int(stamps[k]), 10**9)
        header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec, nsec), frame_id="")
        yield (
            int(stamps[k]) + RECEIVE_DELAY_NS if stamps[k] else T0_NS + k * 1_000_000,
            types[JOINT_STATE](header, names, q[:joints], v[:joints], tau[:joints] if effort else np.zeros(0)),
        )


def write_bag2(folder: Path, topic: str, messages, *, storage=StoragePlugin.SQLITE3) -> Path:
    typestore = ros2_typestore()
    with Writer(folder, version=9, storage_plugin=storage) as writer:
        connection = None
        for receive_ns, msg in messages:
            if connection is None:
                connection = writer.add_connection(topic, msg.__msgtype__, typestore=typestore)
            writer.write(connection, receive_ns, typestore.serialize_cdr(msg, msg.__msgtype__))
    return folder


@pytest.fixture(scope="module")
def files(tmp_path_factory, source) -> dict[str, Path]:
    """The session in each format (named as the stacks name them, or misleadingly)."""
    log, _ = source
    folder = tmp_path_factory.mktemp("recordings")
    typestore = ros2_typestore()
    out = {
        "npz": save_npz_atomic(folder / "session.npz", log.arrays()),
        "lcm": write_lcm(folder / "lcmlog-2026-12-14.00", log),
        "lbr_db3_folder": write_bag2(folder / "rosbag2_2026_12_14", "/lbr/state", lbr_states(typestore, log)),
        "joint_states": write_bag2(folder / "joints", "/lbr/joint_states", joint_states(typestore, log)),
    }
    mcap_folder = write_bag2(folder / "mcap_bag", "/lbr/state", lbr_states(typestore, log), storage=StoragePlugin.MCAP)
    out["mcap"] = Path(shutil.copy(next(mcap_folder.glob("*.mcap")), folder / "state.mcap"))
    return out


def check_same(read: RobotLog, log: RobotLog, *, t_atol: float, v: bool, tau_ext: bool) -> None:
    assert read.num_samples == log.num_samples
    np.testing.assert_allclose(read.t, log.t - log.t[0], rtol=0, atol=t_atol)
    np.testing.assert_array_equal(read.q, log.q)
    np.testing.assert_array_equal(read.tau_measured, log.tau_measured)
    if v:
        np.testing.assert_array_equal(read.v, log.v)
    else:
        assert read.v is None
    if tau_ext:
        np.testing.assert_array_equal(read.tau_ext, log.tau_ext)
    else:
        assert read.tau_ext is None


def test_an_lcm_log_reads_back_to_the_microsecond(files, source):
    log, _ = source
    read = load_recording(files["lcm"])
    check_same(read, log, t_atol=1e-6, v=True, tau_ext=True)
    assert int(read.extras["t0_ns"]) == T0_NS // 1000 * 1000
    assert str(read.extras["time_source"]) == "utime" and str(read.extras["recording_format"]) == "lcm"
    assert load_recording(files["lcm"], no_velocity=True).v is None


@pytest.mark.parametrize("kind", ["lbr_db3_folder", "mcap"])
def test_lbr_state_bags_read_back_to_the_nanosecond(files, source, kind):
    log, _ = source
    read = load_recording(files[kind])
    check_same(read, log, t_atol=1e-9, v=False, tau_ext=True)
    assert int(read.extras["t0_ns"]) == T0_NS


def test_a_joint_state_topic_reads_back_with_its_velocity(files, source):
    log, _ = source
    read = load_recording(files["joint_states"], topic="/lbr/joint_states")
    check_same(read, log, t_atol=1e-9, v=True, tau_ext=False)
    assert str(read.extras["time_source"]) == "header.stamp"


def test_formats_are_told_by_content_not_name(files, source, tmp_path):
    log, _ = source
    lcm_as_npz = shutil.copy(files["lcm"], tmp_path / "data.npz")
    np.testing.assert_array_equal(load_recording(lcm_as_npz).q, log.q)
    db3 = next(files["lbr_db3_folder"].glob("*.db3"))
    for path in (
        shutil.copy(db3, tmp_path / "lbr_state.bin"),  # a bare .db3 under another name
        files["lbr_db3_folder"] / "metadata.yaml",  # the bag's metadata file stands for its folder
        shutil.copytree(files["lbr_db3_folder"], tmp_path / "odd.bag"),  # a rosbag2 folder named like ROS 1's
    ):
        np.testing.assert_array_equal(load_recording(path).tau_ext, log.tau_ext)
    np.testing.assert_array_equal(load_recording(files["npz"], no_velocity=True).q, log.q)


def test_a_ros1_bag_with_joint_states(tmp_path, source):
    log, _ = source
    short = validate_robot_log({k: v[:200] for k, v in log.arrays().items()})
    typestore = get_typestore(Stores.ROS1_NOETIC)
    types = typestore.types
    path = tmp_path / "iiwa.bag"
    with Ros1Writer(path) as writer:
        connection = writer.add_connection("/lbr/joint_states", JOINT_STATE, typestore=typestore)
        for k, (stamp, (_, q, v, tau, _)) in enumerate(zip(stamps_ns(short), short.batch().rows(), strict=True)):
            sec, nsec = divmod(int(stamp), 10**9)
            header = types["std_msgs/msg/Header"](k, types["builtin_interfaces/msg/Time"](sec, nsec), "")
            msg = types[JOINT_STATE](header, [f"A{j + 1}" for j in range(7)], q, v, tau)
            writer.write(connection, int(stamp), typestore.serialize_ros1(msg, JOINT_STATE))
    renamed = shutil.copy(path, tmp_path / "recording")
    check_same(load_recording(renamed, topic="/lbr/joint_states"), short, t_atol=1e-9, v=True, tau_ext=False)


def test_unstamped_messages_take_the_receive_time_and_repeats_are_dropped(tmp_path, source):
    log, _ = source
    short = validate_robot_log({k: v[:100] for k, v in log.arrays().items()})
    zero = np.zeros(short.num_samples, np.int64)
    path = write_bag2(tmp_path / "unstamped", "/lbr/joint_states", joint_states(ros2_typestore(), short, stamps=zero))
    read = load_recording(path, topic="/lbr/joint_states")
    np.testing.assert_allclose(read.t, short.t, atol=1e-9)
    assert "receive time" in str(read.extras["time_source"])
    # A driver that publishes one FRI sample twice: the repeat goes, the first stays.
    utime = stamps_ns(short) // 1000
    utime[5] = utime[4]
    read = load_recording(write_lcm(tmp_path / "repeats", short, utime=utime))
    assert read.num_samples == short.num_samples - 1 and int(read.extras["duplicates_dropped"]) == 1
    np.testing.assert_array_equal(read.q, np.delete(short.q, 5, axis=0))


@pytest.mark.parametrize("kind", ["lcm", "lbr_db3_folder"])
def test_recognize_finds_the_same_digits_in_a_recording_as_in_its_npz(kind, files, source, tmp_path, capsys):
    _, labels = source
    events = {}
    for name in ("npz", kind):
        out = tmp_path / f"{name}.json"
        assert main(["recognize", str(files[name]), "-o", str(out)]) == 0
        events[name] = json.loads(out.read_text())
    assert [d["digit"] for d in events[kind]["digits"]] == labels["label_digit"].tolist() == [3, 1, 4]
    touches = [(e["kind"], e["link"]) for e in events[kind]["touches"]]
    assert touches == [(e["kind"], e["link"]) for e in events["npz"]["touches"]]
    assert ("arm_tap", 4) in touches and ("arm_double_tap", 3) in touches
    for a, b in zip(events[kind]["digits"], events["npz"]["digits"], strict=True):
        assert a["digit"] == b["digit"]
        assert a["t_start"] == pytest.approx(b["t_start"], abs=1.5e-3)  # within one sample
        assert a["t_end"] == pytest.approx(b["t_end"], abs=1.5e-3)
    assert "3 digit(s) [314]" in capsys.readouterr().out


def test_estimate_takes_the_recording_options(files, source, tmp_path, capsys):
    log, _ = source
    short = validate_robot_log({k: v[:1500] for k, v in log.arrays().items()})
    other_channel = write_lcm(tmp_path / "left_arm", short, channel="IIWA_STATUS_LEFT")
    assert main(["estimate", str(other_channel), "-o", str(tmp_path / "a.npz"), "--channel", "IIWA_STATUS_LEFT"]) == 0
    assert "estimated 1500 samples" in capsys.readouterr().out
    args = ["estimate", str(files["joint_states"]), "-o", str(tmp_path / "b.npz"), "--topic", "/lbr/joint_states"]
    assert main([*args, "--no-velocity"]) == 0
    assert "no v in the log" in capsys.readouterr().out
    assert main(["estimate", str(files["mcap"]), "-o", str(tmp_path / "c.npz"), "--mode", "passthrough"]) == 0


def _short(source, n: int = 20) -> RobotLog:
    return validate_robot_log({k: v[:n] for k, v in source[0].arrays().items()})


def _lcm_channels(p: Path, source) -> str:
    events = lcm.EventLog(str(p / "lcmlog-x"), "w")
    for channel in ("FOO", "BAR"):
        events.write_event(1, channel, b"hello")
    events.close()
    return str(p / "lcmlog-x")


def _lcm_foreign_type(p: Path, source) -> str:
    events = lcm.EventLog(str(p / "lcmlog-y"), "w")
    events.write_event(1, "IIWA_STATUS", b"12345678 not a status")
    events.close()
    return str(p / "lcmlog-y")


def _lcm_nan(p: Path, source) -> str:
    log = _short(source)
    q = log.q.copy()
    q[3, 1] = np.nan
    return str(write_lcm(p / "nan", RobotLog(t=log.t, q=q, tau_measured=log.tau_measured, v=log.v)))


def _lcm_back_in_time(p: Path, source) -> str:
    log = _short(source)
    utime = stamps_ns(log) // 1000
    utime[3] = utime[1]
    return str(write_lcm(p / "back", log, utime=utime))


def _gzip(p: Path, source) -> str:
    (p / "x.bin").write_bytes(gzip.compress(b"some robot data"))
    return str(p / "x.bin")


def _empty(p: Path, source) -> str:
    (p / "empty").write_bytes(b"")
    return str(p / "empty")


def _bag_without_topic(p: Path, source) -> str:
    return str(write_bag2(p / "bag", "/lbr/joint_states", joint_states(ros2_typestore(), _short(source))))


def _six_joints(p: Path, source) -> str:
    return str(write_bag2(p / "bag", "/lbr/state", joint_states(ros2_typestore(), _short(source), joints=6)))


def _no_effort(p: Path, source) -> str:
    return str(write_bag2(p / "bag", "/lbr/state", joint_states(ros2_typestore(), _short(source), effort=False)))


def _foreign_topic_type(p: Path, source) -> str:
    String = ros2_typestore().types["std_msgs/msg/String"]
    return str(write_bag2(p / "bag", "/lbr/state", [(1, String("hello")), (2, String("robot"))]))


def _folder_without_metadata(p: Path, source) -> str:
    (p / "not_a_bag").mkdir()
    (p / "not_a_bag" / "notes.txt").write_text("hello")
    return str(p / "not_a_bag")


def _damaged_db3(p: Path, source) -> str:
    (p / "broken.db3").write_bytes(b"SQLite format 3\x00" + b"\xff" * 200)
    return str(p / "broken.db3")


BAD_FILES = [
    ("LCM log, other channels", _lcm_channels,
     "lcmlog-x: an LCM log with no IIWA_STATUS messages (channels found: BAR, FOO)"),
    ("LCM log, other type", _lcm_foreign_type, "message 0 on channel 'IIWA_STATUS' (lcmt_iiwa_status) is not an"),
    ("LCM log, NaN", _lcm_nan,
     "key 'q' (from joint_position_measured): holds 1 NaN/Inf value(s), the first at sample 3, joint 2"),
    ("LCM log, time back", _lcm_back_in_time, "time goes back at message 3"),
    ("gzip", _gzip,
     "x.bin: not a robot recording (expected .npz, an LCM log, a rosbag2 or ROS 1 bag; the file starts with 0x1f8b"),
    ("empty file", _empty, "(expected .npz, an LCM log, a rosbag2 or ROS 1 bag; the file is empty)"),
    ("bag without the topic", _bag_without_topic, "bag: topic '/lbr/state' not found (topics: /lbr/joint_states)"),
    ("JointState, 6 joints", _six_joints, "(sensor_msgs/msg/JointState): message 0 has 6 joints in position, expected"),
    ("JointState, no effort", _no_effort, "key 'tau_measured' (from effort): missing"),
    ("topic of another type", _foreign_topic_type, "(std_msgs/msg/String): expected lbr_fri_idl/msg/LBRState or"),
    ("folder, no metadata", _folder_without_metadata, "not_a_bag: a folder without metadata.yaml"),
    ("damaged .db3", _damaged_db3, "broken.db3: an unreadable rosbag2 .db3"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "make", "message"), BAD_FILES, ids=[c[0] for c in BAD_FILES])
@pytest.mark.parametrize("command", ["estimate", "recognize", "replay", "check-signals"])
def test_bad_recordings_are_one_line_and_exit_code_2(case, make, message, command, source, tmp_path, capsys):
    path = make(tmp_path, source)
    if command == "replay" and case == "JointState, no effort":
        message = "missing, and so is tau_measured"  # replay takes tau_ext alone, and there is none either
    with pytest.raises(RobotLogError) as error:
        load_recording(path, require_tau_measured=command != "replay")
    assert message in str(error.value)
    extra = {"estimate": ["-o", str(tmp_path / "o.npz")], "recognize": ["-o", str(tmp_path / "o.json")]}
    assert main([command, path, *extra.get(command, [])]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"digitact {command}: error: {path}: ") and message in err, err


def test_drakes_iiwa_status_sender_keeps_the_torque_sign(tmp_path):
    """Drake's driver path: IiwaStatusSender copies torque_measured unchanged (Drake's simulated iiwa feeds it
    the actuation, the project's sign), and load_recording hands it over unchanged too."""
    tau = np.array([-1.5, 42.0, -3.25, -17.0, 0.5, 2.0, -0.125])
    tau_ext = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7])
    q = np.linspace(-0.5, 0.5, 7)
    builder = DiagramBuilder()
    sender = builder.AddSystem(IiwaStatusSender())
    bus = DrakeLcm("memq://")
    publisher = builder.AddSystem(
        LcmPublisherSystem.Make("IIWA_STATUS", lcmt_iiwa_status, bus, use_cpp_serializer=True)
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    for name in ("position_commanded", "position_measured", "torque_commanded", "torque_measured", "torque_external"):
        builder.ExportInput(sender.GetInputPort(name), name)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    for name, value in (
        ("position_commanded", q),
        ("position_measured", q),
        ("torque_commanded", np.zeros(7)),  # differs from torque_measured: the message must carry the latter
        ("torque_measured", tau),
        ("torque_external", tau_ext),
    ):
        diagram.GetInputPort(name).FixValue(context, value)
    encoded: list[bytes] = []
    bus.Subscribe("IIWA_STATUS", encoded.append)
    events = lcm.EventLog(str(tmp_path / "lcmlog-sim.00"), "w")
    for k in range(3):
        diagram.GetInputPort("position_measured").FixValue(context, q + 0.01 * k)  # the arm moves
        context.SetTime(0.005 * k)  # the driver's 5 ms period; utime is the context time
        diagram.ForcedPublish(context)
        bus.HandleSubscriptions(0)
        events.write_event(1_000_000 + 5000 * k, "IIWA_STATUS", encoded[-1])
    events.close()
    assert lcmt_iiwa_status.decode(encoded[0]).joint_torque_measured == tuple(tau)
    read = load_recording(tmp_path / "lcmlog-sim.00")
    np.testing.assert_array_equal(read.tau_measured, np.tile(tau, (3, 1)))
    np.testing.assert_array_equal(read.tau_ext, np.tile(tau_ext, (3, 1)))
    np.testing.assert_allclose(read.t, [0.0, 0.005, 0.01], atol=1e-9)
    np.testing.assert_array_equal(read.q, q + 0.01 * np.arange(3)[:, None])
    assert read.v is None  # velocity_estimated unconnected: zeros while q moves, which mean "none"
