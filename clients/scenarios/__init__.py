"""Scenario files shipped with the package (``digitact sim-robot --scenario NAME``)."""

from importlib.resources import files
from pathlib import Path

__all__ = ["builtin_scenarios", "resolve_scenario"]


def builtin_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.name.removesuffix(".yaml") for p in Path(str(files(__name__))).glob("*.yaml"))


def resolve_scenario(name_or_path: str) -> Path:
    """A scenario file: an existing path, else a shipped scenario's name (``fruit_delivery``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = Path(str(files(__name__))) / f"{name_or_path.removesuffix('.yaml')}.yaml"
    return shipped if shipped.is_file() else path
