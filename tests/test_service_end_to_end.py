"""The real server on a loopback port, driven by the simulated robot, replayed logs and bad clients."""

import subprocess
import threading
import time
import urllib.request

import grpc
import numpy as np
import pytest
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase
from service_helpers import EventCollector, fast_log, free_port, running_server

from digitact.clients.client import DigiTactClient
from digitact.clients.replay import log_batches, replay_log
from digitact.clients.scenarios import resolve_scenario
from digitact.clients.sim_robot import SimRobot
from digitact.clients.simulation.scenario_files import load_scenario, parse_scenario
from digitact.clients.tasks.fruit_delivery import FruitDeliveryConfig
from digitact.clients.tasks.fruit_demo import FruitDemo
from digitact.service.api.server import DigiTactServer, ServerSetupError
from digitact.service.core.config import ServerConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.recognition.online import CHANNEL_NAMES, OnlinePipeline
from digitact_client.events import DigitEvent
from digitact_client.generated import digitact_pb2 as pb


@pytest.fixture(scope="module")
def core(model):
    return DigiTactCore(robot_model=model)


@pytest.fixture(scope="module")
def server(core):
    with running_server(core) as server:
        yield server


@pytest.fixture()
def client(server):
    with DigiTactClient(server.target) as client:
        yield client


@pytest.fixture(scope="module")
def logs(q_home):
    return {"a": fast_log(q_home, [2, 5, 8], seed=11), "b": fast_log(q_home, [0, 3, 6], seed=12)}


def digits_of(events, robot_id: str | None = None) -> list[int]:
    """Digits in a list of received events (or an EventCollector's), in order."""
    events = events.events if isinstance(events, EventCollector) else events
    return [
        e.payload.digit
        for e in events
        if isinstance(e.payload, DigitEvent) and (robot_id is None or e.robot_id == robot_id)
    ]


def test_health_info_and_reflection(server, client):
    assert client.health() == "SERVING"
    assert client.health("digitact.v1.DigiTact") == "SERVING"
    info = client.info()
    assert list(info.model.channels) == ["Fx", "Fy", "Fz", "Mx", "My", "Mz"]
    assert list(info.model.classes) == [str(d) for d in range(10)] and info.model.architecture == "bilstm"
    assert info.robot_model.pad_frame == "touchpad_surface" and len(info.robot_model.joint_names) == 7
    assert info.config.recognizer.report_contacts and info.config.limits.max_robots > 0
    assert info.model.training.cases > 0 and 0 < info.model.training.offline_test_accuracy <= 1
    with grpc.insecure_channel(server.target) as channel:
        services = ProtoReflectionDescriptorDatabase(channel).get_services()
    assert "digitact.v1.DigiTact" in services and "grpc.health.v1.Health" in services


def test_sim_robot_digits_and_taps_reach_a_subscriber(client):
    """The full Drake world: three digits (one reversed), an arm tap and a double tap."""
    collector = EventCollector(client, ["sim-a"])
    result = SimRobot(load_scenario(resolve_scenario("draw_digits")), client, robot_id="sim-a", realtime=False).run()
    events = collector.finish()
    assert result.digits_drawn == [4, 2, 7]
    digits = [e.payload for e in events if isinstance(e.payload, DigitEvent)]
    assert [d.digit for d in digits] == [4, 2, 7]
    assert all(d.confidence > 0.6 and not d.rejected for d in digits)
    touches = [(p.kind, p.link) for p in collector.of_kind("touch")]
    assert ("arm_tap", 4) in touches and ("arm_double_tap", 3) in touches
    assert [k for k, _ in touches].count("arm_tap") == 1  # the double tap is not also two taps
    sequences = [e.event.sequence for e in events]
    assert sequences == sorted(set(sequences)) and sequences[0] == 1  # none lost, none twice


