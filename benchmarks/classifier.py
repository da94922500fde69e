"""Digit classification cost: inference per digit (batch 1 and 32, one thread; at batch 1 also the thread's
CPU time, which this VM's stalls do not stretch) for the shipped model and the
CNN baseline of the same input, and the shipped model's training time: the recipe of
``recipes/default_model.yaml`` timed for 10 epochs on data of the same size (an epoch's cost does not
depend on the values) and scaled to its epochs, beside the time recorded in model.json when it was
trained. ``--against MODEL_DIR`` also times another model (an earlier default, say) alone, in the same
run, for a ratio that this machine's wander does not blur. Prints a table, then one JSON object on the
last line.

    python benchmarks/classifier.py [--against out/replaced]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from digitact.learning.training import TrainingConfig, fit_model
from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.model import DigitModel


def per_digit_ms(model: DigitModel, batch: int, repeats: int = 200) -> float:
    """Median wall time per digit [ms] of ``predict`` on batches of ``batch`` series."""
    X = np.random.default_rng(0).normal(size=(batch, 100, 13)).astype(np.float32)
    model.predict(X)  # warm-up
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        model.predict(X)
        times.append((time.perf_counter() - started) / batch * 1e3)
    return float(np.median(times))


def cpu_ms_per_digit(model: DigitModel, repeats: int = 500) -> float:
    """Mean CPU time of the calling thread per digit [ms], one at a time (one torch thread runs on it):
    what this VM's stalls do not stretch. Over all repeats, since the thread clock is coarse per call."""
    X = np.random.default_rng(0).normal(size=(1, 100, 13)).astype(np.float32)
    model.predict(X)  # warm-up
    started = time.thread_time()
    for _ in range(repeats):
        model.predict(X)
    return (time.thread_time() - started) / repeats * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--against", type=Path, metavar="MODEL_DIR", help="another model to time alone")
    args = parser.parse_args()
    torch.set_num_threads(1)  # "on one core"
    shipped = load_default_model()
    config = shipped.config
    cnn_config = ClassifierConfig(
        architecture="cnn", channels=config.channels, hidden=32, per_case_scale=config.per_case_scale
    )
    cnn = DigitModel(cnn_config, build_network(cnn_config), np.zeros(config.n_inputs), np.ones(config.n_inputs))
    torch.set_num_threads(2)  # training uses both cores, as the recipe says (threads: 2)
    cases = int(shipped.summary.get("cases", 1500))
    training = TrainingConfig(**{**shipped.summary["training"], "epochs": 10})
    X = np.random.default_rng(1).normal(size=(cases, 100, 13)).astype(np.float32)
    X[..., 9] -= 2.0  # a press, so the physical rotation finds a touch path
    y = np.arange(cases) % 10
    started = time.perf_counter()
    fit_model(X, y, classifier=config, training=training)
    ten_epochs_s = time.perf_counter() - started
    torch.set_num_threads(1)
    as_drawn = load_default_model()
    as_drawn.inference_rotations = 1  # the same network without rotation averaging
    by_rotations = {}
    for rotations in (1, 2, 3, 4, 6):
        as_drawn.inference_rotations = rotations
        by_rotations[str(rotations)] = round(per_digit_ms(as_drawn, 1), 4)
    as_drawn.inference_rotations = 1
    figures = {
        "default_training_s_measured": ten_epochs_s / 10 * shipped.summary["training"]["epochs"],
        "default_batch1_ms": per_digit_ms(shipped, 1),
        "default_batch32_ms": per_digit_ms(shipped, 32),
        "default_batch1_cpu_ms": cpu_ms_per_digit(shipped),
        "inference_rotations": shipped.inference_rotations,
        "default_as_drawn_batch1_ms": per_digit_ms(as_drawn, 1),
        "batch1_ms_by_inference_rotations": by_rotations,
        "cnn_batch1_ms": per_digit_ms(cnn, 1),
        "cnn_batch32_ms": per_digit_ms(cnn, 32),
        "default_training_s_recorded": float(shipped.summary.get("training_seconds", float("nan"))),
        "default_epochs": int(shipped.summary.get("training", {}).get("epochs", 0)),
    }
    print(
        f"default model ({config.architecture}, hidden {config.hidden}, {config.channels}): "
        f"{figures['default_batch1_ms']:.3f} ms/digit alone (CPU {figures['default_batch1_cpu_ms']:.3f} ms), "
        f"{figures['default_batch32_ms']:.3f} ms/digit in 32s, "
        f"averaging {shipped.inference_rotations} rotations; {figures['default_as_drawn_batch1_ms']:.3f} ms/digit "
        "alone without"
    )
    print(
        f"CNN baseline: {figures['cnn_batch1_ms']:.3f} ms/digit alone, {figures['cnn_batch32_ms']:.3f} ms/digit in 32s"
    )
    print(
        f"default model training: {figures['default_training_s_measured']:.0f} s for {figures['default_epochs']} "
        f"epochs (10 timed here, scaled); {figures['default_training_s_recorded']:.0f} s recorded in model.json"
    )
    print(f"batch 1 by inference rotations: {by_rotations} (ms per digit)")
    if args.against is not None:
        other = DigitModel.load(args.against)
        figures["against_batch1_ms"] = per_digit_ms(other, 1)
        figures["shipped_batch1_ms_beside_it"] = per_digit_ms(shipped, 1)
        figures["ratio_shipped_to_against"] = figures["shipped_batch1_ms_beside_it"] / figures["against_batch1_ms"]
        print(
            f"{args.against} ({other.config.channels}, {other.inference_rotations} rotations): "
            f"{figures['against_batch1_ms']:.3f} ms/digit alone; the shipped model beside it "
            f"{figures['shipped_batch1_ms_beside_it']:.3f} ms (ratio {figures['ratio_shipped_to_against']:.2f})"
        )
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in figures.items()}))


if __name__ == "__main__":
    main()
