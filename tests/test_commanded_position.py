"""The commanded joint position streamed beside the measured one (``q_commanded``): the rule that reads a
commanded motion from it, the session's hint, the edge's checks, logs, and a swing through the server.

A commanded position that changes means a commanded motion, before the arm moves and before the torques
show it; the split estimator then routes the static torque through its matched path from the motion's
first sample, and the onset's inertial torque no longer reads as contact (issue 15's free-motion target).
"""

import json

import grpc
import numpy as np
import pytest
from service_helpers import EventCollector, running_server

from digitact.cli import main
from digitact.clients.client import DigiTactClient, RobotSampleBatch
from digitact.clients.simulation.scenarios import simulate_hold_then_swing
from digitact.clients.simulation.sensors import SensorConfig, SensorModel, stream_sensor
from digitact.service.core.commands import CommandStatus
from digitact.service.core.config import ServiceConfig
from digitact.service.core.core import DigiTactCore
from digitact.service.core.motion_hint import CommandedMotion, HintedLog, MotionHintConfig
from digitact.service.core.session import RobotSession
from digitact.service.estimation.isolation import NO_CONTACT
from digitact.service.logs import RobotLogError, save_npz_atomic, validate_robot_log
from digitact_client.generated import digitact_pb2 as pb

RATE_HZ = 500.0
BLOCK = 10  # samples per message, as the LCM bridge sends them


# --- the rule ------------------------------------------------------------------------------------


def test_a_constant_commanded_position_never_moves(q_home):
    rule = CommandedMotion()
    held = np.tile(q_home, (50, 1))
    assert not rule.moving(held).any()
    assert not rule.message_moving(held)  # and again, across messages


def test_a_ramp_moves_from_its_first_changed_sample(q_home):
    q_commanded = np.tile(q_home, (20, 1))
    q_commanded[7:, 2] += 1e-4 * np.arange(1, 14)  # joint 3 starts moving at sample 7
    moving = CommandedMotion().moving(q_commanded)
    assert moving.tolist() == [False] * 7 + [True] * 13


def test_a_ramp_that_starts_with_a_message_is_seen_against_the_last_message(q_home):
    rule = CommandedMotion()
    held = np.tile(q_home, (5, 1))
    assert not rule.message_moving(held)
    ramp = held + 1e-5 * np.arange(1, 6)[:, None]
    assert rule.moving(ramp).tolist() == [True] * 5  # its first sample moved from the last message's
    assert rule.moving(np.tile(ramp[-1], (5, 1))).tolist() == [False] * 5  # and stops where it stops


def test_float_noise_below_the_threshold_is_ignored(q_home):
    rng = np.random.default_rng(0)
    step = MotionHintConfig().commanded_step_rad
    noisy = q_home + rng.uniform(-0.4 * step, 0.4 * step, size=(200, 7))  # steps below the threshold
    assert not CommandedMotion().moving(noisy).any()
    assert CommandedMotion().moving(noisy + np.r_[np.zeros(100), np.full(100, 3 * step)][:, None]).sum() == 1


def test_a_copy_of_the_measured_position_tells_nothing(q_home):
    q = q_home + 1e-3 * np.arange(10)[:, None]  # the arm moves, and a sender copied q
    assert not CommandedMotion().message_moving(q.copy(), q)
    assert CommandedMotion().message_moving(q.copy())  # without q to compare: a commanded motion


@pytest.mark.parametrize("step", [0.0, -1e-6, float("nan"), float("inf")])
def test_a_bad_threshold_is_refused(step):
    with pytest.raises(ValueError, match="commanded_step_rad"):
        CommandedMotion(MotionHintConfig(commanded_step_rad=step))


# --- the session's hint ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def core(model):
    return DigiTactCore(ServiceConfig(), robot_model=model)


def block(t0: float, q: np.ndarray, q_commanded: np.ndarray | None) -> pb.SampleBlock:
    n = len(q)
    message = pb.SampleBlock(
        t=(t0 + np.arange(n) / RATE_HZ).tolist(), q=q.ravel().tolist(), tau_measured=[0.0] * (7 * n)
    )
    if q_commanded is not None:
        message.q_commanded.extend(q_commanded.ravel().tolist())
    return message


