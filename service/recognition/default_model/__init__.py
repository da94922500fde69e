"""The shipped default digit model (``model.json`` + ``weights.pt`` in this folder) and how to load it."""

from importlib.resources import files
from pathlib import Path

from digitact.service.recognition.model import DigitModel, ModelFileError

__all__ = ["default_model_dir", "load_default_model"]


def default_model_dir() -> Path:
    """The folder of the shipped model."""
    return Path(str(files("digitact.service.recognition.default_model")))


def load_default_model() -> DigitModel:
    """The shipped model; ModelFileError if this installation has none."""
    folder = default_model_dir()
    if not (folder / "model.json").is_file():
        recipe = "digitact train --recipe recipes/default_model.yaml"
        raise ModelFileError(f"{folder}: no default model shipped here; train one ({recipe})")
    return DigitModel.load(folder)
