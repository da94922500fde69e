"""The paper's experiments (Tables 1 and 2) on simulated writers, and the report that shows them.

Experiment set 1: a network trained on one writer and one trained on three (same number of digits),
tested offline (70/30 split) and "online" on fresh digits by a writer in training and one not, in the
home pose and in random poses. Experiment set 2: the multi-writer set augmented with reversed copies,
or with copies rotated by ±90° — with the paper's formulas and with ours — tested on digits drawn
normally, reversed, rotated ±90°, and at other angles (45°, 135°, 180°). Beside them, the issue's
non-recurrent baseline: a 1-D CNN trained exactly as the multi-user Bi-LSTM, tested on the writer not in training.
"""

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

from digitact.clients.simulation.digits import HELD_OUT_FAMILY
from digitact.clients.simulation.sensors import STREAM_KINDS
from digitact.clients.simulation.writers import Variant, parse_variant
from digitact.learning.datasets import DatasetSpec, cached_dataset
from digitact.learning.training import TrainingConfig, fit_model
from digitact.service.recognition.classifiers import ClassifierConfig
from digitact.service.recognition.model import DigitModel

__all__ = ["SCALES", "ExperimentScale", "run_experiments"]

WRITER_SEED = 77  # the writers of both training sets; test sets draw them again with fresh trials
ROTATION_TESTS = ("rot+90", "rot-90", "rot:45", "rot:135", "rot:180")
MATRIX_VARIANTS = ("standard", "reversed", "rot+90", "rot-90", "rot:45", "rot:135")
"""The variants of the stream-kind matrix (issue 15's targets)."""


@dataclass(frozen=True)
class ExperimentScale:
    """How big the experiments are."""

    per_digit_single: int
    """Training digits per class for the single-writer set (the paper: 150); the multi-writer set has a third
    of that from each of three writers."""
    per_digit_test: int
    """Test digits per class and condition (the paper: 10)."""
    random_poses: int
    epochs: int
    physics: str = "full"
    """The simulated contact of Tables 1 and 2's sets: ``full`` (hydroelastic finger on the pad) or ``fast``
    (quasi-static, ~20× quicker; the stream matrix always uses it)."""


SCALES = {
    "paper": ExperimentScale(per_digit_single=150, per_digit_test=10, random_poses=5, epochs=500),
    "small": ExperimentScale(per_digit_single=15, per_digit_test=3, random_poses=2, epochs=150),
    # Tests only: every table and figure produced in well under a minute (full physics took 4 min here).
    "tiny": ExperimentScale(per_digit_single=3, per_digit_test=1, random_poses=1, epochs=2, physics="fast"),
}


def _dataset(out: Path, name: str, spec: DatasetSpec, workers: int = 1) -> dict[str, np.ndarray]:
    folder = out / "data" / name
    arrays = cached_dataset(spec, folder, workers=workers)  # simulated again if the scale or seed changed
    arrays["folder"] = np.array(str(folder))
    return arrays


def _fit(data: dict, classifier: ClassifierConfig, training: TrainingConfig) -> DigitModel:
    return fit_model(
        data["X"], data["digit"], source_channels=tuple(data["channels"]), classifier=classifier, training=training
    )


def _correct(model: DigitModel, data: dict, variant: str | None = None) -> np.ndarray:
    """Whether each test digit (of ``variant``, or all) is read right."""
    mask = np.ones(len(data["digit"]), bool) if variant is None else data["variant"] == variant
    if not mask.any():
        return np.zeros(0, bool)
    return model.predict(data["X"][mask], tuple(data["channels"]))[0] == data["digit"][mask]


def _accuracy(model: DigitModel, data: dict, variant: str | None = None) -> tuple[float, int]:
    correct = _correct(model, data, variant)
    return (float(correct.mean()) if correct.size else float("nan")), int(correct.size)


def _seconds_per_digit(model: DigitModel, tests: list[dict]) -> float:
    """Median wall time to read one digit on its own, as the service does (after one warm-up call)."""
    model.predict(tests[0]["X"][:1], tuple(tests[0]["channels"]))
    times = []
    for data in tests:
        for case in data["X"]:
            started = time.perf_counter()
            model.predict(case[None], tuple(data["channels"]))
            times.append(time.perf_counter() - started)
    return float(np.median(times))


