"""The evaluation report: the paper's Tables 1–2 from ``run_experiments``, the Bi-LSTM vs CNN comparison, and
the figures, as markdown."""

from pathlib import Path

import numpy as np

from digitact.learning.evaluation.figures import confusion_matrix_png, touch_paths_png, training_set_figures
from digitact.service.atomic_files import write_atomically
from digitact.service.logs import load_robot_log
from digitact.service.recognition.classifiers import select_channels

__all__ = ["PAPER_TABLE1", "PAPER_TABLE2", "write_report"]

# The paper's Tables 1 and 2 (KUKA LBR iiwa 14, real writers), beside ours in the report.
PAPER_TABLE1 = {
    "Single-user": {"size": 1500, "offline": "100 %", "home/trained": "99 %", "home/untrained": "46 %",
                    "poses/trained": "97.4 ± 1.6 %", "poses/untrained": "45.2 ± 3.0 %"},
    "Multi-user": {"size": 1500, "offline": "99.77 %", "home/trained": "100 %", "home/untrained": "92 %",
                   "poses/trained": "96.9 ± 1.2 %", "poses/untrained": "94.1 ± 2.1 %"},
}  # fmt: skip
PAPER_TABLE2 = {
    "Multi-user, rev. aug.": {"size": 3000, "offline": "99.55 %", "standard": "99 %", "reversed": "92 %"},
    "Multi-user, rot. aug.": {"size": 4500, "offline": "98.77 %", "standard": "100 %", "rot+90": "86 %",
                              "rot-90": "81 %"},
}  # fmt: skip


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


