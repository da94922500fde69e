"""The robot-log format: every kind of bad file gets an error naming the key and the problem."""

import numpy as np
import pytest

from digitact.service.logs import RobotLogError, load_robot_log, save_npz_atomic, validate_robot_log

N = 20


def good_log(**changes):
    rng = np.random.default_rng(0)
    log = {
        "t": np.arange(N) * 1e-3,
        "q": rng.normal(size=(N, 7)),
        "v": rng.normal(size=(N, 7)),
        "tau_measured": rng.normal(size=(N, 7)),
    }
    for key, value in changes.items():
        if value is None:
            log.pop(key)
        else:
            log[key] = value
    return log


def with_nan(key, index):
    array = good_log()[key].copy()
    array[index] = np.nan
    return array


BAD_LOGS = [
    ("t missing", good_log(t=None), "t", "missing"),
    ("q missing", good_log(q=None), "q", "missing"),
    ("tau_measured missing", good_log(tau_measured=None), "tau_measured", "missing"),
    ("t 2-D", good_log(t=np.zeros((N, 1))), "t", "shape"),
    ("one sample", {k: v[:1] for k, v in good_log().items()}, "t", "at least 2"),
    ("t repeats", good_log(t=np.r_[0.0, 0.0, np.arange(2, N) * 1e-3]), "t", "strictly increasing"),
    ("t goes back", good_log(t=np.r_[np.arange(10), np.arange(5, 5 + N - 10)] * 1e-3), "t", "strictly increasing"),
    ("t NaN", good_log(t=with_nan("t", 3)), "t", "NaN"),
    ("q Inf", good_log(q=np.where(np.eye(N, 7, dtype=bool), np.inf, 0.0)), "q", "NaN/Inf"),
    ("v NaN", good_log(v=with_nan("v", (4, 2))), "v", "sample 4, joint 3"),
    ("tau NaN", good_log(tau_measured=with_nan("tau_measured", (0, 0))), "tau_measured", "NaN"),
    ("6 joints", good_log(q=np.zeros((N, 6))), "q", "6 joints, expected 7"),
    ("8 joints in tau", good_log(tau_measured=np.zeros((N, 8))), "tau_measured", "8 joints"),
    ("q too short", good_log(q=np.zeros((N - 1, 7))), "q", "to match t"),
    ("q 1-D", good_log(q=np.zeros(N)), "q", "shape"),
    ("tau_ext wrong length", good_log(tau_ext=np.zeros((N + 2, 7))), "tau_ext", "to match t"),
    ("q strings", good_log(q=np.full((N, 7), "x")), "q", "numbers"),
]


@pytest.mark.parametrize(("case", "arrays", "key", "problem"), BAD_LOGS, ids=[c[0] for c in BAD_LOGS])
def test_bad_logs_name_the_key_and_the_problem(case, arrays, key, problem):
    with pytest.raises(RobotLogError) as error:
        validate_robot_log(arrays)
    assert error.value.key == key
    assert problem in str(error.value)
    assert f"'{key}'" in str(error.value)


def test_a_good_log_round_trips_with_extras(tmp_path):
    arrays = good_log(wrench_true=np.ones((N, 6)))
    path = save_npz_atomic(tmp_path / "sub" / "log.npz", arrays)
    log = load_robot_log(path)
    assert log.num_samples == N
    np.testing.assert_array_equal(log.q, arrays["q"])
    np.testing.assert_array_equal(log.extras["wrench_true"], arrays["wrench_true"])
    assert log.tau_ext is None
    assert set(log.arrays()) == set(arrays)


def test_v_and_tau_ext_are_optional_and_passthrough_needs_no_tau_measured():
    assert validate_robot_log(good_log(v=None)).v is None
    log = validate_robot_log(good_log(tau_measured=None, tau_ext=np.zeros((N, 7))), require_tau_measured=False)
    assert log.tau_measured is None and log.tau_ext is not None
    with pytest.raises(RobotLogError, match="tau_ext"):
        validate_robot_log(good_log(tau_measured=None), require_tau_measured=False)


@pytest.mark.parametrize(
    "content",
    [b"", b"not a zip at all", b"PK\x03\x04 truncated"],
    ids=["empty", "garbage", "truncated zip"],
)
def test_unreadable_files_are_reported_not_raised(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(RobotLogError, match=r"not (a readable \.npz|an \.npz \(zip\) file)"):
        load_robot_log(path)


def test_truncated_real_log_is_reported(tmp_path):
    path = save_npz_atomic(tmp_path / "log.npz", good_log())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RobotLogError, match="not a readable"):
        load_robot_log(path)


def test_pickled_objects_are_refused(tmp_path):
    path = tmp_path / "pickle.npz"
    np.savez(path, t=np.arange(3.0), q=np.array([object()] * 3, dtype=object))
    with pytest.raises(RobotLogError):
        load_robot_log(path)


def test_missing_file(tmp_path):
    with pytest.raises(RobotLogError, match="no such file"):
        load_robot_log(tmp_path / "nope.npz")


def test_save_is_atomic_and_leaves_nothing_behind_on_failure(tmp_path):
    path = save_npz_atomic(tmp_path / "log.npz", good_log())
    before = path.read_bytes()

    class Unsavable:
        def __array__(self, *args, **kwargs):
            raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        save_npz_atomic(path, {"t": Unsavable()})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["log.npz"]


def test_saved_files_get_ordinary_permissions(tmp_path):
    import os
    import stat

    path = save_npz_atomic(tmp_path / "log.npz", good_log())
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
