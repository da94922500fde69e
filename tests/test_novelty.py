"""The novelty scorer: touches that are no digit are rejected as such, real digits are not."""

import numpy as np
import pytest
import torch

from digitact.clients.simulation.sessions import fast_session_log
from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.default_model import default_model_dir, load_default_model
from digitact.service.recognition.model import NOT_A_DIGIT, DigitModel, ModelFileError
from digitact.service.recognition.novelty import NOVELTY_FILE, NoveltyScorer, roughness
from digitact.service.recognition.recognizer import DigitEvent, DigitRecognizer


def clustered_features(rng, n_per_class=60, d=16, classes=4):
    """(classes·n, d) features in tight clusters about random directions."""
    centres = rng.normal(size=(classes, d)) * 5.0
    return np.concatenate([c + rng.normal(size=(n_per_class, d)) for c in centres]), centres


def smooth_wrench(n, rng, T=100):
    """(n, T, 6) slow strokes with a little sensor noise."""
    s = np.linspace(0.0, 2.0 * np.pi, T)
    phase = rng.uniform(0, 2 * np.pi, (n, 1, 6))
    return np.sin(s[None, :, None] + phase) + 0.01 * rng.normal(size=(n, T, 6))


def test_a_far_point_scores_higher_than_the_class_centres():
    rng = np.random.default_rng(0)
    features, centres = clustered_features(rng)
    scorer = NoveltyScorer.fit(features, bank_size=200, k=5)
    assert scorer.bank.shape == (200, 16)
    np.testing.assert_allclose(np.linalg.norm(scorer.bank, axis=1), 1.0, atol=1e-5)
    near = scorer.feature_distance(centres[None])  # (K=1, classes, d)
    far = scorer.feature_distance(rng.normal(size=(1, 20, 16)))  # random directions
    assert far.min() > near.max()


def test_roughness_tells_strokes_from_noise_and_calibration_keeps_its_budget():
    rng = np.random.default_rng(1)
    smooth = roughness(smooth_wrench(50, rng))
    noisy = roughness(rng.normal(size=(50, 100, 6)))
    assert smooth.max() < 0.2 and noisy.min() > 0.8
    features, _ = clustered_features(rng)
    scorer = NoveltyScorer.fit(features, bank_size=120)
    digits = features[rng.permutation(len(features))][None]
    scorer.calibrate(digits, smooth_wrench(len(features), rng), rejected=0.05)
    score = scorer.score(digits, smooth_wrench(len(features), rng))
    assert 0.0 < (score > 1.0).mean() <= 0.07  # about the budget, on other smooth series of the same features
    assert (scorer.score(digits, rng.normal(size=(len(features), 100, 6))) > 1.0).all()


def test_scorer_round_trips_and_a_corrupt_file_is_named(tmp_path):
    rng = np.random.default_rng(2)
    features, _ = clustered_features(rng)
    scorer = NoveltyScorer.fit(features, bank_size=100, k=3)
    scorer.feature_threshold, scorer.roughness_threshold = 0.25, 0.9
    back = NoveltyScorer.load(scorer.save(tmp_path / NOVELTY_FILE))
    assert back.k == 3 and back.feature_threshold == 0.25 and back.roughness_threshold == 0.9
    probe, wrench = rng.normal(size=(2, 7, 16)), rng.normal(size=(7, 100, 6))
    np.testing.assert_array_equal(back.score(probe, wrench), scorer.score(probe, wrench))
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match=r"bad\.pt"):
        NoveltyScorer.load(tmp_path / "bad.pt")


def tiny_model() -> DigitModel:
    torch.manual_seed(0)
    config = ClassifierConfig(channels="wrench+touch", hidden=8)
    return DigitModel(config, build_network(config), np.zeros(8), np.ones(8), inference_rotations=3)


