"""A client in another language, written only from the .proto, gets what the Python client gets.

The same recorded log (three digits drawn on the pad and a tap on the arm) goes to one server twice:
from the Python client library, then from node_client.js (Node.js on @grpc/grpc-js with
@grpc/proto-loader, loading proto/digitact/v1/digitact.proto at run time). Each also subscribes to
its robot's events. The test compares the digits, the touch events and the number of replies.

The Node packages come from npm (`npm ci` with the committed package-lock.json into
tests/interop/node_modules, skipped when the installed tree is already that lock's). The test is
skipped only where node or npm is missing.
"""

import contextlib
import fcntl
import hashlib
import json
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from service_helpers import EventCollector, running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches
from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.core.core import DigiTactCore
from digitact.service.logs import RobotLog
from digitact_client.events import DigitEvent, RobotConnection, TouchEvent

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PROTO = REPO / "proto" / "digitact" / "v1" / "digitact.proto"
NODE_CLIENT = HERE / "node_client.js"
LOCK = HERE / "package-lock.json"
NODE_MODULES = HERE / "node_modules"
# Written after a successful `npm ci`: the hash of the manifest and lock it installed.
STAMP = NODE_MODULES / ".digitact-installed"

NODE = shutil.which("node")
NPM = shutil.which("npm")
pytestmark = pytest.mark.skipif(
    NODE is None or NPM is None,
    reason=f"the Node.js interop test needs node and npm on PATH (node: {NODE or 'missing'}, npm: {NPM or 'missing'})",
)

DIGITS = [2, 5, 8]
ARM_TAP_LINK = 4
BLOCK = 25  # samples per SampleBlock, the same for both clients so only the language differs
TIME_TOLERANCE_S = 1e-3  # one sample at 1 kHz


def _lock_digest() -> str:
    return hashlib.sha256((HERE / "package.json").read_bytes() + LOCK.read_bytes()).hexdigest()


