"""Bad input across the product, table-driven: each kind gets the right status or error naming the problem,
the server stays up, and a good robot stream running beside the whole table is not disturbed."""

import json
import threading
import time

import grpc
import numpy as np
import pytest
import scipy.io
from service_helpers import EventCollector, fast_log

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import replay_log
from digitact.learning.mat_import import MatImportError, import_mat
from digitact.service.api.server import DigiTactServer
from digitact.service.core.config import ServerConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.logs import RobotLogError, load_robot_log, save_npz_atomic
from digitact.service.recognition.default_model import default_model_dir, load_default_model
from digitact.service.recognition.model import DigitModel, ModelFileError
from digitact.service.recognition.recognizer import DigitRecognizer, recognize_log
from digitact_client.generated import digitact_pb2 as pb

Q = [0.1] * 7
TAU = [0.0] * 7
MAX_BYTES = 16 * 1024


def state(robot_id="fault", *, t=0.0, q=Q, v=(), tau=TAU, n=1, **kwargs) -> pb.RobotState:
    samples = [pb.RobotSample(t=t + k * 1e-3, q=q, v=v, tau_measured=tau) for k in range(n)]
    return pb.RobotState(robot_id=robot_id, samples=pb.SampleList(samples=samples), **kwargs)


def old_format_state() -> pb.RobotState:
    """A message as a client before v1.0.0 built it: its samples in field 2 (now reserved), which this
    server reads as an unknown field: the message carries no samples."""
    sample = pb.RobotSample(t=0.0, q=Q, tau_measured=TAU).SerializeToString()
    return pb.RobotState.FromString(
        pb.RobotState(robot_id="fault").SerializeToString() + bytes([0x12, len(sample)]) + sample
    )


INVALID, EXISTS, EXHAUSTED, NOT_FOUND = (
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.ALREADY_EXISTS,
    grpc.StatusCode.RESOURCE_EXHAUSTED,
    grpc.StatusCode.NOT_FOUND,
)

