"""The shipped model: it loads, and recognizes digits in logs it has never seen (other rates, jitter, poses)."""

import json

import numpy as np
import pytest

from digitact.cli import main
from digitact.clients.simulation.sensors import SensorConfig
from digitact.learning.datasets import DatasetSpec, generate_dataset
from digitact.service.recognition.default_model import default_model_dir, load_default_model


def test_the_default_model_loads_and_describes_itself():
    model = load_default_model()
    document = json.loads((default_model_dir() / "model.json").read_text())
    assert document["classifier"]["architecture"] == "bilstm"
    assert document["summary"]["offline_test_accuracy"] > 0.95
    assert (default_model_dir() / "REPORT.md").is_file()
    p = model.predict_proba(np.zeros((2, 100, 13), np.float32))
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_recognize_works_on_unseen_rates_writers_and_poses(tmp_path, capsys, rate):
    spec = DatasetSpec(
        users=1,
        per_digit=1,
        poses="random:1",
        physics="fast",
        seed=int(rate) + 5,
        first_user=900,
        sensor=SensorConfig(rate_hz=rate, jitter_s=0.1 / rate),
        digits_per_session=10,
    )
    generate_dataset(spec, tmp_path)
    log = next((tmp_path / "sessions").glob("*.npz"))
    assert main(["recognize", str(log), "-o", str(tmp_path / "events.json")]) == 0
    events = json.loads((tmp_path / "events.json").read_text())
    labels = np.load(log)["label_digit"]
    found = [d["digit"] for d in events["digits"]]
    assert len(found) == len(labels) == 10
    assert np.mean(np.array(found) == labels) >= 0.7
    taps = [t for t in events["touches"] if t["kind"].startswith("arm")]
    # The session's one hand on the arm is a touch event, never a digit. At 100 Hz a 80 ms tap is
    # 8 samples: it is found, but a double tap may come out as taps.
    assert len(taps) == 1 if rate >= 500 else 1 <= len(taps) <= 2
