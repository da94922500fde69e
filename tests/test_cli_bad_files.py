"""Every command that reads a file, over a table of bad files: exit code 2, one line on stderr naming the
file once, never a traceback (run in-process: an exception escaping ``main`` fails the test)."""

import builtins
import io
import json
import logging
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from digitact.cli import main
from digitact.service.logs import save_npz_atomic

N = 300  # samples of the good idle log (0.3 s at 1 kHz)


def _good_log(path):
    t = np.arange(N) * 1e-3
    return save_npz_atomic(path, {"t": t, "q": np.zeros((N, 7)), "tau_measured": np.zeros((N, 7))})


def _npy_as_npz(path):
    np.save(path.with_suffix(".npy"), np.zeros((3, 7)))
    path.with_suffix(".npy").rename(path)
    return path


def _directory(path):
    path.mkdir()
    return path


def _text(path):
    path.write_text("t,q1,q2\n0.0,0.1,0.2\n")
    return path


def _random_bytes(path):
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    return path


def _truncated(path):
    _good_log(path)
    path.write_bytes(path.read_bytes()[:300])
    return path


def _png(path):
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0\0\0\rIHDR" + bytes(64))
    return path


def _empty(path):
    path.write_bytes(b"")
    return path


def _zip_without_arrays(path):
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("readme.txt", "not an array")
    return path


def _time_backwards(path):
    t = np.arange(N) * 1e-3
    t[100] = t[98]
    return save_npz_atomic(path, {"t": t, "q": np.zeros((N, 7)), "tau_measured": np.zeros((N, 7))})


def _lcm_garbage(path):
    path.write_bytes(b"\xed\xa1\xda\x01" + np.random.default_rng(1).bytes(500))
    return path


def _unreadable(path):
    _good_log(path)
    path.chmod(0)
    return path


def _deny_reads_of(path, monkeypatch) -> None:
    """Root reads any file whatever its mode: make opening ``path`` fail as it would for a user."""
    real_open = builtins.open

    def guarded_open(file, *args, **kwargs):
        if isinstance(file, (str, os.PathLike)) and os.path.abspath(file) == str(path):
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded_open)
    monkeypatch.setattr(io, "open", guarded_open)


# (name, how to make it under a given path); every one is a file a user might pass by mistake.
BAD_FILES = [
    ("npy renamed npz", _npy_as_npz),
    ("directory", _directory),
    ("text", _text),
    ("random bytes", _random_bytes),
    ("truncated npz", _truncated),
    ("png", _png),
    ("empty", _empty),
    ("zip of no arrays", _zip_without_arrays),
    ("unreadable", _unreadable),
    ("time backwards", _time_backwards),
    ("lcm sync word then garbage", _lcm_garbage),
]

# (command, file suffix it expects, argv given the file and a scratch folder)
COMMANDS = [
    ("estimate", ".npz", lambda f, d: ["estimate", f, "-o", str(d / "out.npz")]),
    ("recognize", ".npz", lambda f, d: ["recognize", f, "-o", str(d / "events.json")]),
    ("check-signals", ".npz", lambda f, d: ["check-signals", f]),
    ("replay", ".npz", lambda f, d: ["replay", f, "--server", "127.0.0.1:9"]),
    ("train", ".npz", lambda f, d: ["train", f, "-o", str(d / "model"), "--epochs", "1"]),
    ("evaluate", ".npz", lambda f, d: ["evaluate", "--dataset", f, "-o", str(d / "report"), "--epochs", "1"]),
    ("import-mat", ".mat", lambda f, d: ["import-mat", f, "-o", str(d / "dataset.npz")]),
]


def _assert_one_line_naming(err: str, name: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].count(name) == 1, lines[0]
    assert "np.float64" not in lines[0] and "allow_pickle" not in lines[0], lines[0]