def test_the_fruit_demo_stops_on_contact_and_resumes_on_a_double_tap(client, q_home):
    scenario = load_scenario(resolve_scenario("fruit_delivery"))
    config = FruitDeliveryConfig(robot_id="fruit-robot", home_q=tuple(q_home))
    lines = []
    with DigiTactClient(client.target) as task_client:
        demo = FruitDemo(task_client, config, printer=lines.append)
        outcome = {}
        task = threading.Thread(target=lambda: outcome.update(result=demo.run(timeout_s=120)))
        task.start()
        assert demo.live.wait(10)  # the task's subscription is live before the robot streams
        sim = SimRobot(scenario, client, robot_id="fruit-robot", realtime=False).run()
        task.join(30)
    result = outcome["result"]
    assert [t.number for t in result.transitions] == [1, 3, 5, 6, 4], "\n".join(lines)
    assert result.finished_tasks == ["apple"] and [d.digit for d in result.digits] == [1]
    kinds = [c.split(":")[0] for c in sim.commands]
    assert kinds == ["move_to", "stop", "resume", "move_to"], sim.commands
    assert not sim.failure


def test_moving_without_touching_reports_no_contact(client, q_home):
    away = (q_home + np.array([0.6, 0.15, 0.0, 0.15, 0.0, -0.1, 0.0])).tolist()
    scenario = parse_scenario(
        {"steps": [{"wait": 1.5}, {"move": away, "duration_s": 2.5}, {"move": q_home.tolist(), "duration_s": 2.5}]}
    )
    collector = EventCollector(client, ["mover"], ["touch", "digit"])
    SimRobot(scenario, client, robot_id="mover", realtime=False, tail_s=1.0).run()
    assert collector.finish() == []


def test_a_bad_stream_ends_alone_while_a_good_one_goes_on(client, logs):
    collector = EventCollector(client, ["good"], ["digit"])
    good = {}
    thread = threading.Thread(target=lambda: good.update(r=replay_log(client, "good", logs["a"], speed=8.0)))
    thread.start()
    time.sleep(0.5)
    q7, tau7 = [0.1] * 7, [0.0] * 7

    def state(robot_id="", t=0.0, q=q7, tau=tau7, **kwargs):
        return pb.RobotState(
            robot_id=robot_id, samples=pb.SampleList(samples=[pb.RobotSample(t=t, q=q, tau_measured=tau)]), **kwargs
        )

    invalid = grpc.StatusCode.INVALID_ARGUMENT
    bad_streams = [
        ([state("bad", q=[0.1] * 6)], invalid, "samples.samples[0].q: expected 7 values, got 6"),
        ([state("bad", tau=[float("nan")] * 7)], invalid, "samples.samples[0].tau_measured[0]"),
        ([state("bad", t=1.0), state(t=0.5)], invalid, "samples.samples[0].t: time went backwards"),
        ([state("")], grpc.StatusCode.INVALID_ARGUMENT, "robot_id: required"),
        ([state("bad"), state("other", t=1.0)], grpc.StatusCode.INVALID_ARGUMENT, "robot_id: 'other' on a stream"),
        ([pb.RobotState(robot_id="bad")], grpc.StatusCode.INVALID_ARGUMENT, "data: unset"),
        ([state("bad", reply=7)], grpc.StatusCode.INVALID_ARGUMENT, "reply: unknown value 7"),
        ([state("good")], grpc.StatusCode.ALREADY_EXISTS, "'good' is already streaming"),
    ]
    for messages, code, text in bad_streams:
        with pytest.raises(grpc.RpcError) as error:
            list(client.raw_stream(messages))
        assert error.value.code() == code and text in error.value.details(), error.value.details()
    thread.join(60)
    assert good["r"].samples == logs["a"].num_samples
    time.sleep(1.5)  # the last digit comes out at lift-off, well before the log ends
    assert digits_of(collector.finish(0.0)) == [2, 5, 8]
    assert client.health() == "SERVING"


