"""The v1 contract cannot break by accident: buf lint and buf breaking against the last release's snapshot,
the snapshot is the tagged proto, and the .proto states the rules the service enforces (units, robot ids)."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from digitact.service.core.core import ROBOT_ID_PATTERN

REPO = Path(__file__).resolve().parents[1]
PROTO = REPO / "proto" / "digitact" / "v1" / "digitact.proto"
BUF = REPO / "tools" / "buf" / "node_modules" / ".bin" / "buf"
needs_buf = pytest.mark.skipif(not BUF.exists(), reason="buf is not installed: `make lint` (npm ci in tools/buf)")


def _release_tool(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO / "tools" / "proto_release.py"), *args], capture_output=True, text=True, cwd=REPO
    )


def test_the_last_release_snapshot_is_its_tagged_proto():
    latest = _release_tool("latest")
    assert latest.returncode == 0, latest.stderr
    version = latest.stdout.strip()
    tagged = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"refs/tags/{version}"], cwd=REPO)
    if tagged.returncode != 0:
        pytest.skip(f"no git tag {version} in this clone (a clean CI clone may carry none): nothing to compare")
    snapshot = REPO / "proto" / "releases" / version / "digitact" / "v1" / "digitact.proto"
    shown = subprocess.run(
        ["git", "show", f"{version}:proto/digitact/v1/digitact.proto"], cwd=REPO, capture_output=True, text=True
    )
    assert shown.returncode == 0, shown.stderr
    assert snapshot.read_text() == shown.stdout, f"proto/releases/{version} is not the proto tagged {version}"
    check = _release_tool("check", version)
    assert check.returncode == 0, check.stdout


@needs_buf
def test_buf_lint_and_breaking_pass():
    version = _release_tool("latest").stdout.strip()
    for args in (["lint"], ["breaking", "--against", f"proto/releases/{version}"]):
        result = subprocess.run([str(BUF), *args], cwd=REPO, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, f"buf {' '.join(args)}:\n{result.stdout}{result.stderr}"


@needs_buf
def test_buf_breaking_names_a_renumbered_field(tmp_path):
    """The check can fail: a copy of the tree with one field renumbered is refused, the field named."""
    shutil.copy(REPO / "buf.yaml", tmp_path / "buf.yaml")
    shutil.copytree(REPO / "proto", tmp_path / "proto")
    version = _release_tool("latest").stdout.strip()
    copy = tmp_path / "proto" / "digitact" / "v1" / "digitact.proto"
    text = copy.read_text()
    assert text.count("double residual = 8;") == 1
    copy.write_text(text.replace("double residual = 8;", "double residual = 18;"))
    result = subprocess.run(
        [str(BUF), "breaking", "--against", f"proto/releases/{version}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0 and 'field "8" with name "residual"' in result.stdout, result.stdout


def _fields_with_comments(text: str):
    """(message, type, name, the comment lines just above it) for each scalar double field."""
    message, comment = None, []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("message "):
            message, comment = stripped.split()[1], []
        elif stripped.startswith("//"):
            comment.append(stripped)
        elif m := re.match(r"(repeated )?(double|map<string, double>) (\w+) = \d+;", stripped):
            yield message, m.group(2), m.group(3), " ".join(comment)
            comment = []
        else:
            comment = []


def test_every_number_field_of_the_proto_states_its_unit():
    """Each double's comment gives its unit in brackets ([s], [rad], [N*m], [0, 1], ...)."""
    missing = [f"{message}.{name}" for message, _, name, comment in _fields_with_comments(PROTO.read_text())
               if not re.search(r"\[[^\]]+\]", comment)]  # fmt: skip
    assert missing == []


def test_the_robot_id_rule_in_the_proto_is_the_one_enforced():
    """The .proto states the rule as the very regular expression the core checks ids with."""
    assert f"regular expression {ROBOT_ID_PATTERN.pattern}" in " ".join(
        line.strip().lstrip("/").strip() for line in PROTO.read_text().splitlines()
    )
