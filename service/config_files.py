"""Typed config files: YAML or TOML over dataclass defaults (Drake's yaml_load_typed); errors name the field."""

from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import TypeVar

import yaml
from pydrake.common.yaml import yaml_load_typed

__all__ = ["ConfigFileError", "load_config_file"]

T = TypeVar("T")


class ConfigFileError(ValueError):
    """A configuration file that cannot be used; the message names the file and the field."""


def load_config_file(schema: type[T], path: str | Path, defaults: T | None = None) -> T:
    """Reads ``path`` (YAML; TOML when it ends in ``.toml``) into the dataclass ``schema``, over ``defaults``.

    Raises ConfigFileError naming the field for unknown fields, wrong types
    and unreadable files.
    """
    path = Path(path)
    defaults = schema() if defaults is None else defaults
    if path.suffix == ".toml":
        raw = _read_toml(path)
        text = yaml.safe_dump(raw)
    else:
        try:
            text = path.read_text()
            raw = yaml.safe_load(text)
        except (OSError, yaml.YAMLError) as error:
            raise ConfigFileError(f"{path}: cannot read it as YAML ({error})") from error
    if raw is None:
        return defaults
    if not isinstance(raw, dict):
        raise ConfigFileError(f"{path}: expected a mapping of field: value, got {type(raw).__name__}")
    if is_dataclass(schema):
        known = {f.name for f in fields(schema)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ConfigFileError(f"{path}: unknown field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    try:
        return yaml_load_typed(schema=schema, data=text, defaults=defaults)
    except (RuntimeError, ValueError) as error:
        # Drake's message rarely names the field: find it by loading one field at a time.
        for key in raw:
            try:
                yaml_load_typed(schema=schema, data=yaml.safe_dump({key: raw[key]}), defaults=defaults)
            except (RuntimeError, ValueError) as field_error:
                raise ConfigFileError(f"{path}: field '{key}': {field_error}") from error
        raise ConfigFileError(f"{path}: {error}") from error


def _read_toml(path: Path) -> dict:
    try:
        import tomllib  # Python 3.11+
    except ImportError as error:  # pragma: no cover - Python 3.10
        raise ConfigFileError(f"{path}: TOML needs Python 3.11 or newer; use YAML") from error
    try:
        return tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ConfigFileError(f"{path}: cannot read it as TOML ({error})") from error
