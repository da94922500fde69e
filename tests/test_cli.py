"""The ``digitact`` command line: estimate over a log, and bad input as one clear line with exit code 2."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from digitact.cli import main
from digitact.service.estimation.isolation import PAD_CONTACT
from digitact.service.logs import save_npz_atomic

OUTPUT_KEYS = {
    "t": (None,),
    "tau_ext": (None, 7),
    "wrench": (None, 6),
    "contact_point": (None, 2),
    "residual": (None,),
    "contact_link": (None,),
}


@pytest.fixture(scope="module")
def log_path(tmp_path_factory, stroke_log):
    return save_npz_atomic(tmp_path_factory.mktemp("logs") / "stroke.npz", stroke_log)


def check_output(path, n):
    with np.load(path) as out:
        assert set(out.files) == set(OUTPUT_KEYS)
        for key, shape in OUTPUT_KEYS.items():
            assert out[key].shape == (n, *shape[1:]), key
        assert out["contact_link"].dtype.kind == "i"
        return {key: out[key] for key in out.files}


def test_estimate_writes_every_output_and_finds_the_touch(log_path, stroke_log, stroke_profile, tmp_path, capsys):
    out_path = tmp_path / "out.npz"
    assert main(["estimate", str(log_path), "-o", str(out_path)]) == 0
    out = check_output(out_path, len(stroke_log["t"]))
    printed = capsys.readouterr().out
    assert "pad contact in" in printed and f"wrote {out_path}" in printed
    on_pad = out["contact_link"] == PAD_CONTACT
    t = out["t"]
    assert on_pad[(t > stroke_profile.start_s + 0.05) & (t < stroke_profile.start_s + 1.9)].all()
    assert not on_pad[t < stroke_profile.start_s].any()
    assert np.isnan(out["contact_point"][t < stroke_profile.start_s]).all()


def test_estimate_without_v_and_in_passthrough_mode(stroke_log, tmp_path, capsys):
    no_v = {k: v for k, v in stroke_log.items() if k != "v"}
    path = save_npz_atomic(tmp_path / "no_v.npz", no_v)
    assert main(["estimate", str(path), "-o", str(tmp_path / "a.npz")]) == 0
    printed = capsys.readouterr().out
    assert "no v in the log" in printed and "estimator split, q filtered at" in printed
    # Passthrough: a log carrying the robot's own τ_ext (here: our estimate, as a stand-in).
    first = check_output(tmp_path / "a.npz", len(stroke_log["t"]))
    robot = dict(stroke_log, tau_ext=first["tau_ext"])
    robot.pop("tau_measured")
    path = save_npz_atomic(tmp_path / "robot_tau_ext.npz", robot)
    assert main(["estimate", str(path), "-o", str(tmp_path / "b.npz"), "--mode", "passthrough"]) == 0
    second = check_output(tmp_path / "b.npz", len(stroke_log["t"]))
    np.testing.assert_allclose(second["wrench"], first["wrench"], atol=1e-9)


def bad(tmp_path, **changes):
    rng = np.random.default_rng(0)
    log = {"t": np.arange(10) * 1e-3, "q": rng.normal(size=(10, 7)), "tau_measured": rng.normal(size=(10, 7))}
    log.update(changes)
    log = {k: v for k, v in log.items() if v is not None}
    return str(save_npz_atomic(tmp_path / "bad.npz", log))


BAD_INPUTS = [
    ("missing key", lambda p: [bad(p, tau_measured=None)], "key 'tau_measured': missing"),
    ("wrong joint count", lambda p: [bad(p, q=np.zeros((10, 6)))], "key 'q': has 6 joints, expected 7"),
    ("NaN", lambda p: [bad(p, tau_measured=np.full((10, 7), np.nan))], "key 'tau_measured': holds 70 NaN"),
    ("time backwards", lambda p: [bad(p, t=np.r_[0.0, 2.0, 1.0, np.arange(3, 10.0)])], "key 't': must be strictly"),
    ("wrong shape", lambda p: [bad(p, q=np.zeros((9, 7)))], "key 'q': expected shape (10, 7)"),
    ("not a file", lambda p: [str(p / "missing.npz")], "no such file"),
    ("corrupt file", lambda p: [str((p / "c.npz").write_bytes(b"xx") and p / "c.npz")], "not an .npz (zip) file"),
    ("passthrough without tau_ext", lambda p: [bad(p), "--mode", "passthrough"], "key 'tau_ext': missing"),
    ("bad gain", lambda p: [bad(p), "--gain", "-1"], "--gain must be positive"),
    ("missing robot config", lambda p: [bad(p), "--robot-config", str(p / "none.yaml")], "--robot-config"),
]


@pytest.mark.parametrize(("case", "make_args", "message"), BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_is_one_line_and_exit_code_2(case, make_args, message, tmp_path, capsys):
    out_path = tmp_path / "out.npz"
    args = make_args(tmp_path)
    assert main(["estimate", args[0], "-o", str(out_path), *args[1:]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("digitact estimate: error: ")
    assert message in err
    assert not out_path.exists()


def test_bad_robot_config_contents(tmp_path, capsys):
    config = tmp_path / "robot.yaml"
    config.write_text("pad_mass_kg: heavy\n")
    assert main(["estimate", bad(tmp_path), "-o", str(tmp_path / "o.npz"), "--robot-config", str(config)]) == 2
    err = capsys.readouterr().err
    assert "--robot-config" in err and "pad_mass_kg" in err and err.count("\n") == 1


def test_console_script_is_installed_and_reports_errors_without_traceback(tmp_path):
    # The script lives beside the interpreter running the tests (the project's venv).
    exe = shutil.which("digitact", path=str(Path(sys.executable).parent))
    assert exe, "the digitact console script is not installed beside this Python"
    result = subprocess.run(
        [exe, "estimate", bad(tmp_path, q=np.zeros((10, 6))), "-o", str(tmp_path / "o.npz")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "key 'q': has 6 joints" in result.stderr
