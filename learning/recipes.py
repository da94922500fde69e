"""Training recipes: a digit model's whole setting as typed YAML (``recipes/*.yaml``).

A recipe names the network (``classifier``), the training (``training``: ``TrainingConfig``), the torch
threads (float sums depend on them), and the simulated datasets it is trained on, each a name, its
variants and a ``DatasetSpec`` (writers, poses, physics, seeds, sensors). ``digitact train --recipe``
builds the datasets (or reuses a cache of them), pools them in order and trains; the model's summary
records what the recipe fixed (``recipe_summary``), so the recipe of a shipped model can be checked
against its model.json without training (tests/test_recipes.py).

A recipe without datasets (``recipes/paper.yaml``) is a setting for a dataset given on the command line.
"""

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import yaml

from digitact.clients.simulation.writers import parse_variant
from digitact.learning.datasets import FEATURES, DatasetSpec, cached_dataset
from digitact.learning.training import TrainingConfig, fit_model
from digitact.service.config_files import ConfigFileError, load_config_file
from digitact.service.recognition.classifiers import ClassifierConfig
from digitact.service.recognition.model import DigitModel

__all__ = [
    "Recipe",
    "RecipeDataset",
    "build_datasets",
    "dataset_folder",
    "load_recipe",
    "recipe_summary",
    "train_recipe",
    "weights_digest",
]


@dataclass
class RecipeDataset:
    """One simulated dataset of a recipe."""

    name: str = ""
    """How the model's summary and the cache folder name it (``train, fast physics``)."""
    variants: list[str] = field(default_factory=lambda: ["standard"])
    """How its digits are drawn, by name (``standard``, ``reversed``, ``rot+90``, ``rot:45`` …)."""
    spec: DatasetSpec = field(default_factory=DatasetSpec)
    """Everything else about it (its ``variants`` come from the field above)."""

    def dataset_spec(self) -> DatasetSpec:
        """The ``DatasetSpec`` to simulate: ``spec`` with the named variants, checked."""
        return replace(self.spec, variants=[parse_variant(v) for v in self.variants])


@dataclass
class Recipe:
    """A digit model's training setting: network, training, threads and datasets."""

    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)
    threads: int = 2
    """torch threads for training: the weights are bit-identical for the same data and thread count."""
    datasets: list[RecipeDataset] = field(default_factory=list)
    """The simulated training sets, pooled in this order; none: the dataset given on the command line."""
    exclude_styles: list[str] = field(default_factory=list)
    """Style families whose writers are left out of the training sets (candidates chosen on the
    style-validation writers are trained without their family)."""
    cache_dir: str = "out/datasets"
    """Where the datasets are simulated to and reused from (relative to the working directory), one
    folder per dataset named after it."""


def load_recipe(path: str | Path) -> Recipe:
    """Reads a recipe; ConfigFileError names the file and the field for unknown fields, wrong types
    and values the settings refuse."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigFileError(f"{path}: cannot read it as YAML ({error})") from error
    # A DatasetSpec's variants are frozen dataclasses the typed loader cannot fill: they are named
    # beside the spec instead.
    for i, entry in enumerate(raw.get("datasets") or []):
        if isinstance(entry, dict) and isinstance(entry.get("spec"), dict) and "variants" in entry["spec"]:
            raise ConfigFileError(f"{path}: field 'datasets[{i}].spec.variants': name them in datasets[{i}].variants")
    recipe = load_config_file(Recipe, path)
    # The loader sets fields one by one; construct each part again so that its own checks run.
    parts = [("classifier", lambda: replace(recipe.classifier)), ("training", lambda: replace(recipe.training))]
    for i, entry in enumerate(recipe.datasets):
        parts.append((f"datasets[{i}]", entry.dataset_spec))
    for name, check in parts:
        try:
            check()
        except ValueError as error:
            raise ConfigFileError(f"{path}: field '{name}': {error}") from error
    names = [entry.name for entry in recipe.datasets]
    if "" in names or len(set(names)) != len(names):
        raise ConfigFileError(f"{path}: field 'datasets': every dataset needs a name of its own, got {names}")
    if recipe.threads < 1:
        raise ConfigFileError(f"{path}: field 'threads': at least 1, got {recipe.threads}")
    return recipe


def dataset_folder(recipe: Recipe, entry: RecipeDataset, cache_dir: str | Path | None = None) -> Path:
    """The cache folder of one of the recipe's datasets (``train, fast physics`` → ``train_fast_physics``)."""
    root = Path(cache_dir if cache_dir is not None else recipe.cache_dir)
    return root / entry.name.replace(" ", "_").replace(",", "")


