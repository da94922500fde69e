"""Figures of the evaluation report: confusion matrix, t-SNE, the paper's Fig. 5, recovered touch paths."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from digitact.service.atomic_files import write_atomically

__all__ = ["confusion_matrix_png", "digit_profile_png", "touch_paths_png", "training_set_figures", "tsne_png"]

WRENCH_LABELS = ("Fx [N]", "Fy [N]", "Fz [N]", "Mx [N m]", "My [N m]", "Mz [N m]")


def _save(fig, path: Path) -> None:
    """Writes ``fig`` as a PNG atomically (a report's figures are never half written) and closes it."""
    try:
        write_atomically(path, lambda handle: fig.savefig(handle, format="png", dpi=100))
    finally:
        plt.close(fig)


def confusion_matrix(digits: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """(10, 10) counts: rows drawn, columns predicted."""
    matrix = np.zeros((10, 10), int)
    np.add.at(matrix, (digits, predicted), 1)
    return matrix


def confusion_matrix_png(digits: np.ndarray, predicted: np.ndarray, path: Path, title: str) -> Path:
    """Writes the confusion matrix as a PNG."""
    matrix = confusion_matrix(digits, predicted)
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    ax.imshow(matrix, cmap="Blues")
    for i in range(10):
        for j in range(10):
            if matrix[i, j]:
                ax.text(
                    j,
                    i,
                    matrix[i, j],
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if matrix[i, j] > matrix.max() / 2 else "black",
                )
    ax.set(xticks=range(10), yticks=range(10), xlabel="predicted", ylabel="drawn", title=title)
    fig.tight_layout()
    _save(fig, path)
    return path


def tsne_png(X: np.ndarray, digits: np.ndarray, path: Path, *, seed: int = 0) -> Path:
    """t-SNE of the series (flattened, standardized per channel), coloured by digit (the paper's Fig. 6)."""
    from sklearn.manifold import TSNE

    flat = ((X - X.mean(axis=(0, 1))) / (X.std(axis=(0, 1)) + 1e-9)).reshape(len(X), -1)
    embedding = TSNE(n_components=2, random_state=seed, init="pca", perplexity=min(30, len(X) - 1)).fit_transform(flat)
    fig, ax = plt.subplots(figsize=(5.5, 4.8))
    for digit in range(10):
        k = digits == digit
        ax.scatter(*embedding[k].T, s=6, label=str(digit), color=plt.cm.tab10(digit))
    ax.legend(markerscale=2.5, fontsize=7, ncols=2)
    ax.set(title=f"t-SNE of {len(X)} digits", xticks=[], yticks=[])
    fig.tight_layout()
    _save(fig, path)
    return path


def digit_profile_png(W: np.ndarray, digits: np.ndarray, users: np.ndarray, path: Path, *, digit: int = 4) -> Path:
    """Mean ± std of force and moment while drawing ``digit``, one colour per user (the paper's Fig. 5)."""
    fig, axes = plt.subplots(2, 3, figsize=(10, 5), sharex=True)
    s = np.linspace(0.0, 1.0, W.shape[1])
    for i, user in enumerate(np.unique(users)[:6]):
        k = (digits == digit) & (users == user)
        if not k.any():
            continue
        mean, std = W[k].mean(axis=0), W[k].std(axis=0)
        for c, ax in enumerate(axes.flat):
            ax.plot(s, mean[:, c], color=f"C{i}", lw=1.2, label=f"{user} ({int(k.sum())})")
            ax.fill_between(s, mean[:, c] - std[:, c], mean[:, c] + std[:, c], color=f"C{i}", alpha=0.2)
    for c, ax in enumerate(axes.flat):
        ax.set_ylabel(WRENCH_LABELS[c])
    for ax in axes[1]:
        ax.set_xlabel("fraction of the stroke")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"digit {digit}: mean ± std of the pad wrench per user")
    fig.tight_layout()
    _save(fig, path)
    return path


def training_set_figures(W: np.ndarray, digits: np.ndarray, users: np.ndarray, out: Path, described: str) -> list[str]:
    """Draws the t-SNE (the paper's Fig. 6) and the digit-4 profiles (Fig. 5) of a training set's wrench
    ``W`` into ``out``; returns the report's markdown lines showing them (``described`` names the set)."""
    tsne_png(W, digits, out / "tsne.png")
    digit_profile_png(W, digits, users, out / "digit4.png", digit=4)
    return [
        f"t-SNE of {described} (the paper's Fig. 6):",
        "",
        "![t-SNE](tsne.png)",
        "",
        "Mean ± std of force and moment for the digit 4, per writer (the paper's Fig. 5):",
        "",
        "![digit 4](digit4.png)",
        "",
    ]


def touch_paths_png(examples: list[tuple[int, np.ndarray, np.ndarray]], path: Path) -> Path:
    """For each (digit, recovered path (n, 2), true path (n, 2)) [m]: the two side by side on the pad."""
    fig, axes = plt.subplots(1, len(examples), figsize=(2.0 * len(examples), 2.4))
    for ax, (digit, recovered, true) in zip(np.atleast_1d(axes), examples, strict=True):
        ax.plot(*(true * 1e3).T, color="0.6", lw=3.5, label="finger")
        ax.plot(*(recovered * 1e3).T, color="C3", lw=1.0, label="from joint torques")
        ax.set(xlim=(-60, 60), ylim=(-60, 60), aspect="equal", xticks=[], yticks=[], title=str(digit))
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    _save(fig, path)
    return path
