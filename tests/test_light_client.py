"""The light client distribution (client/, digitact-client) on its own: a fresh venv with only it
installed has neither PyTorch nor Drake, imports quickly, and receives a digit from a live server.

The fresh venv is built once per module from the client/ folder (pip fetches grpcio, protobuf and
numpy from the registry, from pip's cache when it has them); the tests skip, saying so, when pip
cannot reach the registry.
"""

import json
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from service_helpers import fast_log, running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import replay_log
from digitact.service.core.core import DigiTactCore

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "pydrake", "scipy")
# What pip prints when the registry is out of reach (rather than the package being broken).
NETWORK_ERRORS = re.compile(
    r"NewConnectionError|Max retries exceeded|Temporary failure in name resolution|Network is unreachable"
    r"|No matching distribution found|Could not find a version that satisfies"
)

# The subscriber of the README, run in the fresh venv: says when its subscription is live (the server's
# first message), then prints the first digit from any robot, as JSON.
SUBSCRIBER = textwrap.dedent(
    """
    import json, sys
    from digitact_client import DigiTactClient, DigitEvent

    with DigiTactClient(sys.argv[1]) as client:
        client.wait_until_serving(timeout_s=30)
        with client.subscribe(kinds=["digit"]) as events:
            print("live" if events.wait_live(timeout_s=30) else "not live", flush=True)
            received = events.get(timeout_s=float(sys.argv[2]))  # give up rather than hang the test
            payload = received.payload
            assert isinstance(payload, DigitEvent), type(payload)
            print(json.dumps({"robot_id": received.robot_id, "digit": payload.digit,
                              "confidence": payload.confidence}), flush=True)
    heavy = [name for name in ("torch", "pydrake", "scipy") if name in sys.modules]
    print(json.dumps({"heavy_modules": heavy}), flush=True)
    """
)