def test_a_folder_without_novelty_loads_and_predicts_as_before(tmp_path):
    model = tiny_model()
    X = np.random.default_rng(3).normal(size=(5, 100, 13)).astype(np.float32)
    X[..., 9] -= 2.0
    digits, confidence, _, p = model.predict(X)
    loaded = DigitModel.load(model.save(tmp_path / "old"))
    assert not (tmp_path / "old" / NOVELTY_FILE).exists() and loaded.novelty is None
    d2, _, r2, p2 = loaded.predict(X)
    np.testing.assert_array_equal(d2, digits)
    np.testing.assert_allclose(p2, p, rtol=1e-6)
    np.testing.assert_array_equal(r2, confidence < model.reject_threshold)
    assert np.isnan(loaded.classify(X).novelty).all()
    # With a scorer: the same digits and probabilities; the scorer saved, loaded and checked for width.
    features = model.pooled_features(X, rotations=False)[0]
    assert model.pooled_features(X).shape == (3, 5, 16)
    model.novelty = NoveltyScorer.fit(np.repeat(features, 2, axis=0), bank_size=10)
    loaded = DigitModel.load(model.save(tmp_path / "new"))
    assert loaded.novelty is not None and loaded.novelty.bank.shape == (10, 16)
    np.testing.assert_allclose(loaded.predict(X)[3], p, rtol=1e-6)
    NoveltyScorer(bank=np.ones((10, 5), np.float32)).save(tmp_path / "new" / NOVELTY_FILE)
    with pytest.raises(ModelFileError, match="features of 5 values"):
        DigitModel.load(tmp_path / "new")


@pytest.fixture(scope="module")
def shipped() -> DigitModel:
    torch.set_num_threads(1)
    if not (default_model_dir() / NOVELTY_FILE).is_file():
        pytest.fail("the shipped model has no novelty.pt (python tools/make_default_model.py --fit-novelty)")
    return load_default_model()


def test_the_shipped_model_rejects_a_constant_segment_and_a_random_series(shipped):
    constant = np.zeros((2, 100, 13), np.float32)
    constant[:, :, 9] = -2.0  # a steady 2 N press
    constant[1, :, 10] = 0.02  # at a point off the pad's centre
    random = np.random.default_rng(4).normal(size=(2, 100, 13)).astype(np.float32)
    prediction = shipped.classify(np.concatenate([constant, random]))
    assert prediction.rejected.all()
    assert [prediction.reject_reason(k) for k in range(4)] == [NOT_A_DIGIT] * 4


def test_real_digits_of_a_quick_session_are_not_rejected_as_no_digit(shipped, model, q_home):
    log, labels = fast_session_log(q_home, [2, 5, 8, 0], seed=23)
    recognizer = DigitRecognizer(model, shipped)
    events = [event for batch in log.batches() for event in recognizer.feed(batch)[1]]
    digits = [e for e in events if isinstance(e, DigitEvent)]
    assert [e.digit for e in digits] == list(labels["label_digit"])
    assert not any(e.reject_reason == NOT_A_DIGIT for e in digits), [e.as_dict() for e in digits]
    assert all(e.as_dict()["reject_reason"] in (None, "unsure") for e in digits)


def test_roughness_alone_takes_the_whole_budget_and_needs_no_features():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 100)
    smooth = np.stack([np.sin(2 * np.pi * (t + phase))[:, None] * np.ones(6) for phase in rng.uniform(0, 1, 200)])
    wrench = smooth + rng.normal(0.0, 0.02, smooth.shape)
    scorer = NoveltyScorer(bank=np.eye(4, dtype=np.float32), k=2)
    scorer.calibrate(None, wrench, rejected=0.05)
    assert not scorer.uses_features and np.isinf(scorer.feature_threshold)
    assert 0.03 <= (scorer.score(None, wrench) > 1.0).mean() <= 0.07
    # A constant series (no channel moves) is no stroke, whatever the threshold.
    assert roughness(np.full((1, 100, 6), 2.5))[0] == 1.0
    assert scorer.score(None, np.full((1, 100, 6), 2.5))[0] > 1.0


def test_the_shipped_scorer_checks_roughness_only(shipped):
    assert shipped.novelty is not None and not shipped.novelty.uses_features
