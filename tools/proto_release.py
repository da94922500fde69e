"""Snapshots of released protos, the baseline `buf breaking` checks proto/ against (`make lint`).

    python tools/proto_release.py snapshot v1.0.0   # copy proto/digitact/v1/*.proto to proto/releases/v1.0.0/
    python tools/proto_release.py check [v1.0.0]    # the snapshot is the tagged proto (or, untagged, proto/'s)
    python tools/proto_release.py latest            # the newest snapshot's version (what make lint compares to)

A snapshot is committed, so a clean clone without tags can still check against the last release;
once the release's git tag exists, ``check`` (and tests/test_proto_release.py) compares the snapshot
with ``git show <tag>:proto/...``. Each snapshot holds its own buf.yaml: buf takes it as a workspace
of its own, not as part of proto/'s module (the root buf.yaml excludes proto/releases from lint).
"""

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROTO_ROOT = ROOT / "proto"
PACKAGE = Path("digitact") / "v1"
RELEASES = PROTO_ROOT / "releases"
VERSION = re.compile(r"^v(\d+)\.(\d+)\.(\d+)$")
SNAPSHOT_BUF_YAML = (
    "# A released proto, the baseline of `buf breaking` (tools/proto_release.py): a workspace of its own.\n"
    "version: v2\n"
)


def _version(text: str) -> tuple[int, int, int]:
    match = VERSION.match(text)
    if not match:
        raise SystemExit(f"version: {text!r} is not vMAJOR.MINOR.PATCH (e.g. v1.0.0)")
    return tuple(int(x) for x in match.groups())


def releases() -> list[str]:
    """The snapshot versions, oldest first."""
    found = [p.name for p in RELEASES.iterdir() if p.is_dir() and VERSION.match(p.name)] if RELEASES.is_dir() else []
    return sorted(found, key=_version)


def current_protos() -> dict[str, str]:
    """proto/'s API files by path relative to proto/ (e.g. ``digitact/v1/digitact.proto``)."""
    return {str(p.relative_to(PROTO_ROOT)): p.read_text() for p in sorted((PROTO_ROOT / PACKAGE).glob("*.proto"))}


def snapshot_protos(version: str) -> dict[str, str]:
    """The snapshot's API files, by the same paths."""
    folder = RELEASES / version
    return {str(p.relative_to(folder)): p.read_text() for p in sorted((folder / PACKAGE).glob("*.proto"))}


def tagged_protos(version: str, paths) -> dict[str, str] | None:
    """The files at git tag ``version`` (None when this clone has no such tag)."""
    has_tag = subprocess.run(
        ["git", "rev-parse", "--verify", "--quiet", f"refs/tags/{version}"], cwd=ROOT, capture_output=True
    )
    if has_tag.returncode != 0:
        return None
    out = {}
    for path in paths:
        shown = subprocess.run(
            ["git", "show", f"{version}:proto/{path}"], cwd=ROOT, capture_output=True, text=True, check=False
        )
        out[path] = shown.stdout if shown.returncode == 0 else None
    return out


def snapshot(version: str) -> int:
    _version(version)
    folder = RELEASES / version
    (folder / PACKAGE).mkdir(parents=True, exist_ok=True)
    for stale in (folder / PACKAGE).glob("*.proto"):
        stale.unlink()
    for path, text in current_protos().items():
        (folder / path).write_text(text)
    (folder / "buf.yaml").write_text(SNAPSHOT_BUF_YAML)
    print(f"wrote {folder.relative_to(ROOT)} ({len(current_protos())} files): commit it, then tag {version}")
    return 0


def check(version: str | None) -> int:
    version = version or (releases() or [None])[-1]
    if version is None:
        print("no release snapshot under proto/releases: run `python tools/proto_release.py snapshot v1.0.0`")
        return 1
    saved = snapshot_protos(version)
    if not saved:
        print(f"proto/releases/{version} holds no {PACKAGE}/*.proto")
        return 1
    tagged = tagged_protos(version, saved)
    against, name = (tagged, f"tag {version}") if tagged is not None else (current_protos(), "proto/ (no tag yet)")
    differ = sorted(path for path in set(saved) | set(against) if saved.get(path) != against.get(path))
    if differ:
        print(f"proto/releases/{version} differs from {name}: {', '.join(differ)}")
        if tagged is None:
            print(f"  before tagging, run `python tools/proto_release.py snapshot {version}` and commit it")
        return 1
    print(f"proto/releases/{version} is {name} ({len(saved)} files)")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("snapshot", help="copy proto/ to proto/releases/VERSION").add_argument("version")
    commands.add_parser("check", help="compare a snapshot with its tag").add_argument("version", nargs="?")
    commands.add_parser("latest", help="print the newest snapshot's version")
    args = parser.parse_args()
    if args.command == "snapshot":
        return snapshot(args.version)
    if args.command == "check":
        return check(args.version)
    newest = releases()
    if not newest:
        print("no release snapshot under proto/releases", file=sys.stderr)
        return 1
    print(newest[-1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