def _compare_architectures(models: dict[str, DigitModel], tests: dict) -> dict:
    """Accuracy per held-out condition, training and inference time of each model, and an exact McNemar
    test of the first two on the pooled held-out digits (the same digits for both: a paired test)."""
    held_out = {where: test for (where, trained), test in tests.items() if not trained}
    rows, pooled = {}, {}
    for name, model in models.items():
        correct = {where: _correct(model, test) for where, test in held_out.items()}
        pooled[name] = np.concatenate(list(correct.values()))
        rows[name] = {
            **{f"{where}/untrained": float(c.mean()) for where, c in correct.items()},
            "all/untrained": float(pooled[name].mean()),
            "parameters": sum(p.numel() for p in model.network.parameters()),
            "training_seconds": model.summary["training_seconds"],
            "seconds_per_digit": _seconds_per_digit(model, list(held_out.values())),
        }
    first, second = pooled.values()
    only_first, only_second = int((first & ~second).sum()), int((second & ~first).sum())
    discordant = only_first + only_second
    p_value = binomtest(only_first, discordant).pvalue if discordant else 1.0
    return {
        "rows": rows,
        "digits": len(first),
        "per_condition": {f"{where}/untrained": len(test["digit"]) for where, test in held_out.items()},
        "right": {name: int(correct.sum()) for name, correct in pooled.items()},
        "only_right": dict(zip(models, (only_first, only_second), strict=True)),
        "p_value": float(p_value),
    }