def test_the_session_hints_while_the_commanded_position_changes_or_a_command_runs(core, q_home):
    session: RobotSession = core.new_local_session("hinted")
    hints: list[bool] = []
    session.recognizer.set_motion_hint = hints.append
    q = np.tile(q_home, (BLOCK, 1))
    ramp = q + 1e-4 * np.arange(1, BLOCK + 1)[:, None]
    t = 0.0

    def feed(q_commanded):
        nonlocal t
        session.feed(block=block(t, q, q_commanded))
        t += BLOCK / RATE_HZ

    feed(q)  # held: no hint
    assert hints == []
    feed(ramp)  # a commanded motion
    assert hints == [True]
    feed(ramp + 1e-3)  # still moving: nothing new to say
    feed(np.tile(ramp[-1] + 1e-3, (BLOCK, 1)))  # it stopped: the estimator's own hold and fade follow
    assert hints == [True, False]
    # Either word says moving: a running command holds the hint while the commanded position stands.
    session.report_command_status([CommandStatus("m", "running")])
    assert hints == [True, False, True]
    feed(np.tile(ramp[-1] + 1e-3, (BLOCK, 1)))
    feed(ramp + 2e-3)
    session.report_command_status([CommandStatus("m", "done")])
    assert hints == [True, False, True]  # the commanded position still moves
    feed(np.tile(ramp[-1] + 2e-3, (BLOCK, 1)))
    assert hints == [True, False, True, False]
    feed(None)  # a message without it: no word from it
    assert hints == [True, False, True, False]
    session.close()


# --- logs ----------------------------------------------------------------------------------------


def test_a_log_carries_q_commanded_and_checks_it(q_home):
    arrays = {"t": np.arange(5) * 0.002, "q": np.tile(q_home, (5, 1)), "tau_measured": np.zeros((5, 7))}
    log = validate_robot_log(arrays | {"q_commanded": np.tile(q_home, (5, 1))})
    assert log.q_commanded.shape == (5, 7) and "q_commanded" in log.arrays() and "q_commanded" not in log.extras
    assert validate_robot_log(arrays).q_commanded is None
    with pytest.raises(RobotLogError, match=r"'q_commanded'.*6 joints"):
        validate_robot_log(arrays | {"q_commanded": np.zeros((5, 6))})
    with pytest.raises(RobotLogError, match=r"'q_commanded'.*NaN"):
        validate_robot_log(arrays | {"q_commanded": np.full((5, 7), np.nan)})


def test_a_hinted_log_tells_the_hint_where_the_verdict_changes(q_home):
    q_commanded = np.tile(q_home, (12, 1))
    q_commanded[4:8] += 1e-4 * np.arange(1, 5)[:, None]
    q_commanded[8:] = q_commanded[7]
    arrays = {"t": np.arange(12) * 0.002, "q": np.tile(q_home, (12, 1)), "tau_measured": np.zeros((12, 7))}
    hints: list[tuple[int, bool]] = []
    seen = 0

    def record(moving: bool) -> None:
        hints.append((seen, moving))

    for batch in HintedLog(validate_robot_log(arrays | {"q_commanded": q_commanded}), record).batches():
        seen += len(batch)
    assert hints == [(0, False), (4, True), (8, False)]  # set before the samples it holds for
    assert seen == 12


# --- a swing through the server ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def swing(q_home) -> dict:
    """Drake's arm holding 1 s, then swinging every joint; link-side torques, noisy q without v (FRI)."""
    clean = simulate_hold_then_swing(q_home)
    base = SensorConfig(
        jitter_s=0.0,
        drop_probability=0.0,
        offset_pose_nm=0.0,
        offset_touch_nm=0.0,
        drift_nm=0.0,
        torque_quantum_nm=0.0,
        torque_noise_nm=0.05,
    )
    return SensorModel(stream_sensor(base, "no_v", RATE_HZ), seed=0).apply(clean)


def stream_swing(client: DigiTactClient, robot_id: str, log: dict, *, commanded: bool):
    """Streams the swing in blocks; (t, τ_ext, places) of the replies and the touch events published."""
    collector = EventCollector(client, [robot_id], ["touch"])
    n = len(log["t"])
    batches = [
        RobotSampleBatch(
            log["t"][k : k + BLOCK],
            log["q"][k : k + BLOCK],
            tau_measured=log["tau_measured"][k : k + BLOCK],
            q_commanded=log["q_commanded"][k : k + BLOCK] if commanded else None,
        )
        for k in range(0, n, BLOCK)
    ]
    replies = list(client.stream_robot_state(robot_id, batches, reply="each_sample"))
    events = collector.finish()
    t = np.array([r.t for r in replies])
    tau = np.array([list(r.tau_ext) for r in replies])
    return t, tau, [r.place for r in replies], events


def swing_figures(t: np.ndarray, tau: np.ndarray) -> tuple[float, float]:
    """The largest and the largest per-joint RMS |τ_ext| over the swing, against the still second before."""
    offset = tau[(t > 0.5) & (t < 1.0)].mean(axis=0)
    moving = tau[t >= 1.0] - offset
    return float(np.abs(moving).max()), float(np.sqrt((moving**2).mean(axis=0)).max())