def build_datasets(
    recipe: Recipe,
    *,
    cache_dir: str | Path | None = None,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, np.ndarray]]:
    """The arrays of each of the recipe's datasets, in its order: reused from the cache when they were
    made from the same spec, simulated (``workers`` processes, default every core) otherwise."""
    workers = workers or os.cpu_count() or 1
    return [
        cached_dataset(
            entry.dataset_spec(), dataset_folder(recipe, entry, cache_dir), workers=workers, progress=progress
        )
        for entry in recipe.datasets
    ]


def recipe_summary(recipe: Recipe) -> dict:
    """What the recipe fixes of a model's model.json, as the model's summary holds it: ``classifier``
    (the network) and, under ``summary``, ``training``, ``training_sets`` (each with its full spec:
    writers, poses, physics, seeds, sensors), ``excluded_styles`` and ``resampling``."""
    sets = {}
    for entry in recipe.datasets:
        spec = entry.dataset_spec()
        sets[entry.name] = {
            **{key: getattr(spec, key) for key in ("users", "per_digit", "poses", "physics")},
            "variants": [variant.name for variant in spec.variants],
            "streams": list(spec.streams),
            "rates_hz": list(spec.rates_hz or []),
            # As the dataset file stores its spec (what the cache compares).
            "spec": json.loads(json.dumps(asdict(spec))),
        }
    return {
        "classifier": asdict(recipe.classifier),
        "summary": {
            "training": asdict(recipe.training),
            "training_sets": sets,
            "excluded_styles": list(recipe.exclude_styles),
            "resampling": FEATURES["resampling"],
        },
    }


def pooled(parts: list[dict[str, np.ndarray]], exclude_styles: list[str]) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(X, digit, channels) of the datasets one after the other, without the writers of ``exclude_styles``."""
    channels = {tuple(str(c) for c in part["channels"]) for part in parts}
    if len(channels) != 1:
        raise ValueError(f"datasets with different channels cannot be pooled: {sorted(channels)}")
    X, y = [], []
    for part in parts:
        keep = ~np.isin(part["style"], exclude_styles) if exclude_styles else np.ones(len(part["digit"]), bool)
        X.append(part["X"][keep])
        y.append(part["digit"][keep])
    return np.concatenate(X), np.concatenate(y), channels.pop()


def train_recipe(
    recipe: Recipe,
    parts: list[dict[str, np.ndarray]],
    *,
    progress: Callable[[int, float], None] | None = None,
) -> DigitModel:
    """The model of ``recipe`` trained on its datasets' arrays ``parts`` (``build_datasets``), its summary
    completed with ``recipe_summary``; deterministic for the recipe on one machine."""
    if len(parts) != len(recipe.datasets):
        raise ValueError(f"the recipe names {len(recipe.datasets)} datasets, {len(parts)} given")
    X, y, channels = pooled(parts, recipe.exclude_styles)
    threads = torch.get_num_threads()
    torch.set_num_threads(recipe.threads)
    try:
        model = fit_model(
            X, y, source_channels=channels, classifier=recipe.classifier, training=recipe.training, progress=progress
        )
    finally:
        torch.set_num_threads(threads)
    model.summary.update(recipe_summary(recipe)["summary"])
    return model


def weights_digest(folder: str | Path) -> str:
    """SHA-256 of a model folder's weights: every tensor of ``weights.pt`` (name, dtype, shape, bytes) in
    name order. The file's own bytes also hold zip metadata, so two equal networks may differ there."""
    state = torch.load(Path(folder) / "weights.pt", map_location="cpu", weights_only=True)
    digest = hashlib.sha256()
    for name in sorted(state):
        tensor = state[name].detach().cpu().contiguous()
        digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)}\n".encode())
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()
