"""Dataset generation end to end (fast physics to keep CI short) and the simulate command."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from digitact.cli import main
from digitact.clients.simulation.writers import Variant
from digitact.learning import datasets as dataset_module
from digitact.learning.datasets import (
    FEATURES,
    DatasetSpec,
    cached_dataset,
    extract_dataset,
    generate_dataset,
    match_touches,
)
from digitact.service.logs import load_robot_log
from digitact.service.recognition.online import CHANNEL_NAMES, Touch
from digitact.service.recognition.segmentation import Segment


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("dataset")
    spec = DatasetSpec(
        users=2,
        per_digit=1,
        variants=[Variant(), Variant(reversed_=True, angle_deg=90)],
        physics="fast",
        seed=4,
        digits_per_session=20,
    )
    summary = generate_dataset(spec, out)
    return out, summary


def test_every_drawn_digit_is_segmented_and_labelled(dataset):
    out, summary = dataset
    assert summary["digits_drawn"] == 40 and summary["cases"] == 40
    assert summary["missed"] == 0 and summary["spurious"] == 0
    with np.load(out / "dataset.npz") as data:
        assert data["X"].shape == (40, 100, 13)
        assert data["X"].dtype == np.float32
        assert list(data["channels"]) == list(CHANNEL_NAMES)
        assert sorted(np.unique(data["digit"])) == list(range(10))
        assert set(data["variant"]) == {"standard", "reversed+rot+90"}
        assert set(data["user"]) == {"user1", "user2"}
        assert (data["t_end"] > data["t_start"]).all()
        assert json.loads(str(data["metadata"]))["cases"] == 40
        # A press shows in Fz (negative: into the pad) for every case.
        assert (data["X"][:, 20:80, 9].mean(axis=1) < -0.3).all()


def test_session_logs_are_robot_logs_with_labels_and_truth(dataset):
    out, summary = dataset
    logs = sorted((out / "sessions").glob("session_*.npz"))
    assert len(logs) == summary["sessions"] == 2
    log = load_robot_log(logs[0])
    for key in (
        "label_digit",
        "label_t_start",
        "label_variant",
        "label_user",
        "wrench_true",
        "touch_link",
        "motion_t_start",
        "pose_q",
        "sensor_offset_true",
        "stream_kind",
        "stream_rate_hz",
        "model_error_true",
    ):
        assert key in log.extras, key
    # Each session streams at its own rate, one of the spec's, and in turn each kind of joint stream.
    rate = float(log.extras["stream_rate_hz"])
    assert rate in DatasetSpec().rates_hz
    assert 0.95 * rate < 1 / np.median(np.diff(log.t)) < 1.05 * rate
    kinds = [str(load_robot_log(path).extras["stream_kind"]) for path in logs]
    assert kinds == ["exact", "noisy_v"]
    assert (log.v is None) == (kinds[0] == "no_v")


def test_same_seed_same_dataset(tmp_path):
    spec = DatasetSpec(users=1, per_digit=1, physics="fast", seed=9)
    generate_dataset(spec, tmp_path / "a")
    generate_dataset(spec, tmp_path / "b")
    with np.load(tmp_path / "a" / "dataset.npz") as a, np.load(tmp_path / "b" / "dataset.npz") as b:
        np.testing.assert_array_equal(a["X"], b["X"])


def test_workers_give_the_same_dataset_and_logs(tmp_path):
    # Sessions simulated in two processes: every random draw is made beforehand, in session order.
    spec = DatasetSpec(users=2, per_digit=1, physics="fast", poses="random:2", seed=5)
    one = generate_dataset(spec, tmp_path / "one")
    two = generate_dataset(spec, tmp_path / "two", workers=2)
    assert one == two and one["sessions"] >= 2
    with np.load(tmp_path / "one" / "dataset.npz") as a, np.load(tmp_path / "two" / "dataset.npz") as b:
        assert a.files == b.files
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    logs = sorted(p.name for p in (tmp_path / "one" / "sessions").iterdir())
    assert logs == sorted(p.name for p in (tmp_path / "two" / "sessions").iterdir())
    with np.load(tmp_path / "one" / "sessions" / logs[-1]) as a, np.load(tmp_path / "two" / "sessions" / logs[-1]) as b:
        np.testing.assert_array_equal(a["tau_measured"], b["tau_measured"])


def test_a_cached_dataset_is_reused_only_for_its_own_spec(tmp_path):
    spec = DatasetSpec(users=1, per_digit=1, physics="fast", seed=9)
    first = cached_dataset(spec, tmp_path)
    stamp = (tmp_path / "dataset.npz").stat().st_mtime_ns
    again = cached_dataset(spec, tmp_path)
    assert (tmp_path / "dataset.npz").stat().st_mtime_ns == stamp  # not simulated again
    np.testing.assert_array_equal(first["X"], again["X"])
    other = cached_dataset(replace(spec, seed=10), tmp_path)  # another seed: simulated, not reused
    assert json.loads(str(other["metadata"]))["spec"]["seed"] == 10
    assert not np.array_equal(first["X"][: len(other["X"])], other["X"][: len(first["X"])])


def test_a_dataset_made_with_other_features_is_segmented_again_not_simulated(tmp_path, monkeypatch):
    spec = DatasetSpec(users=1, per_digit=1, physics="fast", seed=9)
    fresh = cached_dataset(spec, tmp_path)
    assert json.loads(str(fresh["metadata"]))["features"] == FEATURES
    # As an older version wrote it: other segments, no record of how they were made.
    with np.load(tmp_path / "dataset.npz") as data:
        arrays = {key: data[key] for key in data.files}
    metadata = json.loads(str(arrays["metadata"]))
    del metadata["features"]
    arrays["metadata"] = np.array(json.dumps(metadata))
    arrays["X"] = arrays["X"] * 2.0
    np.savez(tmp_path / "dataset.npz", **arrays)

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated again")

    monkeypatch.setattr(dataset_module, "simulate_session", no_simulation)
    again = cached_dataset(spec, tmp_path)
    np.testing.assert_array_equal(again["X"], fresh["X"])
    for key in ("digit", "variant", "user", "pose", "session", "t_start"):
        np.testing.assert_array_equal(again[key], fresh[key])
    assert json.loads(str(again["metadata"])) == json.loads(str(fresh["metadata"]))
    # Without its session logs a dataset cannot be segmented again: say which are missing.
    (tmp_path / "sessions" / "session_0000.npz").unlink()
    with pytest.raises(FileNotFoundError, match=r"session_0000\.npz"):
        extract_dataset(tmp_path)


def _counting_simulations(monkeypatch) -> list[int]:
    """Counts the sessions simulated (in this process) from here on: one entry per call."""
    calls: list[int] = []
    simulate = dataset_module.simulate_session

    def counted(*args, **kwargs):
        calls.append(1)
        return simulate(*args, **kwargs)

    monkeypatch.setattr(dataset_module, "simulate_session", counted)
    return calls


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def test_an_interrupted_dataset_resumes_from_its_session_files(tmp_path, monkeypatch):
    # As a run killed part way leaves it: some sessions written, no dataset.npz, one file cut short.
    spec = DatasetSpec(users=2, per_digit=1, physics="fast", poses="random:2", seed=5)
    first = generate_dataset(spec, tmp_path)
    whole = _arrays(tmp_path / "dataset.npz")
    sessions = sorted((tmp_path / "sessions").iterdir())
    assert first["sessions"] == len(sessions) >= 3
    (tmp_path / "dataset.npz").unlink()
    sessions[0].unlink()
    sessions[1].write_bytes(sessions[1].read_bytes()[:1000])
    calls = _counting_simulations(monkeypatch)
    again = generate_dataset(spec, tmp_path)
    assert len(calls) == 2  # the missing and the truncated session; the others segmented from their files
    assert again == first
    resumed = _arrays(tmp_path / "dataset.npz")
    assert resumed.keys() == whole.keys()
    for key in whole:
        np.testing.assert_array_equal(resumed[key], whole[key], err_msg=key)


def test_session_files_of_another_spec_are_simulated_again(tmp_path, monkeypatch):
    # Same seed, so the same plans and labels: only the spec's sensors differ, and the key says so.
    spec = DatasetSpec(users=1, per_digit=1, physics="fast", seed=9)
    generate_dataset(spec, tmp_path)
    count = len(list((tmp_path / "sessions").iterdir()))
    calls = _counting_simulations(monkeypatch)
    noisier = replace(spec, sensor=replace(spec.sensor, torque_noise_nm=2 * spec.sensor.torque_noise_nm))
    generate_dataset(noisier, tmp_path)
    assert len(calls) == count
    # Files without a key (written before keys were) are simulated again too.
    for path in (tmp_path / "sessions").iterdir():
        arrays = _arrays(path)
        del arrays["job_key"]
        np.savez(path, **arrays)
    calls.clear()
    generate_dataset(noisier, tmp_path)
    assert len(calls) == count


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` and that run a multiprocessing worker."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            found.append(int(stat.parent.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_workers_end_when_their_parent_is_killed(tmp_path):
    script = (
        "from digitact.learning.datasets import DatasetSpec, generate_dataset\n"
        f"generate_dataset(DatasetSpec(users=4, per_digit=2, physics='fast'), {str(tmp_path)!r}, workers=2)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60
        while len(workers := _children(parent.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(workers) == 2, "the dataset's two workers never started"
    finally:
        parent.kill()  # no shutdown: the workers must notice by themselves
        parent.wait()
    deadline = time.monotonic() + 10
    while (alive := [w for w in workers if Path(f"/proc/{w}").exists()]) and time.monotonic() < deadline:
        time.sleep(0.2)
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived their killed parent"


def test_workers_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="workers must be at least 1"):
        generate_dataset(DatasetSpec(users=1, per_digit=1, physics="fast"), tmp_path, workers=0)


def test_matching_needs_half_the_digit(dataset):
    def touch(start, end, digit=True):
        return Touch(Segment(0, 1, start, end), np.zeros(2), np.zeros((2, 13)), 8, digit)

    touches = [touch(1.0, 3.0), touch(5.0, 5.5), touch(7.0, 9.0, digit=False)]
    assert match_touches(touches, np.array([1.1, 5.0, 7.0]), np.array([3.1, 7.0, 9.0])) == [0, None, None]


def test_simulate_command(tmp_path, capsys):
    out = tmp_path / "sim"
    assert (
        main(
            [
                "simulate",
                "--users",
                "1",
                "--per-digit",
                "1",
                "--physics",
                "fast",
                "--rates",
                "250",
                "--streams",
                "no_v",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "10 digits segmented of 10 drawn" in printed
    log = load_robot_log(next((out / "sessions").glob("*.npz")))
    assert log.v is None and float(log.extras["stream_rate_hz"]) == 250.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--variants", "mirror"], "variant 'mirror'"),
        (["--poses", "random:zero"], "poses must be"),
        (["--rates", "5000"], "--rates: each rate must be within"),
        (["--rates", "fast"], "--rates: 'fast' is not a number"),
        (["--streams", "fri"], "--streams: give some of"),
        (["--users", "0"], "at least 1"),
        (["--workers", "0"], "--workers must be at least 1"),
    ],
)
def test_simulate_rejects_bad_arguments(tmp_path, capsys, args, message):
    assert main(["simulate", *args, "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