def run_experiments(out: Path, scale: ExperimentScale, *, seed: int = 0, workers: int = 1, progress=print) -> dict:
    """Simulates the data (sessions in ``workers`` processes), trains the networks and returns every figure
    of Tables 1 and 2 (+ extra angles)."""
    out = Path(out)
    # The writers: user1 alone, or user1..user3; user4 never trains.
    single = DatasetSpec(
        users=1, per_digit=scale.per_digit_single, seed=seed + 1, writer_seed=WRITER_SEED, physics=scale.physics
    )
    multi = DatasetSpec(
        users=3,
        per_digit=max(scale.per_digit_single // 3, 1),
        seed=seed + 2,
        writer_seed=WRITER_SEED,
        physics=scale.physics,
    )
    progress("simulating the training sets")
    train_single = _dataset(out, "train_single", single, workers)
    train_multi = _dataset(out, "train_multi", multi, workers)

    def test_set(name, *, trained: bool, poses: str, variants: list[Variant]):
        # Trained: user1 again (same writer seed), fresh trials. Untrained: a writer from another seed.
        spec = DatasetSpec(
            users=1,
            per_digit=scale.per_digit_test,
            seed=seed + 10 + len(name),
            writer_seed=WRITER_SEED if trained else WRITER_SEED + 1,
            first_user=1 if trained else 4,
            variants=variants,
            poses=poses,
            physics=scale.physics,
        )
        return _dataset(out, name, spec, workers)

    progress("simulating the test sets")
    random_poses = f"random:{scale.random_poses}"
    standard = [Variant()]
    tests = {
        ("home", True): test_set("test_home_trained", trained=True, poses="home", variants=standard),
        ("home", False): test_set("test_home_untrained", trained=False, poses="home", variants=standard),
        ("poses", True): test_set("test_poses_trained", trained=True, poses=random_poses, variants=standard),
        ("poses", False): test_set("test_poses_untrained", trained=False, poses=random_poses, variants=standard),
    }
    variants = [Variant(), Variant(reversed_=True)] + [parse_variant(v) for v in ROTATION_TESTS]
    variant_test = test_set("test_variants_trained", trained=True, poses="home", variants=variants)

    classifier = ClassifierConfig()  # the paper's: Bi-LSTM, 23 hidden, wrench
    training = TrainingConfig(epochs=scale.epochs, seed=seed)
    results: dict = {"table1": {}, "table2": {}, "scale": scale.__dict__}
    for name, data in (("Single-user", train_single), ("Multi-user", train_multi)):
        progress(f"training {name}")
        model = _fit(data, classifier, training)
        row = {"size": len(data["digit"]), "offline": model.summary["offline_test_accuracy"]}
        for (where, trained), test in tests.items():
            row[f"{where}/{'trained' if trained else 'untrained'}"] = _accuracy(model, test)[0]
        results["table1"][name] = row
        if name == "Multi-user":
            results["multi_model"] = model
    progress("training Multi-user, CNN")
    cnn = _fit(train_multi, replace(classifier, architecture="cnn"), training)
    results["architectures"] = _compare_architectures({"Bi-LSTM": results["multi_model"], "CNN": cnn}, tests)
    for formulas in ("paper", "physical"):
        for kind, augmented in (
            ("rev. aug.", TrainingConfig(epochs=scale.epochs, seed=seed, augment=formulas, reversed_copies=True)),
            (
                "rot. aug.",
                TrainingConfig(epochs=scale.epochs, seed=seed, augment=formulas, rotation_angles_deg=[90.0, -90.0]),
            ),
        ):
            name = f"Multi-user, {kind} ({'paper' if formulas == 'paper' else 'ours'})"
            progress(f"training {name}")
            model = _fit(train_multi, classifier, augmented)
            row = {
                "size": model.summary["augmented_train_cases"] + model.summary["test_cases"],
                "offline": model.summary["offline_test_accuracy"],
            }
            for variant in variants:
                row[variant.name] = _accuracy(model, variant_test, variant.name)[0]
            results["table2"][name] = row
    results["matrix"] = _stream_matrix(out, scale, train_multi, seed=seed, workers=workers, progress=progress)
    results["test_sets"] = tests
    results["variant_test"] = variant_test
    results["train_multi"] = train_multi
    return results


def _stream_matrix(out: Path, scale: ExperimentScale, train: dict, *, seed: int, workers: int, progress) -> dict:
    """Kinds of joint stream × variants, for a network trained with our physical augmentation (reversal
    and random rotation, as the default model) on the multi-user set: on writers not in training and
    on writers of the style family none of the training writers draws in (``HELD_OUT_FAMILY``). Fast
    physics (quasi-static) keeps it quick; the default model's report has the full-contact rows."""
    variants = [parse_variant(v) for v in MATRIX_VARIANTS]
    sets = {}
    progress("simulating the stream-kind test sets")
    for name, styles, writer_seed in (
        ("writers not in training", None, WRITER_SEED + 2),
        (f"unseen style ({HELD_OUT_FAMILY})", [HELD_OUT_FAMILY], WRITER_SEED + 3),
    ):
        spec = DatasetSpec(
            users=1,
            per_digit=scale.per_digit_test,
            seed=seed + 40 + len(sets),
            writer_seed=writer_seed,
            first_user=5 + len(sets),
            variants=variants,
            poses=f"random:{scale.random_poses}",
            physics="fast",
            styles=styles,
        )
        sets[name] = _dataset(out, f"test_streams_{len(sets)}", spec, workers)
    progress("training Multi-user, physical reversal and random rotation")
    training = TrainingConfig(
        epochs=scale.epochs, seed=seed, augment="physical", reversed_copies=True, random_rotation=True
    )
    model = _fit(train, ClassifierConfig(), training)
    table = {}
    for name, data in sets.items():
        right = model.predict(data["X"], tuple(data["channels"]))[0] == data["digit"]
        table[name] = {
            kind: {
                variant.name: _cell(right[(data["stream"] == kind) & (data["variant"] == variant.name)])
                for variant in variants
            }
            for kind in (*STREAM_KINDS, "all")
        }
        for variant in variants:
            table[name]["all"][variant.name] = _cell(right[data["variant"] == variant.name])
    return {"variants": [v.name for v in variants], "table": table}


def _cell(right: np.ndarray) -> tuple[float, int]:
    """(accuracy, digits) of a boolean array of right readings; NaN for none."""
    return (float(right.mean()) if right.size else float("nan")), int(right.size)
