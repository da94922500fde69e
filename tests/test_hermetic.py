"""The project stands alone: nothing refers to the developers' shared folder or to Drake's remote models."""

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def tracked_files():
    listed = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True)
    if listed.returncode == 0 and listed.stdout.strip():
        return [REPO / line for line in listed.stdout.splitlines()]
    return [p for p in REPO.rglob("*") if p.is_file() and ".venv" not in p.parts and ".git" not in p.parts]


def test_no_file_needs_the_shared_reference_folder():
    this = Path(__file__).resolve()
    offenders = []
    for path in tracked_files():
        if path.resolve() == this or not path.is_file() or path.suffix in (".png", ".npz"):
            continue
        text = path.read_text(errors="ignore")
        if "../shared" in text or "shared/reference" in text:
            offenders.append(str(path.relative_to(REPO)))
    assert offenders == []


def test_no_product_file_loads_drakes_remote_model_package():
    """Tests may name the URL to check for it; nothing outside tests/ may use it."""
    offenders = [
        str(p.relative_to(REPO))
        for p in tracked_files()
        if p.is_file()
        and "tests" not in p.relative_to(REPO).parts
        and p.suffix not in (".png", ".npz")
        and "package://drake_models" in p.read_text(errors="ignore")
    ]
    assert offenders == []


def test_every_python_package_is_listed_for_installation():
    """A folder with an __init__.py that pyproject.toml does not list would be missing from a wheel."""
    import tomllib

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = set()
    for package, folder in config["package-dir"].items():
        for init in (REPO / folder).rglob("__init__.py"):
            found.add(".".join([package, *init.parent.relative_to(REPO / folder).parts]))
    assert sorted(found - set(config["packages"])) == []