# (name, messages of one robot stream, status, text the details must contain)
BAD_STREAMS = [
    ("q too short", [state(q=Q[:6])], INVALID, "samples.samples[0].q: expected 7 values, got 6"),
    ("q too long", [state(q=[*Q, 0.0])], INVALID, "samples.samples[0].q: expected 7 values, got 8"),
    ("v wrong length", [state(v=[0.0] * 3)], INVALID, "samples.samples[0].v: expected 7 values, got 3"),
    ("tau missing", [state(tau=[])], INVALID, "samples.samples[0].tau_measured: required"),
    ("tau NaN", [state(tau=[0, 0, 0, float("nan"), 0, 0, 0])], INVALID,
     "samples.samples[0].tau_measured[3]: not a finite"),
    ("q +Inf", [state(q=[float("inf")] * 7)], INVALID, "samples.samples[0].q[0]: not a finite number (inf)"),
    ("q -Inf later in a batch", [state(n=3), state(t=1.0, q=[0, 0, -float("inf"), 0, 0, 0, 0])], INVALID,
     "samples.samples[0].q[2]"),
    ("t NaN", [state(t=float("nan"))], INVALID, "samples.samples[0].t: not a finite number"),
    ("time backwards in a message", [pb.RobotState(robot_id="fault", samples=pb.SampleList(samples=[
        pb.RobotSample(t=1.0, q=Q, tau_measured=TAU), pb.RobotSample(t=0.9, q=Q, tau_measured=TAU)]))],
     INVALID, "samples.samples[1].t: time went backwards"),
    ("time backwards across messages", [state(t=5.0), state(t=4.0)], INVALID,
     "samples.samples[0].t: time went backwards"),
    ("time standing still", [state(t=5.0), state(t=5.0)], INVALID, "stood still"),
    ("empty message", [pb.RobotState(robot_id="fault")], INVALID, "data: unset: a message carries samples or a block"),
    ("samples in the pre-v1 field 2", [old_format_state()], INVALID, "data: unset"),
    ("empty sample list", [pb.RobotState(robot_id="fault", samples=pb.SampleList())], INVALID,
     "samples.samples: empty"),
    ("no robot id", [state("")], INVALID, "robot_id: required"),
    ("bad robot id", [state("robot one/../x")], INVALID, "robot_id: 'robot one/../x' is not"),
    ("robot id changes", [state(), state("other", t=1.0)], INVALID, "robot_id: 'other' on a stream opened as 'fault'"),
    ("duplicate robot id", [state("canary")], EXISTS, "'canary' is already streaming"),
    ("too many samples", [state(n=51)], INVALID, "samples.samples: 51 samples in one message, the limit is 50"),
    ("oversized message", [state(n=150, v=Q)], EXHAUSTED, ""),
    ("unknown reply enum", [state(reply=12)], INVALID, "reply: unknown value 12"),
    ("block: q ragged", [pb.RobotState(robot_id="fault", block=pb.SampleBlock(t=[0.0, 0.001], q=Q * 2 + [0.0],
     tau_measured=TAU * 2))], INVALID, "block.q: 15 values for 2 samples, expected 2 x 7 = 14"),
    ("block: tau NaN", [pb.RobotState(robot_id="fault", block=pb.SampleBlock(t=[0.0], q=Q,
     tau_measured=[0, 0, 0, 0, 0, float("nan"), 0]))], INVALID, "block.tau_measured[5]: not a finite number"),
    ("block: time backwards", [pb.RobotState(robot_id="fault", block=pb.SampleBlock(t=[0.002, 0.001], q=Q * 2,
     tau_measured=TAU * 2))], INVALID, "block.t[1]: time went backwards"),
    ("block: no q", [pb.RobotState(robot_id="fault", block=pb.SampleBlock(t=[0.0], tau_measured=TAU))], INVALID,
     "block.q: required"),
    ("unknown command state", [pb.RobotState(robot_id="fault", command_status=[pb.CommandStatus(state=99)])],
     INVALID, "command_status[0].state: unknown value 99"),
    ("q 1e154", [state(n=3), state(t=1.0, q=[0.1, 1e154, 0.1, 0.1, 0.1, 0.1, 0.1])], INVALID,
     "samples.samples[0].q[1]: 1e+154 rad is outside [-2.29, 2.29] rad (joint limit ± 0.2)"),
    ("tau 1e300", [state(tau=[0, 0, 0, 0, 0, 1e300, 0])], INVALID,
     "samples.samples[0].tau_measured[5]: 1e+300 N·m is outside [-120, 120] N·m (3 × the effort limit)"),
    ("block: q 1e154", [pb.RobotState(robot_id="fault", block=pb.SampleBlock(t=[0.0, 0.001], q=Q + [1e154] * 7,
     tau_measured=TAU * 2))], INVALID, "block.q[7]: 1e+154 rad is outside [-3.17, 3.17] rad"),
    ("t 1e300", [state(t=1e300)], INVALID, "samples.samples[0].t: 1e+300 s is outside (-1e+10, 1e+10) s"),
]  # fmt: skip


@pytest.fixture(scope="module")
def server(model):
    config = ServerConfig(port=0)
    config.service.limits.max_samples_per_message = 50
    config.service.limits.max_message_bytes = MAX_BYTES
    server = DigiTactServer(config, core=DigiTactCore(config.service, robot_model=model))
    server.start()
    yield server
    server.stop(0)


@pytest.fixture(scope="module")
def canary(server, q_home, model):
    """A good robot streaming real-time-ish beside the whole table; it must get all its digits."""
    log = fast_log(q_home, [3, 1, 4], seed=31)
    client = DigiTactClient(server.target)
    collector = EventCollector(client, ["canary"], ["digit"])
    outcome = {}
    thread = threading.Thread(target=lambda: outcome.update(r=replay_log(client, "canary", log, speed=3.0)))
    thread.start()
    time.sleep(1.0)
    yield
    thread.join(120)
    time.sleep(1.0)
    digits = [e.payload.digit for e in collector.finish(0.0)]
    client.close()
    assert outcome["r"].samples == log.num_samples
    # All its digits: every one the chain reads from the same log offline (right or not: how well the
    # model reads them is the model's report, not this test's).
    offline = recognize_log(DigitRecognizer(model, load_default_model()), log)["digits"]
    assert len(digits) == 3 and digits == [d["digit"] for d in offline]


