"""A digit model with a "no digit" class: its cases, its training and how it rejects."""

import json

import numpy as np
import pytest
import torch

from digitact.learning.evaluation.non_digits import non_digits
from digitact.learning.no_digit_cases import NO_DIGIT_MIX, no_digit_cases
from digitact.learning.training import TrainingConfig, fit_model
from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.model import NOT_A_DIGIT, DigitModel
from digitact.service.recognition.online import CHANNEL_NAMES

TAU1 = CHANNEL_NAMES.index("tau1")


def labelled_digits(n_per_class=6, T=100, seed=0):
    """(X (n, T, 13), y): smooth strokes with a press, each case's tau1 held at its class number, so a
    case made of two digits' pieces shows two classes there."""
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(10), n_per_class)
    s = np.linspace(0.0, 2.0 * np.pi, T)
    X = np.sin(s[None, :, None] + rng.uniform(0, 2 * np.pi, (len(y), 1, 13))).astype(np.float32)
    X[..., CHANNEL_NAMES.index("Fz")] -= 3.0  # a press
    X[..., TAU1] = y[:, None]
    return X, y


def classes_in_tau1(case):
    return set(np.unique(case[:, TAU1]).tolist())


def test_no_digit_cases_are_deterministic_and_pieces_join_two_classes():
    X, y = labelled_digits()
    a = no_digit_cases(X, y, 200, np.random.default_rng(3))
    b = no_digit_cases(X, y, 200, np.random.default_rng(3))
    assert a.shape == (200, 100, 13) and np.array_equal(a, b)
    # Only two digits' pieces hold exactly two whole class numbers in tau1 (parts and taps keep one,
    # noise and offsets none).
    two = [case for case in a if len(classes_in_tau1(case)) == 2 and classes_in_tau1(case) <= set(range(10))]
    assert len(two) == int(200 * NO_DIGIT_MIX["two digits' pieces"])
    one_class = [case for case in a if len(classes_in_tau1(case)) == 1]
    assert len(one_class) >= int(200 * NO_DIGIT_MIX["part of a digit"])


def test_the_report_never_joins_two_halves_of_one_digit_when_it_knows_the_labels():
    X, y = labelled_digits()
    halves = non_digits(X, np.random.default_rng(0), labels=y)["two half digits"]
    assert all(len(classes_in_tau1(case)) == 2 for case in halves)
    unlabelled = non_digits(X, np.random.default_rng(0))["two half digits"]
    assert any(len(classes_in_tau1(case)) == 1 for case in unlabelled)  # what the labels prevent


def test_training_adds_the_cases_and_refuses_a_class_without_them():
    X, y = labelled_digits(n_per_class=4)
    config = ClassifierConfig(hidden=4, no_digit_class=True)
    training = TrainingConfig(epochs=1, no_digit_share=0.5, no_digit_threshold=0.7)
    model = fit_model(X, y, classifier=config, training=training)
    assert model.summary["no_digit_train_cases"] == round(0.5 * model.summary["train_cases"])
    assert model.no_digit_threshold == 0.7
    assert model.predict_proba(X).shape == (len(X), 10)
    with pytest.raises(ValueError, match=r"no_digit_share.*no_digit_class"):
        fit_model(X, y, classifier=ClassifierConfig(hidden=4), training=training)
    with pytest.raises(ValueError, match=r"no_digit_share.*no_digit_class"):
        fit_model(X, y, classifier=config, training=TrainingConfig(epochs=1))


def model_leaning_to(output: int, *, threshold: float = 0.5) -> DigitModel:
    """A no-digit-class model whose head answers ``output`` (0–9 a digit, 10 "no digit") at ~0.9."""
    config = ClassifierConfig(hidden=4, no_digit_class=True)
    network = build_network(config)
    with torch.no_grad():
        network.head.weight.zero_()
        network.head.bias.fill_(0.0)
        network.head.bias[output] = np.log(0.9 * 10 / 0.1)  # softmax: 0.9 there, 0.01 elsewhere
    return DigitModel(config, network, np.zeros(6), np.ones(6), no_digit_threshold=threshold)


def test_a_touch_the_network_calls_no_digit_is_rejected_as_such():
    X = np.random.default_rng(0).normal(size=(3, 100, 13)).astype(np.float32)
    p = model_leaning_to(10).classify(X, CHANNEL_NAMES)
    np.testing.assert_allclose(p.no_digit, 0.9, atol=1e-4)
    np.testing.assert_allclose(p.probabilities.sum(axis=1), 1.0, atol=1e-5)  # given a digit
    assert p.not_a_digit.all() and p.reject_reason(0) == NOT_A_DIGIT
    # Above the threshold only: at 0.95 the same touches pass the class (the softmax may still be unsure).
    assert not model_leaning_to(10, threshold=0.95).classify(X, CHANNEL_NAMES).not_a_digit.any()
    digit = model_leaning_to(3).classify(X, CHANNEL_NAMES)
    assert (digit.digits == 3).all() and not digit.rejected.any()
    np.testing.assert_allclose(digit.confidence, 0.9 / 0.99, atol=1e-4)


def test_the_class_and_its_threshold_survive_a_save_and_older_folders_load(tmp_path):
    model = model_leaning_to(10, threshold=0.8)
    back = DigitModel.load(model.save(tmp_path / "m"))
    assert back.config.no_digit_class and back.no_digit_threshold == 0.8
    X = np.zeros((1, 100, 13), np.float32)
    np.testing.assert_allclose(back.classify(X, CHANNEL_NAMES).no_digit, model.classify(X, CHANNEL_NAMES).no_digit)
    old = DigitModel(ClassifierConfig(hidden=4), build_network(ClassifierConfig(hidden=4)), np.zeros(6), np.ones(6))
    folder = old.save(tmp_path / "old")
    document = json.loads((folder / "model.json").read_text())
    del document["no_digit_threshold"], document["classifier"]["no_digit_class"]
    (folder / "model.json").write_text(json.dumps(document))
    loaded = DigitModel.load(folder)
    assert not loaded.config.no_digit_class and np.isnan(loaded.classify(X, CHANNEL_NAMES).no_digit).all()