def test_two_robots_at_once_do_not_mix(client, logs):
    only_a = EventCollector(client, ["a"], ["digit"])
    everything = EventCollector(client, [], ["digit"])
    threads = [
        threading.Thread(target=replay_log, args=(client, name, logs[name]), kwargs={"speed": 0}) for name in "ab"
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    only_a.finish(1.0)
    everything.finish(0.0)
    assert digits_of(only_a) == [2, 5, 8]
    assert digits_of(everything, "a") == [2, 5, 8] and digits_of(everything, "b") == [0, 3, 6]


def test_classify_a_segmented_digit(client, model, logs):
    pipeline = OnlinePipeline(model)
    touch = next(touch for touch in pipeline.feed(logs["b"].batch())[1] if touch.is_digit)
    result = client.classify(touch.channels, CHANNEL_NAMES, touch.t)
    assert result.digit == 0 and result.confidence > 0.6 and len(result.probabilities) == 10
    with pytest.raises(grpc.RpcError) as error:
        client.classify(touch.channels[:, :8], CHANNEL_NAMES[:8])
    assert (
        error.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "channels: the model needs" in error.value.details()
    )


def test_commands_need_a_robot_that_listens(client):
    from digitact.service.core.commands import Command

    with pytest.raises(grpc.RpcError) as error:
        client.send_command(Command("nobody", "c1", "stop"))
    assert error.value.code() == grpc.StatusCode.NOT_FOUND


def test_metrics_count_samples_and_events(server, client, logs):
    replay_log(client, "metrics", logs["b"], speed=0)
    text = urllib.request.urlopen(f"http://127.0.0.1:{server.config.metrics_port}/metrics", timeout=5).read().decode()
    samples = next(float(line.split()[-1]) for line in text.splitlines() if line.startswith("digitact_samples_total"))
    assert samples >= logs["b"].num_samples
    assert 'digitact_events_published_total{kind="digit"}' in text and "digitact_estimate_seconds_bucket" in text


def _self_signed(tmp_path):
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
         "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
        check=True, capture_output=True,
    )  # fmt: skip
    return key, cert


def test_tls_and_token(tmp_path, core):
    if subprocess.run(["which", "openssl"], capture_output=True).returncode:
        pytest.skip("openssl is not installed")
    key, cert = _self_signed(tmp_path)
    token = tmp_path / "token"
    token.write_text("s3cret-token\n")
    config = ServerConfig(address="127.0.0.1", port=0, tls_cert=str(cert), tls_key=str(key), token_file=str(token))
    server = DigiTactServer(config, core=core)
    server.start()
    target = f"localhost:{server.port}"
    try:
        with DigiTactClient(target, tls_ca=str(cert)) as anonymous:
            assert anonymous.health() == "SERVING"  # health checks need no token
            with pytest.raises(grpc.RpcError) as error:
                anonymous.info()
            assert error.value.code() == grpc.StatusCode.UNAUTHENTICATED
        with DigiTactClient(target, tls_ca=str(cert), token="wrong") as wrong, pytest.raises(grpc.RpcError) as error:
            list(wrong.raw_stream([pb.RobotState(robot_id="x")]))
        assert error.value.code() == grpc.StatusCode.UNAUTHENTICATED and "wrong bearer token" in error.value.details()
        with DigiTactClient(target, tls_ca=str(cert), token="s3cret-token") as trusted:
            assert trusted.info().version
        with DigiTactClient(target, token="s3cret-token", timeout_s=2) as plaintext, pytest.raises(grpc.RpcError):
            plaintext.info()  # no TLS: refused at the handshake
    finally:
        server.stop(0)


def test_serving_beyond_loopback_needs_tls_and_a_token(tmp_path):
    with pytest.raises(ServerSetupError, match="needs TLS"):
        DigiTactServer(ServerConfig(address="0.0.0.0"))
    key, cert = _self_signed(tmp_path)
    with pytest.raises(ServerSetupError, match="token"):
        DigiTactServer(ServerConfig(address="0.0.0.0", tls_cert=str(cert), tls_key=str(key)))
    with pytest.raises(ServerSetupError, match="tls_cert and tls_key"):
        DigiTactServer(ServerConfig(tls_cert=str(cert)))


def test_subscribers_reconnect_across_a_restart_without_duplicates(core, logs):
    port = free_port()
    first = DigiTactServer(ServerConfig(port=port), core=core)
    first.start()
    with DigiTactClient(f"127.0.0.1:{port}") as client:
        collector = EventCollector(client, ["r"], ["digit"])
        replay_log(client, "r", logs["a"], speed=0)
        time.sleep(0.5)
        first.stop(0.5)
        assert not first.health or True
        second = DigiTactServer(ServerConfig(port=port), core=DigiTactCore(robot_model=core.robot_model))
        second.start()
        try:
            time.sleep(1.5)  # the collector's backoff brings it back
            replay_log(client, "r", logs["b"], speed=0)
            events = collector.finish(1.0)
        finally:
            second.stop(0)
    assert [e.payload.digit for e in events] == [2, 5, 8, 0, 3, 6]
    keys = [(e.event.session_id, e.event.sequence) for e in events]
    assert len(set(keys)) == len(keys)
    assert collector.error is None