@pytest.fixture()
def client(server):
    with DigiTactClient(server.target) as client:
        yield client


@pytest.mark.parametrize(("name", "messages", "code", "text"), BAD_STREAMS, ids=[b[0] for b in BAD_STREAMS])
def test_bad_robot_streams(name, messages, code, text, client, canary):
    assert (len(messages[-1].SerializeToString()) > MAX_BYTES) == (code == EXHAUSTED)
    with pytest.raises(grpc.RpcError) as error:
        list(client.raw_stream(messages))
    assert error.value.code() == code, error.value.details()
    assert text in error.value.details()
    assert client.health() == "SERVING"
    assert "fault" not in client.info().connected_robots  # the session is gone with its stream


def test_after_an_absurd_sample_the_robot_streams_again_and_gets_its_digits(client, canary, q_home):
    """The stream that sent q = 1e154 ends with INVALID_ARGUMENT (the canary beside it goes on); the same
    robot's next stream is a fresh session that finds its digits."""
    with pytest.raises(grpc.RpcError) as error:
        list(client.raw_stream([state("comeback", n=3), state("comeback", t=1.0, q=[1e154] * 7)]))
    assert error.value.code() == INVALID and "samples.samples[0].q[0]: 1e+154 rad" in error.value.details()
    log = fast_log(q_home, [7], seed=5)
    collector = EventCollector(client, ["comeback"], ["digit"])
    replay_log(client, "comeback", log, speed=0.0)
    assert [e.payload.digit for e in collector.finish(1.0)] == [7]


def test_unknown_fields_are_ignored_as_protobuf_intends(client, canary):
    """A newer client may send fields this server does not know: they are skipped, not refused."""
    message = state("newer-client", n=2)
    wire = message.SerializeToString() + bytes([0xA8, 0x06, 0x01])  # field 101, varint 1: unknown here
    parsed = pb.RobotState.FromString(wire)
    assert len(parsed.samples.samples) == 2
    assert len(list(client.raw_stream([parsed]))) == 2


BAD_CALLS = [
    ("subscribe: unknown kind", lambda c: list(c._stub.SubscribeEvents(pb.SubscribeRequest(kinds=[42]))),
     INVALID, "kinds[0]: unknown value 42"),
    ("subscribe: bad robot id", lambda c: list(c._stub.SubscribeEvents(pb.SubscribeRequest(robot_ids=["a b"]))),
     INVALID, "robot_ids[0]"),
    ("classify: wrong channels", lambda c: c.classify(np.zeros((50, 3)), ["Fx", "Fy", "Fz"]), INVALID,
     "channels: the model needs Mx, My, Mz"),
    ("classify: NaN", lambda c: c.classify(np.full((50, 6), np.nan), ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]),
     INVALID, "values: not all finite"),
    ("classify: ragged", lambda c: c._stub.Classify(pb.Segment(channels=["Fx", "Fy", "Fz", "Mx", "My", "Mz"],
     values=[0.0] * 13)), INVALID, "values: 13 values do not make whole rows of 6"),
    ("classify: 3.4e38", lambda c: c.classify(np.full((50, 6), 3.4e38), ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]),
     INVALID, "values[0]: 3.4e+38 N (sample 0, Fx) is outside [-1e+04, 1e+04] N"),
    ("command: no listener", lambda c: c._stub.SendCommand(pb.RobotCommand(robot_id="ghost", kind=2)), NOT_FOUND,
     "'ghost' has no command subscription"),
    ("command: no kind", lambda c: c._stub.SendCommand(pb.RobotCommand(robot_id="ghost")), INVALID,
     "kind: required, one of move_to (1), stop (2)"),
    ("command: unknown kind", lambda c: c._stub.SendCommand(pb.RobotCommand(robot_id="ghost", kind=77)), INVALID,
     "kind: unknown value 77"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "call", "code", "text"), BAD_CALLS, ids=[b[0] for b in BAD_CALLS])