@pytest.mark.parametrize(("kind", "make"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
@pytest.mark.parametrize(("command", "suffix", "argv"), COMMANDS, ids=[c[0] for c in COMMANDS])
def test_a_bad_input_file_is_one_line_and_exit_2(command, suffix, argv, kind, make, tmp_path, capfd, monkeypatch):
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    path = make(tmp_path / f"bad{suffix}")
    if kind == "unreadable" and os.geteuid() == 0:
        _deny_reads_of(path, monkeypatch)  # as root, chmod 000 does not stop reads: Python's open() refuses
    try:
        code = main(argv(str(path), scratch))
    finally:
        path.chmod(0o700)  # so that pytest can clean up
    err = capfd.readouterr().err
    assert code == 2, err
    _assert_one_line_naming(err, path.name)
    assert err.startswith(f"digitact {command}: error: ")
    assert EXPECTED.get(kind, "") in err, err


# What the line must say of some kinds (the rest: only that it is one line naming the file).
EXPECTED = {"unreadable": "cannot be read (Permission denied)", "directory": "folder", "empty": "empty"}


OUTPUT_COMMANDS = [
    ("estimate", lambda f, o: ["estimate", f, "-o", o]),
    ("recognize", lambda f, o: ["recognize", f, "-o", o]),
]


@pytest.mark.parametrize(("command", "argv"), OUTPUT_COMMANDS, ids=[c[0] for c in OUTPUT_COMMANDS])
def test_an_output_naming_a_directory_is_one_line_and_exit_2(command, argv, tmp_path, capfd):
    good = _good_log(tmp_path / "idle.npz")
    folder = tmp_path / "results"
    folder.mkdir()
    code = main(argv(str(good), str(folder)))
    err = capfd.readouterr().err
    assert code == 2, err
    _assert_one_line_naming(err, "results")
    assert "is a folder" in err, err


def test_an_output_inside_a_file_is_one_line_and_exit_2(tmp_path, capfd):
    good = _good_log(tmp_path / "idle.npz")
    (tmp_path / "taken").write_text("a file where a folder should be")
    code = main(["estimate", str(good), "-o", str(tmp_path / "taken" / "sub" / "out.npz")])
    err = capfd.readouterr().err
    assert code == 2, err
    assert err.count("taken") == 2 and "is a file, not a folder" in err, err  # the output, then its parent
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_text_file_named_npz_is_said_to_be_no_npz(tmp_path, capfd):
    path = _text(tmp_path / "notes.npz")
    assert main(["estimate", str(path), "-o", str(tmp_path / "out.npz")]) == 2
    err = capfd.readouterr().err
    assert "not an .npz (zip) file" in err and "pickle" not in err, err


def _absurd(path, key="q", value=1e154):
    t = np.arange(N) * 1e-3
    arrays = {"t": t, "q": np.zeros((N, 7)), "tau_measured": np.zeros((N, 7))}
    arrays[key] = arrays[key].copy()
    arrays[key][5, 1] = value
    return save_npz_atomic(path, arrays)


@pytest.mark.parametrize(
    ("key", "value", "text"),
    [
        ("q", 1e154, "key 'q', sample 5, joint 2: 1e+154 rad is outside [-2.29, 2.29] rad (joint limit ± 0.2)"),
        ("tau_measured", 1e300, "key 'tau_measured', sample 5, joint 2: 1e+300 N·m is outside [-960, 960] N·m"),
    ],
)
@pytest.mark.parametrize("command", ["estimate", "recognize", "check-signals"])
def test_a_recording_no_arm_could_make_is_refused_before_it_overflows(command, key, value, text, tmp_path, capfd):
    path = _absurd(tmp_path / "absurd.npz", key, value)
    extra = {"estimate": ["-o", str(tmp_path / "o.npz")], "recognize": ["-o", str(tmp_path / "o.json")]}
    assert main([command, str(path), *extra.get(command, [])]) == 2
    err = capfd.readouterr().err
    _assert_one_line_naming(err, path.name)
    assert text in err, err


# --- --log-format json: stderr stays one JSON object per line ----------------------------------------------


def _json_lines(err: str) -> list[dict]:
    records = [json.loads(line) for line in err.splitlines()]  # fails on any line that is not JSON
    assert all({"time", "level", "logger", "message"} <= set(r) for r in records), records
    return records


def test_json_mode_on_a_recording_that_used_to_warn_is_json_line_by_line(tmp_path):
    """q = 1e154 made numpy print overflow RuntimeWarnings as plain text; now it is refused, and the error
    itself is a JSON record. ``-W always`` shows any warning that would still be raised."""
    path = _absurd(tmp_path / "absurd.npz")
    command = [sys.executable, "-W", "always", "-m", "digitact", "--log-format", "json", "recognize", str(path)]
    done = subprocess.run([*command, "-o", str(tmp_path / "e.json")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    records = _json_lines(done.stderr)
    assert [r["level"] for r in records] == ["error"], records
    assert "key 'q', sample 5, joint 2: 1e+154 rad is outside" in records[0]["message"]
    assert records[0]["command"] == "recognize"


def test_json_mode_routes_numpy_warnings_through_the_log(tmp_path, capfd, monkeypatch):
    from digitact.commands import estimate

    real = estimate.estimate_log

    def warning_estimate(*args, **kwargs):
        np.float64(1.0) / np.float64(0.0)  # a RuntimeWarning from numpy, as an unforeseen input would raise
        return real(*args, **kwargs)

    monkeypatch.setattr(estimate, "estimate_log", warning_estimate)
    before = logging.getLogger("digitact").handlers[:]
    good = _good_log(tmp_path / "idle.npz")
    assert main(["--log-format", "json", "estimate", str(good), "-o", str(tmp_path / "o.npz")]) == 0
    records = _json_lines(capfd.readouterr().err)
    warned = [r for r in records if r["logger"] == "py.warnings"]
    assert len(warned) == 1 and "RuntimeWarning: divide by zero" in warned[0]["message"], records
    assert logging.getLogger("digitact").handlers == before  # the command's logging does not outlive it