def test_a_swing_with_its_commanded_position_reads_as_no_contact_through_the_server(swing):
    with running_server(grace_s=0) as server, DigiTactClient(server.target) as client:
        t, tau, places, events = stream_swing(client, "swing-commanded", swing, commanded=True)
        t_blind, tau_blind, _, _ = stream_swing(client, "swing-blind", swing, commanded=False)
    assert len(t) == len(swing["t"])
    assert events == []  # no contact_start, no touch of any kind
    assert set(places) == {pb.CONTACT_PLACE_NONE}
    largest, rms = swing_figures(t, tau)
    assert largest < 0.5 and rms < 0.1, (largest, rms)  # issue 15's free-motion target
    # Without it the onset shows (what the commanded position is for): the same stream, the same estimator.
    blind, _ = swing_figures(t_blind, tau_blind)
    assert blind > largest + 0.2, (blind, largest)


def test_estimate_and_recognize_read_a_logs_commanded_position(swing, tmp_path, capsys):
    """Offline as online: ``digitact estimate``/``recognize`` on a log with q_commanded take the hint from it."""
    path = save_npz_atomic(tmp_path / "swing.npz", swing)
    blind = save_npz_atomic(tmp_path / "blind.npz", {k: v for k, v in swing.items() if k != "q_commanded"})
    assert main(["estimate", str(path), "-o", str(tmp_path / "a.npz")]) == 0
    assert "commanded motion from q_commanded" in capsys.readouterr().out
    assert main(["estimate", str(blind), "-o", str(tmp_path / "b.npz")]) == 0
    with np.load(tmp_path / "a.npz") as hinted, np.load(tmp_path / "b.npz") as unhinted:
        largest, _ = swing_figures(hinted["t"], hinted["tau_ext"])
        without, _ = swing_figures(unhinted["t"], unhinted["tau_ext"])
        assert (hinted["contact_link"][hinted["t"] >= 1.0] == NO_CONTACT).all()
    assert largest < 0.5 < without, (largest, without)
    assert main(["recognize", str(path), "-o", str(tmp_path / "events.json")]) == 0
    events = json.loads((tmp_path / "events.json").read_text())
    assert events == {"digits": [], "numbers": [], "touches": []}


# --- the edge's checks -------------------------------------------------------------------------------

Q = [0.1] * 7
TAU = [0.0] * 7


def samples_state(*q_commanded) -> pb.RobotState:
    samples = [pb.RobotSample(t=k * 1e-3, q=Q, tau_measured=TAU, q_commanded=qc) for k, qc in enumerate(q_commanded)]
    return pb.RobotState(robot_id="bad-commanded", samples=pb.SampleList(samples=samples))


def block_state(q_commanded) -> pb.RobotState:
    return pb.RobotState(
        robot_id="bad-commanded",
        block=pb.SampleBlock(t=[0.0, 0.001], q=Q * 2, tau_measured=TAU * 2, q_commanded=q_commanded),
    )


BAD = [
    ("too short", samples_state(Q[:6]), "samples.samples[0].q_commanded: expected 7 values, got 6"),
    ("in some samples only", samples_state(Q, []),
     "samples.samples[1].q_commanded: expected 7 values, got 0 (missing while other samples of the message have it)"),
    ("NaN", samples_state([0.1, 0.1, 0.1, float("nan"), 0.1, 0.1, 0.1]),
     "samples.samples[0].q_commanded[3]: not a finite number (nan)"),
    ("beyond the joint limit", samples_state([0.1, 5.0, 0.1, 0.1, 0.1, 0.1, 0.1]),
     "samples.samples[0].q_commanded[1]: 5 rad is outside [-2.29, 2.29] rad (joint limit ± 0.2)"),
    ("block: ragged", block_state(Q * 2 + [0.1]), "block.q_commanded: 15 values for 2 samples, expected 2 x 7 = 14"),
    ("block: beyond the joint limit", block_state([*Q, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, -9.0]),
     "block.q_commanded[13]: -9 rad is outside [-3.25, 3.25] rad (joint limit ± 0.2)"),
]  # fmt: skip


def test_bad_commanded_positions_are_refused_naming_the_field():
    with running_server(grace_s=0) as server, DigiTactClient(server.target) as client:
        for name, message, text in BAD:
            with pytest.raises(grpc.RpcError) as error:
                list(client.raw_stream([message]))
            assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT, name
            assert text in error.value.details(), (name, error.value.details())
