"""Segmentation on synthetic streams, the recognizer's events, model files, and a tiny train → recognize run."""

import json
from typing import ClassVar

import numpy as np
import pytest
import torch

from digitact.cli import main
from digitact.learning.datasets import DatasetSpec, generate_dataset
from digitact.learning.training import TrainingConfig, fit_model, random_crop, split_cases
from digitact.service.recognition.augmentation import rotate_physical
from digitact.service.recognition.baseline import SlidingBaseline
from digitact.service.recognition.classifiers import ClassifierConfig, build_network, select_channels
from digitact.service.recognition.model import (
    WRENCH_NAMES,
    DigitModel,
    ModelFileError,
    Prediction,
)
from digitact.service.recognition.online import CHANNEL_NAMES, Touch
from digitact.service.recognition.recognizer import DigitEvent, DigitRecognizer, NumberEvent, TouchEvent
from digitact.service.recognition.resampling import resample_segment
from digitact.service.recognition.segmentation import Segment, Segmenter, SegmenterConfig


def synthetic_stream(touches, *, rate=500.0, seconds=10.0, noise=0.02, seed=0):
    """Corrected Fz with presses of −2 N on the given [start, end] windows, plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate)
    fz = rng.normal(0.0, noise, t.size)
    for start, end in touches:
        fz[(t >= start) & (t <= end)] -= 2.0
    return t, fz


@pytest.mark.parametrize("rate", [100.0, 500.0, 1000.0])
def test_segments_match_known_boundaries(rate):
    truth = [(1.0, 3.0), (4.0, 6.5), (7.0, 7.05)]
    t, fz = synthetic_stream(truth, rate=rate)
    segmenter = Segmenter()
    found = [s for k in range(t.size) if (s := segmenter.step(t[k], fz[k], 0.0)) is not None]
    assert len(found) == 3
    for segment, (start, end) in zip(found, truth, strict=True):
        # Within the detection window (10 ms, and at least 4 samples) plus one sample.
        config = SegmenterConfig()
        tolerance = max(config.smoothing_window_s, config.smoothing_min_samples / rate) + 1.0 / rate + 1e-9
        assert abs(segment.t_start - start) <= tolerance and abs(segment.t_end - end) <= tolerance
    assert found[2].duration < SegmenterConfig().min_duration_s  # the 50 ms blip is no digit


def test_short_gaps_merge_and_long_touches_are_cut():
    # A 15 ms lift is bridged; a 60 ms one (shorter than a double tap's pause) ends the touch.
    t, fz = synthetic_stream([(1.0, 2.0), (2.015, 3.0), (3.06, 4.0)])
    segmenter = Segmenter()
    found = [s for k in range(t.size) if (s := segmenter.step(t[k], fz[k], 0.0)) is not None]
    assert len(found) == 2
    assert found[0].t_end == pytest.approx(3.0, abs=0.01) and found[1].t_start == pytest.approx(3.06, abs=0.01)
    t, fz = synthetic_stream([(1.0, 9.5)], seconds=10.0)
    segmenter = Segmenter(SegmenterConfig(max_duration_s=3.0))
    found = [s for k in range(t.size) if (s := segmenter.step(t[k], fz[k], 0.0)) is not None]
    assert found[0].cut and found[0].duration == pytest.approx(3.0, abs=0.01)


def test_threshold_follows_the_idle_noise():
    quiet, noisy = Segmenter(), Segmenter()
    for segmenter, noise in ((quiet, 0.01), (noisy, 0.5)):
        t, fz = synthetic_stream([], noise=noise)
        for k in range(t.size):
            segmenter.step(t[k], fz[k], 0.0)
    assert quiet.thresholds()[0] == pytest.approx(SegmenterConfig().fz_floor_n)
    assert noisy.thresholds()[0] > 2 * quiet.thresholds()[0]


def test_baseline_is_frozen_during_contact_and_follows_slow_change():
    baseline = SlidingBaseline(1)
    t = np.arange(0.0, 3.0, 0.002)
    for tk in t:
        baseline.step(tk, np.array([0.5 + 0.1 * tk]), frozen=False)
    level = baseline.value.copy()
    assert level[0] == pytest.approx(0.5 + 0.1 * (3.0 - 0.1 - 0.25), abs=0.01)  # the window's middle
    for tk in t + 3.0:
        corrected = baseline.step(tk, np.array([5.0]), frozen=True)
    np.testing.assert_allclose(baseline.value, level)
    assert corrected[0] == pytest.approx(5.0 - level[0])


class FixedModel:
    """A stand-in digit model: always the given digit with the given confidence."""

    def __init__(self, digit=3, confidence=0.9):
        self.digit, self.confidence = digit, confidence

    def classify(self, X, channels):
        p = np.full((1, 10), (1 - self.confidence) / 9)
        p[0, self.digit] = self.confidence
        unsure = np.array([self.confidence < 0.6])
        return Prediction(
            np.array([self.digit]),
            np.array([self.confidence]),
            p,
            no_digit=np.array([np.nan]),
            novelty=np.array([np.nan]),
            unsure=unsure,
            not_a_digit=np.zeros(1, bool),
        )


def touch(start, end, link=8, digit=True):
    t = np.linspace(start, end, 50)
    return Touch(Segment(0, 49, start, end), t, np.zeros((50, 13)), link, digit)


def events_for(touches, model=None, until=20.0):
    recognizer = DigitRecognizer.__new__(DigitRecognizer)  # only the event logic, no pipeline
    from digitact.service.recognition.recognizer import RecognizerConfig

    recognizer.config = RecognizerConfig()
    recognizer.digit_model = model or FixedModel()
    recognizer._number, recognizer._pending_tap, recognizer._ahead = [], None, None
    events = []
    for item in touches:
        events += recognizer._expire(item.segment.t_start)  # up to touch-down; then the touch is on
        events += recognizer._on_touch(item)
    events += recognizer._expire(until)
    return events


def test_digits_with_short_pauses_become_a_number():
    events = events_for([touch(1.0, 3.0), touch(3.5, 5.5), touch(9.0, 11.0)])
    digits = [e for e in events if isinstance(e, DigitEvent)]
    numbers = [e for e in events if isinstance(e, NumberEvent)]
    assert len(digits) == 3
    assert [n.value for n in numbers] == ["33"]  # the third digit stands alone


def test_arm_taps_double_taps_and_pushes_are_touch_events_not_digits():
    events = events_for(
        [
            touch(1.0, 1.08, link=4, digit=False),
            touch(1.3, 1.38, link=4, digit=False),
            touch(5.0, 5.08, link=2, digit=False),
            touch(8.0, 9.5, link=6, digit=False),
        ]
    )
    assert [(e.kind, e.link) for e in events] == [("arm_double_tap", 4), ("arm_tap", 2), ("arm_push", 6)]
    assert all(isinstance(e, TouchEvent) for e in events)


def test_low_confidence_digits_are_rejected_and_not_part_of_numbers():
    events = events_for([touch(1.0, 3.0), touch(3.4, 5.0)], model=FixedModel(confidence=0.3))
    assert all(e.rejected and e.reject_reason == "unsure" for e in events if isinstance(e, DigitEvent))
    assert not any(isinstance(e, NumberEvent) for e in events)


def test_resampling_averages_each_bin_of_the_segment():
    t = np.linspace(0.0, 2.0, 1001)
    centres = (np.arange(100) + 0.5) / 100 * 2.0
    ramp = resample_segment(t, np.stack([3 * t + 1, np.ones_like(t)], axis=1))
    np.testing.assert_allclose(ramp, np.stack([3 * centres + 1, np.ones(100)], axis=1), atol=1e-12)
    # White noise: each of the 100 outputs is the mean of ~10 samples, not one of them.
    noise = np.random.default_rng(0).normal(size=(1001, 1))
    assert 0.25 < resample_segment(t, noise).std() < 0.4
    # A series and its time reversal resample to each other's reversal (reversal augmentation holds).
    wave = np.sin(5 * t)[:, None] + noise
    np.testing.assert_allclose(resample_segment(t, wave)[::-1], resample_segment(2.0 - t[::-1], wave[::-1]), atol=1e-12)
    # Jittered timing: the means are integrals over time, so a ramp is still exact.
    jittered = np.r_[0.0, np.sort(np.random.default_rng(1).uniform(0.0, 2.0, 798)), 2.0]
    np.testing.assert_allclose(resample_segment(jittered, (3 * jittered + 1)[:, None])[:, 0], 3 * centres + 1)
    # Fewer samples than bins (a short touch at a low rate): the interpolated curve, sampled at the centres.
    few = np.linspace(0.0, 0.3, 31)
    np.testing.assert_allclose(
        resample_segment(few, np.sin(10 * few)[:, None])[:, 0], np.sin(10 * centres * 0.15), atol=2e-3
    )
    for bad_t, bad_x in ((t[::-1], wave), (t[:1], wave[:1]), (t, wave[:-1]), (np.zeros(5), np.zeros((5, 1)))):
        with pytest.raises(ValueError, match="t"):
            resample_segment(bad_t, bad_x)


def test_split_is_stratified():
    y = np.repeat(np.arange(10), 10)
    train, test = split_cases(y, 0.3, seed=1)
    assert len(test) == 30 and sorted(np.bincount(y[test])) == [3] * 10
    assert not set(train) & set(test)


def pressed_series(n: int, seed: int = 0) -> np.ndarray:
    """Random 13-channel series with a firm press everywhere (so every sample has a touch point)."""
    X = np.random.default_rng(seed).normal(size=(n, 100, 13)).astype(np.float32)
    X[..., 9] = -2.0 + 0.1 * X[..., 9]
    return X


def test_rotation_averaging_makes_the_model_blind_to_its_own_rotation_steps(tmp_path):
    config = ClassifierConfig(hidden=8)
    model = DigitModel(config, build_network(config), np.zeros(6), np.ones(6))
    X = pressed_series(4)
    turned = X.copy()
    turned[..., 7:13] = rotate_physical(X[..., 7:13], 60.0)
    # As drawn, a random network tells the two apart; averaged over 6 rotations 60° apart it cannot.
    assert not np.allclose(model.predict_proba(turned), model.predict_proba(X), atol=1e-3)
    model.inference_rotations = 6
    np.testing.assert_allclose(model.predict_proba(turned), model.predict_proba(X), atol=1e-4)
    model.save(tmp_path / "m")
    assert DigitModel.load(tmp_path / "m").inference_rotations == 6
    for bad in (0, 2.5, True, 1000):
        with pytest.raises(ValueError, match="inference_rotations must be an integer"):
            model.inference_rotations = bad
    document = json.loads((tmp_path / "m" / "model.json").read_text())
    document["inference_rotations"] = -3
    (tmp_path / "m" / "model.json").write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match=r"model\.json.*inference_rotations"):
        DigitModel.load(tmp_path / "m")
    # Rotating a digit changes its wrench but not, knowably, its joint torques.
    joint = ClassifierConfig(hidden=8, channels="wrench+tau")
    with pytest.raises(ValueError, match="'wrench' or 'touch' model"):
        DigitModel(joint, build_network(joint), np.zeros(13), np.ones(13), inference_rotations=4)
    with pytest.raises(ValueError, match="'wrench' or 'touch' model"):
        fit_model(X, np.arange(4) % 2, classifier=joint, training=TrainingConfig(epochs=1, inference_rotations=4))


def wrench_drawing(path: np.ndarray, press: np.ndarray) -> np.ndarray:
    """(1, T, 6) wrench of a finger pressing ``press`` (T,) [N] along ``path`` (T, 2) [m], no friction."""
    W = np.zeros((1, len(press), 6))
    W[0, :, 2] = -press
    W[0, :, 3] = path[:, 1] * -press  # Mx = y·Fz
    W[0, :, 4] = -path[:, 0] * -press  # My = −x·Fz
    return W


def test_touch_path_channels_ignore_place_and_size_and_turn_with_the_digit():
    t = np.linspace(0.0, 1.0, 100)
    path = 0.02 * np.stack([np.cos(3 * t), np.sin(5 * t) + t], axis=1)
    press = 2.0 + np.sin(7 * t)
    channels = select_channels(wrench_drawing(path, press), "wrench+touch", WRENCH_NAMES)
    assert channels.shape == (1, 100, 8)
    shape = channels[0, :, 6:]
    # Written twice as large, elsewhere on the pad: the same path channels.
    elsewhere = select_channels(wrench_drawing(2.0 * path + [0.01, -0.02], press), "wrench+touch", WRENCH_NAMES)
    np.testing.assert_allclose(elsewhere[0, :, 6:], shape, atol=1e-9)
    # Rotated by our augmentation: the path channels rotate by the same angle.
    turned = select_channels(rotate_physical(wrench_drawing(path, press), 90.0), "wrench+touch", WRENCH_NAMES)
    np.testing.assert_allclose(turned[0, :, 6:], shape @ np.array([[0.0, 1.0], [-1.0, 0.0]]), atol=1e-9)
    # Where the finger barely presses, M/Fz is noise: no path there.
    press[:5] = 0.05
    light = select_channels(wrench_drawing(path, press), "wrench+touch", WRENCH_NAMES)
    assert np.all(light[0, :5, 6:] == 0.0) and np.abs(light[0, 5:, 6:]).max() > 0.5


def test_a_wrench_and_touch_model_averages_over_rotations_and_round_trips(tmp_path):
    config = ClassifierConfig(hidden=8, channels="wrench+touch")
    model = DigitModel(config, build_network(config), np.zeros(8), np.ones(8), inference_rotations=6)
    X = pressed_series(4)
    turned = X.copy()
    turned[..., 7:13] = rotate_physical(X[..., 7:13], 60.0)
    np.testing.assert_allclose(model.predict_proba(turned), model.predict_proba(X), atol=1e-4)
    model.save(tmp_path / "m")
    loaded = DigitModel.load(tmp_path / "m")
    assert loaded.config.channels == "wrench+touch"
    np.testing.assert_allclose(loaded.predict_proba(X), model.predict_proba(X), atol=1e-6)


def test_model_files_round_trip_and_bad_files_say_what_is_wrong(tmp_path):
    config = ClassifierConfig(hidden=8)
    model = DigitModel(config, build_network(config), np.zeros(6), np.ones(6))
    model.save(tmp_path / "m")
    loaded = DigitModel.load(tmp_path / "m")
    X = np.random.default_rng(0).normal(size=(3, 100, 13)).astype(np.float32)
    np.testing.assert_allclose(loaded.predict_proba(X), model.predict_proba(X), atol=1e-6)
    with pytest.raises(ModelFileError, match="missing"):
        DigitModel.load(tmp_path / "nothing")
    (tmp_path / "m" / "weights.pt").write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="not a readable weights file"):
        DigitModel.load(tmp_path / "m")
    model.save(tmp_path / "m")
    document = json.loads((tmp_path / "m" / "model.json").read_text())
    document["classifier"]["channels"] = "wrench+tau"  # weights for 6 channels, description says 13
    (tmp_path / "m" / "model.json").write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match="normalization for 6 channels"):
        DigitModel.load(tmp_path / "m")
    # A pickle with code in it is refused (weights_only loading).
    torch.save(
        {"input_mean": torch.zeros(6), "input_std": torch.ones(6), "evil": FixedModel()}, tmp_path / "m" / "weights.pt"
    )
    document["classifier"]["channels"] = "wrench"
    (tmp_path / "m" / "model.json").write_text(json.dumps(document))
    with pytest.raises(ModelFileError, match="not a readable weights file"):
        DigitModel.load(tmp_path / "m")


def test_tiny_train_then_recognize_beats_chance(tmp_path, capsys):
    spec = DatasetSpec(users=2, per_digit=4, physics="fast", seed=21)
    generate_dataset(spec, tmp_path / "data")
    assert (
        main(["train", str(tmp_path / "data"), "-o", str(tmp_path / "model"), "--epochs", "80", "--hidden", "16"]) == 0
    )
    summary = json.loads((tmp_path / "model" / "model.json").read_text())["summary"]
    assert summary["offline_test_accuracy"] > 0.4  # chance is 0.1
    assert summary["resampling"] == "bin-mean" and "warning" not in capsys.readouterr().out
    log = sorted((tmp_path / "data" / "sessions").glob("*.npz"))[0]
    assert main(["recognize", str(log), "--model", str(tmp_path / "model"), "-o", str(tmp_path / "e.json")]) == 0
    events = json.loads((tmp_path / "e.json").read_text())
    labels = np.load(log)["label_digit"]
    found = [d["digit"] for d in events["digits"]]
    assert len(found) == len(labels)
    assert np.mean(np.array(found) == labels) > 0.4
    assert all(set(d) >= {"t_start", "t_end", "digit", "confidence", "probabilities"} for d in events["digits"])


def test_train_and_recognize_refuse_bad_input(tmp_path, capsys):
    assert main(["train", str(tmp_path / "none"), "-o", str(tmp_path / "m")]) == 2
    assert "nor a folder holding a dataset.npz" in capsys.readouterr().err
    np.savez(tmp_path / "bad.npz", X=np.zeros((3, 100, 13)), digit=np.zeros(2, int), channels=np.array(["a"] * 13))
    assert main(["train", str(tmp_path / "bad.npz"), "-o", str(tmp_path / "m")]) == 2
    assert "key 'X' has shape" in capsys.readouterr().err
    assert main(["train", str(tmp_path / "bad.npz"), "-o", str(tmp_path / "m"), "--reversed"]) == 2
    # A dataset that does not say how it was resampled trains, with a warning that the service may differ.
    X = np.random.default_rng(0).normal(size=(20, 100, 13)).astype(np.float32)
    np.savez(tmp_path / "old.npz", X=X, digit=np.arange(20) % 10, channels=np.array(CHANNEL_NAMES))
    assert main(["train", str(tmp_path / "old.npz"), "-o", str(tmp_path / "m"), "--epochs", "1", "--hidden", "4"]) == 0
    assert "was resampled by 'unknown', the service resamples by 'bin-mean'" in capsys.readouterr().out
    small = ["train", str(tmp_path / "old.npz"), "-o", str(tmp_path / "m"), "--epochs", "1", "--hidden", "4"]
    assert main([*small, "--test-fraction", "1.5"]) == 2
    assert "test_fraction within [0, 1)" in capsys.readouterr().err
    assert main([*small, "--test-fraction", "0", "--lr-schedule", "cosine"]) == 0
    assert "no cases held out (test_fraction 0" in capsys.readouterr().out
    np.savez(tmp_path / "log.npz", t=np.arange(3.0), q=np.zeros((3, 7)), tau_measured=np.zeros((3, 7)))
    capsys.readouterr()
    assert (
        main(
            [
                "recognize",
                str(tmp_path / "log.npz"),
                "--model",
                str(tmp_path / "nomodel"),
                "-o",
                str(tmp_path / "e.json"),
            ]
        )
        == 2
    )
    assert "--model:" in capsys.readouterr().err


def test_training_is_deterministic_for_a_seed():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 100, 13)).astype(np.float32)
    y = np.repeat(np.arange(10), 4)
    config = ClassifierConfig(hidden=4)
    a = fit_model(X, y, classifier=config, training=TrainingConfig(epochs=3, seed=7))
    b = fit_model(X, y, classifier=config, training=TrainingConfig(epochs=3, seed=7))
    np.testing.assert_array_equal(a.predict_proba(X), b.predict_proba(X))


class _RecordingAdam(torch.optim.Adam):
    """Adam that notes the learning rate of every step it takes."""

    rates: ClassVar[list[float]] = []

    def step(self, closure=None):
        _RecordingAdam.rates.append(self.param_groups[0]["lr"])
        return super().step(closure)


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_learning_rate_schedule_is_what_the_config_says(monkeypatch, schedule):
    monkeypatch.setattr(torch.optim, "Adam", _RecordingAdam)
    _RecordingAdam.rates = []
    X = np.random.default_rng(1).normal(size=(20, 100, 13)).astype(np.float32)
    y = np.repeat(np.arange(10), 2)
    training = TrainingConfig(epochs=4, batch_size=14, test_fraction=0.0, lr_schedule=schedule)
    model = fit_model(X, y, classifier=ClassifierConfig(hidden=4), training=training)
    # 20 cases, all trained on (no offline split), batches of 14: two steps per epoch.
    assert model.summary["test_cases"] == 0 and model.summary["train_cases"] == 20
    per_epoch = np.array(_RecordingAdam.rates).reshape(4, 2)
    assert np.all(per_epoch[:, 0] == per_epoch[:, 1])
    expected = [0.002] * 4 if schedule == "constant" else [0.001 * (1 + np.cos(np.pi * e / 4)) for e in range(4)]
    np.testing.assert_allclose(per_epoch[:, 0], expected, rtol=1e-9)
    assert model.summary["training"]["lr_schedule"] == schedule


def test_unknown_learning_rate_schedule_is_refused():
    with pytest.raises(ValueError, match="lr_schedule must be one of"):
        TrainingConfig(lr_schedule="step")


def test_random_crop_trims_ends_and_stretches_back():
    ramp = np.tile(np.linspace(0.0, 1.0, 100)[None, :, None], (400, 1, 3)).astype(np.float32)
    cropped = random_crop(ramp, 0.2, np.random.default_rng(3))
    assert cropped.shape == ramp.shape and cropped.dtype == ramp.dtype
    starts, ends = cropped[:, 0, 0], cropped[:, -1, 0]
    assert (starts >= 0).all() and (starts <= 0.2 + 1e-6).all() and (ends >= 0.8 - 1e-6).all()
    assert 0.3 < np.mean(starts > 0) < 0.7 and 0.3 < np.mean(ends < 1) < 0.7  # half of them, apart
    np.testing.assert_allclose(np.diff(cropped, axis=1).std(axis=1), 0.0, atol=1e-5)  # still a straight ramp
    with pytest.raises(ValueError, match="crop_fraction"):
        TrainingConfig(crop_fraction=0.6)