@pytest.fixture(scope="module")
def light_python(tmp_path_factory) -> Path:
    """The python of a fresh venv with only the client distribution (and its three dependencies)."""
    venv = tmp_path_factory.mktemp("light-client") / "venv"
    # No pip in the venv: the main venv's pip installs into it (--python), which saves seeding one.
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(python), "--disable-pip-version-check"]
    install = subprocess.run(
        [*pip, "install", "--quiet", str(REPO / "client")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if install.returncode != 0:
        output = install.stdout + install.stderr
        if NETWORK_ERRORS.search(output):
            pytest.skip(f"pip cannot reach the package registry to install grpcio, protobuf, numpy:\n{output[-800:]}")
        pytest.fail(f"pip install client/ failed:\n{output[-2000:]}")
    return python


def run_in(python: Path, code: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Runs ``code`` with ``python`` from a neutral folder (so the repository is not on its path)."""
    return subprocess.run(
        [str(python), "-c", code, *args], capture_output=True, text=True, timeout=timeout, cwd=Path(python).parents[2]
    )


@pytest.mark.slow
def test_the_light_venv_has_the_client_and_neither_torch_nor_drake(light_python):
    found = run_in(
        light_python,
        "import importlib.util as u, json; "
        f"print(json.dumps({{m: u.find_spec(m) is not None for m in {(*HEAVY, 'grpc_health', 'digitact')!r}}}))",
    )
    assert found.returncode == 0, found.stderr
    assert json.loads(found.stdout) == {name: False for name in (*HEAVY, "grpc_health", "digitact")}
    listed = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(light_python), "list", "--format", "json"],
        capture_output=True,
        text=True,
        check=True,
    )
    names = {p["name"].lower().replace("_", "-") for p in json.loads(listed.stdout)}
    assert {"digitact-client", "grpcio", "protobuf", "numpy"} <= names
    assert not names & {"torch", "drake", "scipy", "digitact"}, names


@pytest.mark.slow
def test_the_light_client_imports_quickly(light_python):
    """``import digitact_client`` in the fresh venv, timed by the interpreter (-X importtime) and by the
    wall clock; the best of three runs, since the machine may be busy (the target is < 0.5 s)."""
    run_in(light_python, "import digitact_client")  # writes the .pyc files: later runs are what users see
    best_import_s = best_wall_s = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        timed = run_in(light_python, "import digitact_client; import sys; print('torch' in sys.modules)")
        wall_s = time.perf_counter() - started
        assert timed.returncode == 0, timed.stderr
        profiled = subprocess.run(
            [str(light_python), "-X", "importtime", "-c", "import digitact_client"],
            capture_output=True,
            text=True,
            cwd=light_python.parents[2],
        )
        # The last line of -X importtime is the top-level import: "import time: self | cumulative | name".
        line = [x for x in profiled.stderr.splitlines() if x.rstrip().endswith("| digitact_client")][-1]
        best_import_s = min(best_import_s, int(line.split("|")[1]) / 1e6)
        best_wall_s = min(best_wall_s, wall_s)
    print(f"\nimport digitact_client: {best_import_s:.3f} s (-X importtime), python -c: {best_wall_s:.3f} s wall")
    assert best_import_s < 1.0, f"import digitact_client took {best_import_s:.2f} s (target < 0.5 s)"


def test_client_side_modules_of_the_main_package_import_neither_torch_nor_drake():
    """In the main venv (where both are installed): the task client, ``digitact events`` and the
    re-exported client stay light, so a script that uses them starts in well under a second."""
    modules = [
        "digitact_client",
        "digitact.clients.client",
        "digitact.clients.tasks.fruit_delivery",
        "digitact.clients.tasks.fruit_demo",
        "digitact.commands.events",
        "digitact.commands.health",
    ]
    code = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}: importlib.import_module(name)\n"
        "from digitact.cli import _requested_command, build_parser\n"
        "build_parser(_requested_command(['--log-format', 'json', 'events', '--kind', 'digit']))\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == []


@pytest.fixture(scope="module")
def core(model):
    return DigiTactCore(robot_model=model)


@pytest.fixture(scope="module")
def server(core):
    with running_server(core) as server:
        yield server


@pytest.mark.slow
def test_a_subscriber_in_the_light_venv_receives_a_digit_from_a_live_server(light_python, server, core, q_home):
    subscriber = subprocess.Popen(
        [str(light_python), "-c", SUBSCRIBER, server.target, "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=light_python.parents[2],
    )
    try:
        # The digit is streamed once the server said the subscription is live: no polling, no sleep.
        assert subscriber.stdout.readline().strip() == "live", subscriber.stderr.read()
        assert core.hub.num_subscribers == 1
        with DigiTactClient(server.target) as robot:
            replay_log(robot, "far-arm", fast_log(q_home, [2, 5, 8], seed=11), speed=0)
        out, err = subscriber.communicate(timeout=60)
    finally:
        subscriber.kill()
    assert subscriber.returncode == 0, err
    first, last = (json.loads(line) for line in out.splitlines())
    assert first["robot_id"] == "far-arm" and first["digit"] == 2 and first["confidence"] > 0.6
    assert last == {"heavy_modules": []}


def test_a_subscription_says_when_it_is_live_and_its_events_skip_that_message(server, core, q_home):
    """``subscribe`` returns at once; ``wait_live`` returns when the server's first message (subscribed)
    came, and iterating starts with the first real event: a robot that streams after it is seen from its
    connection on. Needs the servicer to send Subscribed first."""
    import numpy as np

    from digitact_client import RobotConnection, RobotSampleBatch

    tau = -core.robot_model.plant.CalcGravityGeneralizedForces(core.robot_model.create_context())
    batch = RobotSampleBatch(np.arange(10) * 1e-3, np.tile(q_home, (10, 1)), tau_measured=np.tile(tau, (10, 1)))
    with DigiTactClient(server.target) as client, client.subscribe(["live-arm"], ["robot"]) as events:
        assert events.wait_live(timeout_s=10), "the server sent no subscribed message"
        assert len(list(client.stream_robot_state("live-arm", [batch]))) == 10
        first, second = events.get(timeout_s=10), events.get(timeout_s=10)
    assert (first.kind, first.event.sequence, first.payload) == ("robot", 1, RobotConnection(True))
    assert second.payload.connected is False