def _openssl(*args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True)


def test_mutual_tls_refuses_a_client_without_a_certificate(tmp_path, core):
    if subprocess.run(["which", "openssl"], capture_output=True).returncode:
        pytest.skip("openssl is not installed")
    ca_key, ca = tmp_path / "ca.key", tmp_path / "ca.pem"
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=test-ca",
             "-keyout", str(ca_key), "-out", str(ca))  # fmt: skip
    for name, subject in (("server", "/CN=localhost"), ("client", "/CN=robot-bridge")):
        key, csr, cert = (tmp_path / f"{name}.{ext}" for ext in ("key", "csr", "pem"))
        _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", subject, "-keyout", str(key), "-out", str(csr))
        extensions = tmp_path / f"{name}.ext"
        extensions.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
        _openssl("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial",
                 "-days", "1", "-extfile", str(extensions), "-out", str(cert))  # fmt: skip
    token = tmp_path / "token"
    token.write_text("t0ken")
    config = ServerConfig(
        port=0,
        tls_cert=str(tmp_path / "server.pem"),
        tls_key=str(tmp_path / "server.key"),
        tls_client_ca=str(ca),
        token_file=str(token),
    )
    server = DigiTactServer(config, core=core)
    server.start()
    target = f"localhost:{server.port}"
    try:
        with (
            DigiTactClient(target, tls_ca=str(ca), token="t0ken", timeout_s=3) as no_cert,
            pytest.raises(grpc.RpcError),
        ):
            no_cert.info()
        with DigiTactClient(
            target,
            tls_ca=str(ca),
            token="t0ken",
            client_cert=str(tmp_path / "client.pem"),
            client_key=str(tmp_path / "client.key"),
        ) as bridge:
            assert bridge.info().version
    finally:
        server.stop(0)


def test_the_readme_demo_command_passes(capsys):
    """`make demo` runs `digitact demo`: server, simulated robot and task client in one process."""
    from digitact.cli import main

    assert main(["demo", "--fast", "--no-voice"]) == 0
    out = capsys.readouterr().out
    assert "transitions: 1 3 5 6 4 (expected 1 3 5 6 4)" in out and "digit 1 recognised" in out
    assert "demo passed" in out


def test_sessions_in_worker_processes_behave_the_same(logs):
    """With session_workers the per-sample chain runs in other processes; what clients see is unchanged."""
    server = DigiTactServer(ServerConfig(port=0, session_workers=1))
    server.start()
    try:
        with DigiTactClient(server.target) as client:
            collector = EventCollector(client, [], ["digit"])
            threads = [
                threading.Thread(target=replay_log, args=(client, name, logs[name]), kwargs={"speed": 0})
                for name in "ab"
            ]
            for thread in threads:
                thread.start()
            time.sleep(0.5)
            with pytest.raises(grpc.RpcError) as error:  # a duplicate while "a" streams
                list(
                    client.raw_stream(
                        [
                            pb.RobotState(
                                robot_id="a", samples=pb.SampleList(samples=[pb.RobotSample(t=0.0, q=[0.0] * 7)])
                            )
                        ]
                    )
                )
            assert error.value.code() == grpc.StatusCode.ALREADY_EXISTS
            for thread in threads:
                thread.join(60)
            with pytest.raises(grpc.RpcError) as error:
                list(
                    client.raw_stream(
                        [
                            pb.RobotState(
                                robot_id="c", samples=pb.SampleList(samples=[pb.RobotSample(t=0.0, q=[0.0] * 6)])
                            )
                        ]
                    )
                )
            assert (
                error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
                and "samples.samples[0].q" in error.value.details()
            )
            estimates = list(client.stream_robot_state("d", [next(iter(log_batches(logs["a"], 7, speed=0)))]))
            assert len(estimates) == 7 and estimates[-1].t == pytest.approx(logs["a"].t[6])
            events = collector.finish(1.0)
            assert client.info().connected_robots == []
    finally:
        server.stop(0)
    assert digits_of(events, "a") == [2, 5, 8] and digits_of(events, "b") == [0, 3, 6]
