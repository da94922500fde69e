"""Digit classification cost: inference per digit (batch 1 and 32, one thread) for the shipped model and the
CNN baseline of the same input, and the shipped model's training time (recorded when it was trained by
``tools/make_default_model.py``). Prints a table, then one JSON object on the last line.

    python benchmarks/classifier.py
"""

import json
import time

import numpy as np
import torch

from digitact.service.recognition.classifiers import ClassifierConfig, build_network
from digitact.service.recognition.default_model import load_default_model
from digitact.service.recognition.model import DigitModel


def per_digit_ms(model: DigitModel, batch: int, repeats: int = 200) -> float:
    """Median time per digit [ms] of ``predict`` on batches of ``batch`` series."""
    X = np.random.default_rng(0).normal(size=(batch, 100, 13)).astype(np.float32)
    model.predict(X)  # warm-up
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        model.predict(X)
        times.append((time.perf_counter() - started) / batch * 1e3)
    return float(np.median(times))


def main() -> None:
    torch.set_num_threads(1)  # "on one core"
    shipped = load_default_model()
    config = shipped.config
    cnn_config = ClassifierConfig(
        architecture="cnn", channels=config.channels, hidden=32, per_case_scale=config.per_case_scale
    )
    cnn = DigitModel(cnn_config, build_network(cnn_config), np.zeros(config.n_inputs), np.ones(config.n_inputs))
    figures = {
        "default_batch1_ms": per_digit_ms(shipped, 1),
        "default_batch32_ms": per_digit_ms(shipped, 32),
        "cnn_batch1_ms": per_digit_ms(cnn, 1),
        "cnn_batch32_ms": per_digit_ms(cnn, 32),
        "default_training_s": float(shipped.summary.get("training_seconds", float("nan"))),
        "default_epochs": int(shipped.summary.get("training", {}).get("epochs", 0)),
    }
    print(
        f"default model ({config.architecture}, hidden {config.hidden}, {config.channels}): "
        f"{figures['default_batch1_ms']:.3f} ms/digit alone, {figures['default_batch32_ms']:.3f} ms/digit in 32s"
    )
    print(
        f"CNN baseline: {figures['cnn_batch1_ms']:.3f} ms/digit alone, {figures['cnn_batch32_ms']:.3f} ms/digit in 32s"
    )
    print(
        f"default model training: {figures['default_training_s']:.0f} s for {figures['default_epochs']} epochs "
        "(recorded by tools/make_default_model.py)"
    )
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in figures.items()}))


if __name__ == "__main__":
    main()