def test_bad_calls(name, call, code, text, client, canary):
    with pytest.raises(grpc.RpcError) as error:
        call(client)
    assert error.value.code() == code and text in error.value.details(), error.value.details()


def test_bad_move_and_a_second_command_subscription(client, canary):
    stop = threading.Event()
    commands = client.commands("listener", stop=stop)
    reader = threading.Thread(target=lambda: list(commands), daemon=True)
    reader.start()
    time.sleep(0.3)
    try:
        with pytest.raises(grpc.RpcError) as error:
            client._stub.SendCommand(pb.RobotCommand(robot_id="listener", kind=1, q=[0.0] * 5, duration_s=1.0))
        assert error.value.code() == INVALID and "q: expected 7 values for move_to, got 5" in error.value.details()
        with pytest.raises(grpc.RpcError) as error:
            list(client._stub.SubscribeCommands(pb.CommandSubscription(robot_id="listener")))
        assert error.value.code() == EXISTS
    finally:
        stop.set()
        reader.join(5)


# --- files: robot logs, .mat files, model folders ------------------------------------------------


def _log_file(tmp_path, **arrays):
    n = 50
    base = {"t": np.arange(n) * 1e-3, "q": np.zeros((n, 7)), "tau_measured": np.zeros((n, 7))}
    return save_npz_atomic(tmp_path / "log.npz", base | arrays)


def _truncated(tmp_path):
    path = _log_file(tmp_path)
    path.write_bytes(path.read_bytes()[:200])
    return path


def _model_copy(tmp_path, edit):
    folder = tmp_path / "model"
    folder.mkdir()
    for name in ("model.json", "weights.pt"):
        (folder / name).write_bytes((default_model_dir() / name).read_bytes())
    edit(folder)
    return folder


def _other_channels(folder):
    document = json.loads((folder / "model.json").read_text())
    document["classifier"]["channels"] = "wrench+tau"
    (folder / "model.json").write_text(json.dumps(document))


BAD_FILES = [
    ("log: truncated", lambda p: load_robot_log(_truncated(p)), RobotLogError, "not a readable"),
    ("log: not a zip", lambda p: load_robot_log(_write(p / "x.npz", b"hello")), RobotLogError,
     "x.npz: not an .npz (zip) file: it is text"),
    ("log: q with 6 joints", lambda p: load_robot_log(_log_file(p, q=np.zeros((50, 6)))), RobotLogError,
     "key 'q': has 6 joints, expected 7"),
    ("log: time backwards", lambda p: load_robot_log(_log_file(p, t=np.arange(50)[::-1] * 1e-3)), RobotLogError,
     "key 't'"),
    ("log: NaN torque", lambda p: load_robot_log(_log_file(p, tau_measured=np.full((50, 7), np.nan))),
     RobotLogError, "key 'tau_measured'"),
    ("mat: corrupt", lambda p: import_mat(_write(p / "x.mat", b"MATLAB 5.0 MAT-file" + b"\0" * 20)), MatImportError,
     "not a readable MATLAB file"),
    ("mat: unknown layout", lambda p: import_mat(_mat(p, {"hello": np.zeros(3)})), MatImportError, "hello"),
    ("model: corrupt weights", lambda p: DigitModel.load(_model_copy(p, lambda f: _write(f / "weights.pt", b"xx"))),
     ModelFileError, "not a readable weights file"),
    ("model: for other channels", lambda p: DigitModel.load(_model_copy(p, _other_channels)), ModelFileError,
     "normalization for 8 channels, but model.json says 13"),  # the shipped model reads wrench+touch (8)
    ("model: wrong format version", lambda p: DigitModel.load(_model_copy(p, lambda f: _write(
        f / "model.json", json.dumps({"format_version": 99}).encode()))), ModelFileError, "format_version 99"),
]  # fmt: skip


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


def _mat(tmp_path, variables):
    path = tmp_path / "x.mat"
    scipy.io.savemat(path, variables)
    return path


@pytest.mark.parametrize(("name", "load", "error", "text"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_files(name, load, error, text, tmp_path):
    with pytest.raises(error) as raised:
        load(tmp_path)
    assert text in str(raised.value)
