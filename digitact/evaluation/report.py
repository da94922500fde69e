"""The evaluation report: the paper's Tables 1–2 from ``run_experiments``, and the figures, as markdown."""

from pathlib import Path

import numpy as np

from digitact.evaluation.figures import confusion_matrix_png, digit_profile_png, touch_paths_png, tsne_png
from digitact.service.logs import load_robot_log

__all__ = ["write_report"]


def _pct(value: float) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value * 100:.1f} %"


def _touch_examples(data: dict) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """One case of each digit: the path recovered from the (corrected) wrench beside the finger's true path."""
    folder = Path(str(data["folder"]))
    examples = []
    for digit in range(10):
        index = np.flatnonzero(data["digit"] == digit)
        if not index.size:
            continue
        k = int(index[0])
        W = data["X"][k][:, [list(data["channels"]).index(n) for n in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]]
        pressed = -W[:, 2] > 0.3
        kernel = np.ones(9) / 9  # 9 of the 100 points: the sensor noise averages out along the stroke
        fz = np.convolve(W[:, 2], kernel, mode="same")
        recovered = np.stack(
            [-np.convolve(W[:, 4], kernel, mode="same") / fz, np.convolve(W[:, 3], kernel, mode="same") / fz], axis=1
        )[pressed]
        log = load_robot_log(folder / "sessions" / f"session_{int(data['session'][k]):04d}.npz")
        inside = (log.t >= data["t_start"][k]) & (log.t <= data["t_end"][k])
        true = log.extras["contact_point_true"][inside]
        examples.append((digit, recovered, true[np.isfinite(true).all(axis=1)]))
    return examples


def write_report(results: dict, out: Path) -> Path:
    """Writes out/report.md and its PNGs; returns the report's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scale = results["scale"]
    lines = [
        "# DigiTact evaluation: the paper's experiments on simulated writers",
        "",
        f"Written by `digitact evaluate`. Scale: {scale['per_digit_single']} training digits per class for the",
        f"single-writer set, {scale['per_digit_test']} test digits per class and condition, "
        f"{scale['random_poses']} random poses, {scale['epochs']} epochs; Bi-LSTM with 23 hidden units on the "
        "wrench, Adam 0.002, 70/30 split, as the paper.",
        "",
        "## Table 1: single-user and multi-user training",
        "",
        "| Dataset | Input features | Size | Offline accuracy | Online (home), trained | untrained "
        "| Online (var. poses), trained | untrained |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, row in results["table1"].items():
        lines.append(
            f"| {name} | F, M | {row['size']} | {_pct(row['offline'])} | {_pct(row['home/trained'])} | "
            f"{_pct(row['home/untrained'])} | {_pct(row['poses/trained'])} | {_pct(row['poses/untrained'])} |"
        )
    angle_columns = ["standard", "reversed", "rot+90", "rot-90", "rot+45", "rot+135", "rot+180"]
    lines += [
        "",
        "## Table 2: augmented multi-user training (tested on a trained writer, home pose, variants drawn for real)",
        "",
        "| Dataset | Size | Offline | Normal | Reversed | +90° | −90° | 45° | 135° | 180° |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, row in results["table2"].items():
        lines.append(
            f"| {name} | {row['size']} | {_pct(row['offline'])} | "
            + " | ".join(_pct(row.get(c)) for c in angle_columns)
            + " |"
        )
    model, test = results["multi_model"], results["test_sets"][("poses", False)]
    predicted = model.predict(test["X"], tuple(test["channels"]))[0]
    confusion_matrix_png(
        test["digit"], predicted, out / "confusion.png", "multi-user network, untrained writer, random poses"
    )
    train = results["train_multi"]
    channels = list(train["channels"])
    W = train["X"][..., [channels.index(n) for n in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")]]
    tsne_png(W, train["digit"], out / "tsne.png")
    digit_profile_png(W, train["digit"], train["user"], out / "digit4.png", digit=4)
    touch_paths_png(_touch_examples(train), out / "touch_paths.png")
    lines += [
        "",
        "## Figures",
        "",
        "Confusion matrix of the multi-user network for a writer not in training, in random poses (the paper's "
        "Fig. 8):",
        "",
        "![confusion](confusion.png)",
        "",
        "t-SNE of the multi-user training set (the paper's Fig. 6):",
        "",
        "![t-SNE](tsne.png)",
        "",
        "Mean ± std of force and moment for the digit 4, per writer (the paper's Fig. 5):",
        "",
        "![digit 4](digit4.png)",
        "",
        "Touch paths recovered from the joint torques (red: centre of pressure of the baseline-corrected wrench, "
        "averaged over 9 of the 100 points) beside the path "
        "the finger really drew (grey), one example of each digit:",
        "",
        "![touch paths](touch_paths.png)",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