def _architecture_section(comparison: dict, size: int, scale: dict) -> list[str]:
    """The Bi-LSTM beside the CNN baseline on the writer not in training, and which wins, how clearly."""
    rows, counts, n = comparison["rows"], comparison["per_condition"], comparison["digits"]
    right, only, p_value = comparison["right"], comparison["only_right"], comparison["p_value"]
    lines = [
        "",
        "## Bi-LSTM vs CNN on writers not in training",
        "",
        f"Both trained on Table 1's multi-user set ({size} digits, 70/30 split, no augmentation, {scale['epochs']} "
        'epochs, same seed); the CNN is the 1-D baseline `ClassifierConfig(architecture="cnn")` on the same wrench. '
        f"Tested on a writer not in training: {counts['home/untrained']} digits in the home pose, "
        f"{counts['poses/untrained']} in random poses (the variant test set has a trained writer only, so no "
        "reversed or rotated digits here). Time per digit: median wall time to read one digit on its own, as the "
        "service does; training time: the whole fit; both on this machine.",
        "",
        "| Network | Parameters | Online (home), untrained | Online (var. poses), untrained | Both "
        "| Training time | Time per digit |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, row in rows.items():
        lines.append(
            f"| {name} | {row['parameters']} | {_pct(row['home/untrained'])} | {_pct(row['poses/untrained'])} | "
            f"{_pct(row['all/untrained'])} | {row['training_seconds']:.1f} s | "
            f"{row['seconds_per_digit'] * 1e3:.2f} ms |"
        )
    if right["Bi-LSTM"] == right["CNN"]:
        verdict = f"both networks read {right['CNN']} of the {n} held-out digits right"
    else:
        winner, loser = sorted(right, key=right.get, reverse=True)
        verdict = f"the {winner} reads {right[winner]} of the {n} held-out digits right, the {loser} {right[loser]}"
    clear = p_value < 0.05
    if clear and right["CNN"] > right["Bi-LSTM"]:
        decision = "the CNN wins clearly on held-out writers and is a candidate for the default"
    else:
        decision = "the Bi-LSTM stays the default"
    lines += [
        "",
        f"On these digits {verdict}; they disagree on {only['Bi-LSTM'] + only['CNN']} (only the Bi-LSTM right on "
        f"{only['Bi-LSTM']}, only the CNN on {only['CNN']}), so the difference is {'' if clear else 'not '}clear "
        f"(exact McNemar test, p = {p_value:.2f}): {decision}.",
    ]
    return lines


STREAM_LABELS = {"exact": "exact q, v", "noisy_v": "noisy q, noisy v", "no_v": "noisy q, no v", "all": "all kinds"}


def _matrix_section(matrix: dict) -> list[str]:
    """The kinds-of-stream × variants tables (``experiments._stream_matrix``)."""
    variants = matrix["variants"]
    lines = [
        "",
        "## Across kinds of joint stream",
        "",
        "The multi-user network trained with our physical reversal and random rotation (as the default model), "
        "read on digits streamed as a real robot streams them: exact q and v, encoder noise with a controller's "
        "noisy v, or encoder noise and no v (KUKA FRI), each session at a rate of 100–1000 Hz, the robot a "
        "little off the model; fast physics. Rows: the kind of stream; columns: the variant drawn.",
    ]
    for name, table in matrix["table"].items():
        lines += ["", f"**{name}**", "", "| stream | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
        for kind, cells in table.items():
            text = [f"{_pct(a)} ({n})" if n else "–" for a, n in (cells[v] for v in variants)]
            lines.append(f"| {STREAM_LABELS[kind]} | " + " | ".join(text) + " |")
    return lines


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
        f"{scale['random_poses']} random poses, {scale['epochs']} epochs, {scale['physics']} physics; "
        "Bi-LSTM with 23 hidden units on the wrench, Adam 0.002, 70/30 split, as the paper.",
        "",
        "## Table 1: single-user and multi-user training",
        "",
        "| Dataset | Input features | Size | Offline accuracy | Online (home), trained | untrained "
        "| Online (var. poses), trained | untrained |",
        "|---|---|---|---|---|---|---|---|",
    ]
    table1_columns = ["home/trained", "home/untrained", "poses/trained", "poses/untrained"]
    for name, row in results["table1"].items():
        lines.append(
            f"| {name} | F, M | {row['size']} | {_pct(row['offline'])} | "
            + " | ".join(_pct(row[c]) for c in table1_columns)
            + " |"
        )
    for name, row in PAPER_TABLE1.items():
        lines.append(
            f"| *{name}, the paper* | F, M | {row['size']} | {row['offline']} | "
            + " | ".join(row[c] for c in table1_columns)
            + " |"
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
    for name, row in PAPER_TABLE2.items():
        lines.append(
            f"| *{name}, the paper* | {row['size']} | {row['offline']} | "
            + " | ".join(row.get(c, "—") for c in angle_columns)
            + " |"
        )
    lines += [
        "",
        "The paper's rows (in italics) are its real writers on a KUKA LBR iiwa 14; its Table 2 augments with its own "
        "Eqs. (1)–(2), like our rows marked (paper). Each of our cells reads "
        f"{scale['per_digit_test'] * 10} digits (Table 2: the trained writer in the home pose).",
    ]
    lines += _architecture_section(results["architectures"], results["table1"]["Multi-user"]["size"], scale)
    model, test = results["multi_model"], results["test_sets"][("poses", False)]
    predicted = model.predict(test["X"], tuple(test["channels"]))[0]
    confusion_matrix_png(
        test["digit"], predicted, out / "confusion.png", "multi-user network, untrained writer, random poses"
    )
    train = results["train_multi"]
    W = select_channels(train["X"], "wrench", tuple(train["channels"]))
    figures = training_set_figures(W, train["digit"], train["user"], out, "the multi-user training set")
    touch_paths_png(_touch_examples(train), out / "touch_paths.png")
    lines += _matrix_section(results["matrix"])
    lines += [
        "",
        "## Figures",
        "",
        "Confusion matrix of the multi-user network for a writer not in training, in random poses (the paper's "
        "Fig. 8):",
        "",
        "![confusion](confusion.png)",
        "",
        *figures,
        "Touch paths recovered from the joint torques (red: centre of pressure of the baseline-corrected wrench, "
        "averaged over 9 of the 100 points) beside the path "
        "the finger really drew (grey), one example of each digit:",
        "",
        "![touch paths](touch_paths.png)",
        "",
    ]
    path = out / "report.md"
    write_atomically(path, lambda handle: handle.write("\n".join(lines).encode()))
    return path
