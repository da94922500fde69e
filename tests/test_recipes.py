"""Training recipes (recipes/*.yaml, digitact.learning.recipes): the shipped model's recipe against its
model.json without training, the paper's against `digitact train`'s defaults, errors that name the
field, and a tiny recipe trained twice to the same weights bit for bit."""

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from digitact.cli import build_parser, main
from digitact.commands.train import recipe_from_arguments
from digitact.learning.recipes import load_recipe, recipe_summary, weights_digest
from digitact.learning.training import TrainingConfig
from digitact.service.config_files import ConfigFileError
from digitact.service.recognition.default_model import default_model_dir

REPO = Path(__file__).resolve().parents[1]
RECIPES = REPO / "recipes"


def test_the_default_model_recipe_gives_the_shipped_model_json():
    """Architecture, hidden size, channels, epochs, schedule, augmentation, seeds and every training set's
    spec (writers, poses, physics, seeds, sensors) as the shipped model.json records them."""
    shipped = json.loads((default_model_dir() / "model.json").read_text())
    ours = recipe_summary(load_recipe(RECIPES / "default_model.yaml"))
    assert ours["classifier"] == shipped["classifier"]
    for key, value in ours["summary"].items():
        recorded = shipped["summary"][key]
        if key == "training":
            # A training field added after the model was trained left its training as it was: at its default.
            recorded = asdict(TrainingConfig()) | recorded
        assert value == recorded, key
    # The headline settings, spelt out (the description of the shipped model).
    assert (shipped["classifier"]["hidden"], shipped["classifier"]["channels"]) == (64, "wrench+touch")
    training = ours["summary"]["training"]
    assert (training["epochs"], training["lr_schedule"], training["seed"]) == (200, "cosine", 0)
    seeds = [entry["spec"]["seed"] for entry in ours["summary"]["training_sets"].values()]
    assert seeds == [1000, 5000, 5100]
    assert shipped["inference_rotations"] == training["inference_rotations"] == 4
    assert (training["rotation_step_deg"], training["rotation_jitter_deg"]) == (45.0, 10.0)


def test_the_paper_recipe_is_what_digitact_train_does_without_one():
    paper = load_recipe(RECIPES / "paper.yaml")
    defaults = recipe_from_arguments(build_parser().parse_args(["train", "data.npz", "-o", "m"]))
    assert paper.classifier == defaults.classifier
    assert paper.training == defaults.training
    assert (paper.classifier.hidden, paper.classifier.channels, paper.training.lr_schedule) == (
        23,
        "wrench",
        "constant",
    )
    assert paper.training.epochs == 500 and paper.datasets == []


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("classifier: {hiden: 64}", "classifier"),
        ("training: {epochs: ten}", "training"),
        ("training: {lr_schedule: step}", "training"),
        ("classifier: {channels: wrench+smell}", "classifier"),
        ("epoch: 3", "epoch"),
        ("threads: 0", "threads"),
        ("datasets: [{name: a, spec: {users: 0}}]", "datasets[0]"),
        ("datasets: [{name: a, variants: [sideways]}]", "datasets[0]"),
        ("datasets: [{name: a, spec: {variants: []}}]", "datasets[0].spec.variants"),
        ("datasets: [{name: a}, {name: a}]", "datasets"),
    ],
)
def test_a_bad_recipe_is_refused_naming_the_field(tmp_path, text, named):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigFileError) as error:
        load_recipe(path)
    assert named in str(error.value) and str(path) in str(error.value)


def test_train_refuses_flags_beside_a_recipe(capsys):
    assert main(["train", "--recipe", str(RECIPES / "paper.yaml"), "data.npz", "-o", "m", "--hidden", "8"]) != 0
    assert "--hidden: the recipe sets these" in capsys.readouterr().err


TINY = """
classifier: {hidden: 4, channels: wrench+touch}
training: {epochs: 2, seed: SEED, augment: physical, reversed_copies: true, random_rotation: true,
           crop_fraction: 0.1, lr_schedule: cosine, test_fraction: 0.3, inference_rotations: 3}
threads: 2  # as the shipped recipe: float sums depend on the thread count
datasets:
  - name: tiny, fast physics
    spec: {users: 1, per_digit: 1, poses: home, physics: fast, seed: 11, first_user: 950, digits_per_session: 10,
           session: {taps: 0, motions: 0}}
"""


def test_a_tiny_recipe_trains_to_the_same_weights_twice(tmp_path, capsys):
    """Simulated once, then reused from the cache; two trainings give bit-identical weights, `--check`
    says so (exit 0) and prints both hashes; another seed gives other weights and `--check` fails."""
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(TINY.replace("SEED", "3"))
    cache = tmp_path / "cache"
    assert (
        main(["train", "--recipe", str(recipe), "--cache", str(cache), "-o", str(tmp_path / "a"), "--workers", "1"])
        == 0
    )
    dataset = cache / "tiny_fast_physics" / "dataset.npz"
    made = dataset.stat().st_mtime_ns
    assert main(["train", "--recipe", str(recipe), "--cache", str(cache), "-o", str(tmp_path / "b")]) == 0
    assert dataset.stat().st_mtime_ns == made  # reused, not simulated again
    assert weights_digest(tmp_path / "a") == weights_digest(tmp_path / "b")
    document = json.loads((tmp_path / "a" / "model.json").read_text())
    expected = recipe_summary(load_recipe(recipe))
    assert document["classifier"] == expected["classifier"]
    assert {key: document["summary"][key] for key in expected["summary"]} == expected["summary"]
    assert document["summary"]["cases"] >= 8  # the tiny set's 10 digits, nearly all segmented
    capsys.readouterr()

    check = ["train", "--recipe", str(recipe), "--cache", str(cache), "-o", str(tmp_path / "c"), "--check"]
    assert main([*check, str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert out.count(weights_digest(tmp_path / "a")) == 2 and "identical" in out

    recipe.write_text(TINY.replace("SEED", "4"))
    assert main([*check, str(tmp_path / "a")]) == 1
    out = capsys.readouterr().out
    # One digit of each kind: nothing held out, so the seed changes the initial weights and the order alone.
    assert "DIFFERENT" in out and "the same data" in out
    assert weights_digest(tmp_path / "c") != weights_digest(tmp_path / "a")


def test_the_shipped_report_names_the_rebuild_command_and_the_shipped_weights_hash():
    report = (default_model_dir() / "REPORT.md").read_text()
    assert "digitact train --recipe recipes/default_model.yaml --check" in report
    assert f"- these weights: `{weights_digest(default_model_dir())}`" in report
