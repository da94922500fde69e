"""`tools/make_default_model.py --compare A+B` reads several training runs as one: their digit
probabilities averaged, each at its own rotations."""

from pathlib import Path

import numpy as np
import pytest
import torch
from tool_scripts import load_tool

from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.model import WRENCH_NAMES, DigitModel


@pytest.fixture(scope="module")
def tool():
    return load_tool("make_default_model")


def saved_model(folder, seed: int) -> DigitModel:
    """A small untrained wrench model with seeded weights, written to ``folder``."""
    torch.manual_seed(seed)
    config = ClassifierConfig(architecture="bilstm", channels="wrench", hidden=4, no_digit_class=True)
    model = DigitModel(config, build_network(config), np.zeros(6), np.ones(6), inference_rotations=2)
    model.save(folder)
    return model


def test_joined_folders_read_as_the_mean_of_their_models(tool, tmp_path):
    a, b = saved_model(tmp_path / "a", 0), saved_model(tmp_path / "b", 1)
    X = np.random.default_rng(0).normal(size=(5, 100, 6)).astype(np.float32)
    pa, pb = a.predict_proba(X, WRENCH_NAMES), b.predict_proba(X, WRENCH_NAMES)
    assert not np.allclose(pa, pb)  # two different networks, or the test proves nothing

    joined = tool.load_compared(Path(f"{tmp_path / 'a'}+{tmp_path / 'b'}"))  # as argparse gives it
    digits, confidence, _, p = joined.predict(X, WRENCH_NAMES)
    np.testing.assert_allclose(p, (pa + pb) / 2, rtol=1e-6)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-5)
    assert (digits == p.argmax(axis=1)).all() and np.allclose(confidence, p.max(axis=1))


def test_the_rotation_override_reaches_every_member(tool, tmp_path):
    saved_model(tmp_path / "a", 0), saved_model(tmp_path / "b", 1)
    joined = tool.load_compared(f"{tmp_path / 'a'}+{tmp_path / 'b'}")
    joined.inference_rotations = 4
    assert [member.inference_rotations for member in joined.models] == [4, 4]


def test_a_single_folder_is_the_model_itself(tool, tmp_path):
    saved_model(tmp_path / "a", 0)
    assert isinstance(tool.load_compared(tmp_path / "a"), DigitModel)


def test_a_folder_whose_name_holds_a_plus_is_read_as_itself(tool, tmp_path):
    saved_model(tmp_path / "a+b", 0)
    assert isinstance(tool.load_compared(tmp_path / "a+b"), DigitModel)