@contextlib.contextmanager
def _exclusive(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path``, so that two test processes never run `npm ci` into one tree at once."""
    with path.open("rb") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@pytest.fixture(scope="module")
def node_packages() -> Path:
    """tests/interop/node_modules as the committed lock pins it (installed by `npm ci` when it is not)."""
    with _exclusive(LOCK):
        digest = _lock_digest()
        if STAMP.is_file() and STAMP.read_text().strip() == digest:
            return NODE_MODULES
        # --ignore-scripts: the client needs no install step (protobufjs's postinstall only checks its CLI);
        # --prefer-offline: npm's own cache serves what it has without asking the registry again.
        install = subprocess.run(
            [NPM, "ci", "--ignore-scripts", "--prefer-offline", "--no-audit", "--no-fund", "--loglevel=error"],
            cwd=HERE,
            capture_output=True,
            text=True,
            timeout=300,
        )
        if install.returncode != 0:
            pytest.fail(f"npm ci in {HERE} failed ({install.returncode}):\n{(install.stdout + install.stderr)[-3000:]}")
        STAMP.write_text(digest + "\n")
    return NODE_MODULES


@pytest.fixture(scope="module")
def recorded_log(q_home: np.ndarray) -> RobotLog:
    """About 20 s at 1 kHz on the fast path: the three digits, then a tap on an arm link."""
    log, _ = fast_session_log(q_home, DIGITS, seed=11, arm_touches=(("tap", ARM_TAP_LINK),))
    return log


def write_log_for_node(log: RobotLog, folder: Path) -> Path:
    """``log`` as raw little-endian float64 files (q and torques row by row) and a manifest naming them."""
    folder.mkdir(parents=True, exist_ok=True)
    columns = {"t": log.t, "q": log.q, "v": log.v, "tau_measured": log.tau_measured, "tau_ext": log.tau_ext}
    arrays = {}
    for name, values in columns.items():
        if values is None:  # the Python client sends no such column either
            continue
        np.ascontiguousarray(values, dtype="<f8").tofile(folder / f"{name}.f64")
        arrays[name] = f"{name}.f64"
    manifest = {"num_samples": int(log.num_samples), "joints": int(log.q.shape[1]), "arrays": arrays}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


def robot_stream_ended(robot_id: str) -> Callable[[list], bool]:
    """Whether the events so far include ``robot_id``'s "disconnected", which comes after all its others."""
    return lambda events: any(
        isinstance(e.payload, RobotConnection) and not e.payload.connected and e.robot_id == robot_id for e in events
    )


def run_node_client(target: str, log_folder: Path, robot_id: str) -> list[dict]:
    """Runs node_client.js against ``target``; its JSON lines (fails the test on a non-zero exit)."""
    result = subprocess.run(
        [NODE, str(NODE_CLIENT), "--target", target, "--proto", str(PROTO), "--log", str(log_folder),
         "--robot-id", robot_id, "--block", str(BLOCK), "--reply", "ESTIMATE_REPLY_EACH_SAMPLE",
         "--timeout-s", "60"],
        cwd=HERE,
        capture_output=True,
        text=True,
        timeout=90,
    )  # fmt: skip
    assert result.returncode == 0, f"node client failed ({result.returncode}):\n{result.stderr[-3000:]}"
    return [json.loads(line) for line in result.stdout.splitlines() if line.strip()]


def test_a_node_client_gets_the_same_digits_touches_and_replies(node_packages, model, recorded_log, tmp_path):
    """The Python client streams the log and subscribes, then the Node client does the same on the same server."""
    log_folder = write_log_for_node(recorded_log, tmp_path / "log")
    with running_server(DigiTactCore(robot_model=model)) as server, DigiTactClient(server.target) as client:
        collector = EventCollector(client, ["py-robot"], until=robot_stream_ended("py-robot"))
        batches = log_batches(recorded_log, BLOCK, speed=0)
        python_replies = list(client.stream_robot_state("py-robot", batches, reply="each_sample"))
        python_events = collector.wait(15.0)
        assert collector.error is None, collector.error
        node_lines = run_node_client(server.target, log_folder, "node-robot")

    python_digits = [e.payload for e in python_events if isinstance(e.payload, DigitEvent)]
    python_touches = [e.payload for e in python_events if isinstance(e.payload, TouchEvent)]
    node_digits = [line for line in node_lines if line["type"] == "digit"]
    node_touches = [line for line in node_lines if line["type"] == "touch"]

    # The reference is not vacuous: the Python client read the digits drawn and the arm tap.
    assert [d.digit for d in python_digits] == DIGITS
    assert "arm_tap" in [t.kind for t in python_touches]

    # The Node client was subscribed before it streamed, and only ever saw its own robot.
    assert node_lines[0]["type"] == "subscribed", node_lines[:3]
    assert {line["robot_id"] for line in node_digits + node_touches} == {"node-robot"}

    # The same digits in the same order, the same verdicts and the same touch times.
    assert [d["digit"] for d in node_digits] == [d.digit for d in python_digits]
    assert [d["rejected"] for d in node_digits] == [d.rejected for d in python_digits]
    for node, python in zip(node_digits, python_digits, strict=True):
        assert node["t_start"] == pytest.approx(python.t_start, abs=TIME_TOLERANCE_S)
        assert node["t_end"] == pytest.approx(python.t_end, abs=TIME_TOLERANCE_S)

    # The same touch events: kinds by name (TOUCH_KIND_ARM_TAP on the wire is "arm_tap" in Python), in order.
    assert [t["kind"].lower() for t in node_touches] == [t.kind for t in python_touches]
    for node, python in zip(node_touches, python_touches, strict=True):
        assert node["t_start"] == pytest.approx(python.t_start, abs=TIME_TOLERANCE_S), (node, python)
        assert node["t_end"] == pytest.approx(python.t_end, abs=TIME_TOLERANCE_S), (node, python)

    # One WrenchEstimate per sample for both, the last one for the log's last sample.
    (replies,) = [line for line in node_lines if line["type"] == "replies"]
    assert replies["samples"] == recorded_log.num_samples
    assert replies["count"] == len(python_replies) == recorded_log.num_samples
    assert replies["last_t"] == pytest.approx(float(recorded_log.t[-1]))
    assert python_replies[-1].t == pytest.approx(float(recorded_log.t[-1]))
    assert node_lines[-1]["type"] == "done", node_lines[-3:]
