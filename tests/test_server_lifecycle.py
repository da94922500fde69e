"""Server lifecycle: NOT_SERVING until the models are loaded, SIGTERM drains and exits, structured logs."""

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time

import grpc
import numpy as np
import pytest
from service_helpers import free_port

from digitact.clients.client import DigiTactClient
from digitact.service.api.log_format import JsonFormatter
from digitact.service.api.server import DigiTactServer
from digitact.service.core.config import ServerConfig, load_service_config
from digitact.service.core.core import DigiTactCore


def test_health_is_serving_only_once_the_model_is_loaded(model):
    loaded = threading.Event()

    def slow_core():
        loaded.wait(30)
        return DigiTactCore(robot_model=model)

    server = DigiTactServer(ServerConfig(port=free_port()), core_factory=slow_core)
    starter = threading.Thread(target=server.start)
    starter.start()
    try:
        with DigiTactClient(f"127.0.0.1:{server.config.port}", timeout_s=5) as client:
            deadline = time.monotonic() + 10
            while True:  # the port is open while the model loads
                try:
                    status = client.health()
                    break
                except grpc.RpcError:
                    assert time.monotonic() < deadline
                    time.sleep(0.05)
            assert status == "NOT_SERVING"
            with pytest.raises(grpc.RpcError) as error:
                client.info()
            assert error.value.code() == grpc.StatusCode.UNAVAILABLE and "loading" in error.value.details()
            loaded.set()
            starter.join(30)
            assert client.health() == "SERVING" and client.info().model.classes
    finally:
        loaded.set()
        starter.join(30)
        server.stop(0)


def test_sigterm_stops_serve_gracefully(tmp_path):
    port = free_port()
    config = tmp_path / "serve.toml"
    config.write_text(f"port = {port}\ngrace_s = 2.0\n[service.limits]\nmax_robots = 4\n")
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(
        # -W always: any warning at all would show (and must come as a JSON record).
        [
            sys.executable,
            "-W",
            "always",
            "-m",
            "digitact.cli",
            "serve",
            "--config",
            str(config),
            "--log-format",
            "json",
        ],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        with DigiTactClient(f"127.0.0.1:{port}", timeout_s=2) as client:
            client.wait_until_serving(timeout_s=90)
            assert client.info().config.limits.max_robots == 4
            _send_absurd_input(client)
        started = time.monotonic()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=30) == 0
        assert time.monotonic() - started < 10
    finally:
        if process.poll() is None:
            process.kill()
    records = [json.loads(line) for line in process.stderr.read().splitlines()]  # every line is JSON
    messages = [r["message"] for r in records]
    assert "listening" in messages and "serving" in messages and "stopped" in messages
    assert next(r for r in records if r["message"] == "listening")["port"] == port


def _send_absurd_input(client: DigiTactClient) -> None:
    """What used to make numpy warn in the server (as plain text on stderr): each is refused now."""
    from digitact_client.generated import digitact_pb2 as pb

    tau = [0.0] * 7
    for q, tau_measured in (([1e154] * 7, tau), ([0.1] * 7, [1e300] * 7)):
        message = pb.RobotState(
            robot_id="absurd", samples=pb.SampleList(samples=[pb.RobotSample(t=0.0, q=q, tau_measured=tau_measured)])
        )
        with pytest.raises(grpc.RpcError) as error:
            list(client.raw_stream([message]))
        assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    with pytest.raises(grpc.RpcError) as error:
        client.classify(np.full((50, 6), 3.4e38), ["Fx", "Fy", "Fz", "Mx", "My", "Mz"])
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT


def test_serve_refuses_an_unsafe_binding_with_a_clear_message(capsys):
    from digitact.cli import main

    assert main(["serve", "--address", "0.0.0.0", "--port", "0"]) == 2
    assert "needs TLS" in capsys.readouterr().err


def test_a_bad_config_names_the_field(tmp_path):
    from digitact.service.config_files import ConfigFileError

    path = tmp_path / "bad.yaml"
    path.write_text("port: 1\nservice:\n  limits:\n    max_robots: many\n")
    with pytest.raises(ConfigFileError, match="service"):
        load_service_config(path)
    path.write_text("prot: 1\n")
    with pytest.raises(ConfigFileError, match=r"unknown field.*prot"):
        load_service_config(path)


def test_json_logs_carry_the_extra_fields():
    record = logging.LogRecord("digitact.service", logging.INFO, "", 0, "robot connected", (), None)
    record.robot_id = "arm-1"
    document = json.loads(JsonFormatter().format(record))
    assert document["message"] == "robot connected" and document["robot_id"] == "arm-1"
    assert document["level"] == "info" and document["time"].endswith("Z")
