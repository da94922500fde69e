"""Fitting a digit model's novelty scorer and reporting what it turns away (for make_default_model.py).

The scorer's bank holds the TRAINING digits' features (each case at a fresh random rotation, half of
them reversed, as the network was trained); its thresholds are chosen on the VALIDATION writers' real
digits only (1 % of them turned away). The methods were compared on touches made from the
style-validation writers' digits; what is reported is measured on touches made from the held-out
writers' and the unseen style's digits, which choose nothing.
"""

import time

import numpy as np
import torch
from scipy.special import logsumexp

from digitact.learning.evaluation.join_visibility import JoinVisibility, join_visibility
from digitact.learning.evaluation.non_digits import non_digits
from digitact.learning.training import TrainingConfig, random_angles
from digitact.service.recognition.augmentation import reverse_physical, rotate_physical
from digitact.service.recognition.model import WRENCH_NAMES, DigitModel
from digitact.service.recognition.novelty import NoveltyScorer, roughness
from digitact.service.recognition.online import CHANNEL_NAMES

REJECTED_SHARE = 0.01
"""Of the validation writers' real digits, the share the novelty scorer may turn away."""
REJECTED_SHARE_BESIDE_CLASS = 0.001
"""The same for a model with a "no digit" class: the class turns away the garbage too (noise, constants,
shuffled series, taps), so the roughness check is kept for gross garbage only and leaves the class the
budget of real digits refused."""
WRENCH = slice(7, 13)  # Fx..Mz in the datasets' 13 channels
CHUNK = 1024  # cases per forward pass: bounds the LSTM's memory on large sets


TARGET_REJECTED = 0.95
"""Issue 18's target: the share of touches that are no digit to reject."""


def features(model: DigitModel, X: np.ndarray, source=CHANNEL_NAMES, *, rotations: bool = True) -> np.ndarray:
    """(K, n, d) pooled features of ``X`` (its channels ``source``), a chunk at a time."""
    parts = [model.pooled_features(X[k : k + CHUNK], source, rotations=rotations) for k in range(0, len(X), CHUNK)]
    return np.concatenate(parts, axis=1)


def training_features(model: DigitModel, X: np.ndarray, seed: int = 0, copies: int = 3) -> np.ndarray:
    """(copies·n, d): the features of the training digits ``X`` (n, T, 13), each copy at fresh random
    rotations drawn as the network's training drew them (uniform within ±180°, or on its rotation grid)
    with half the cases reversed (the network's training augmentation)."""
    rng = np.random.default_rng(seed)
    recorded = model.summary.get("training", {})
    grid = TrainingConfig(
        random_rotation=True,
        rotation_step_deg=recorded.get("rotation_step_deg", 0.0),
        rotation_jitter_deg=recorded.get("rotation_jitter_deg", 0.0),
    )
    W = X[..., WRENCH]
    out = []
    for _ in range(copies):
        turned = W.copy()
        flip = rng.random(len(turned)) < 0.5
        turned[flip] = reverse_physical(turned[flip])
        turned = rotate_physical(turned, random_angles(grid, len(turned), rng)).astype(np.float32)
        out.append(features(model, turned, WRENCH_NAMES, rotations=False)[0])
    return np.concatenate(out)


def fit_novelty(
    model: DigitModel, train_X: np.ndarray, validation_X: np.ndarray, *, feature_check: bool = False
) -> NoveltyScorer:
    """The scorer for ``model``: its bank from the training digits, its thresholds on the validation digits;
    roughness alone unless ``feature_check`` (see UNSEEN_STYLE_NOTE for why it is off by default)."""
    scorer = NoveltyScorer.fit(training_features(model, train_X))
    share = REJECTED_SHARE_BESIDE_CLASS if model.config.no_digit_class else REJECTED_SHARE
    scorer.calibrate(
        features(model, validation_X) if feature_check else None, validation_X[..., WRENCH], rejected=share
    )
    return scorer


UNSEEN_STYLE_NOTE = (
    "Why the feature check is off in the shipped scorer (measured on the model shipped before this one, "
    'which had no "no digit" class): chosen first (nearest features or roughness, the '
    "table below, no scored set read), it turned away 12.3 % of the unseen style's real digits (237 of "
    "1920) as no digit, against 0.42 % of the held-out writers': a style the network never saw looks novel "
    "in its features too. 82 % of those 237 were read right, and the wrong digits accepted fell only from "
    "5.1 % to 4.0 %: for a writer unlike ours, one digit in eight refused to avoid one error in a hundred. "
    "Roughness alone keeps the garbage out (noise, constants, shuffled series, taps) without that cost, so "
    "it ships, and `--feature-check` fits the combined rule. This choice read the unseen style's figures, so "
    "its unseen-style column is no longer a held-out figure for the rule."
)


def _other_scores(model: DigitModel, train_X: np.ndarray, train_y: np.ndarray) -> dict:
    """The alternatives measured against the chosen scorer: {name: score(X) (n,)}, higher = less digit-like."""
    bank = training_features(model, train_X)
    labels = np.tile(train_y, len(bank) // len(train_y))  # the copies, in order
    means = np.stack([bank[labels == c].mean(axis=0) for c in range(model.config.classes)])
    residual = bank - means[labels]
    precision = np.linalg.inv(residual.T @ residual / len(bank) + 1e-6 * np.eye(bank.shape[1]))

    def mahalanobis(X):
        f = features(model, X)
        d = f[..., None, :] - means
        return np.einsum("knci,ij,kncj->knc", d, precision, d).min(axis=-1).mean(axis=0)

    def energy(X):
        f = torch.from_numpy(features(model, X))
        with torch.inference_mode():
            logits = model.network.head(f).numpy()
        return -logsumexp(logits, axis=-1).mean(axis=0)

    def softmax(X):
        return -model.predict_proba(X, CHANNEL_NAMES).max(axis=1)

    return {
        "Mahalanobis distance to the nearest class mean (shared covariance)": mahalanobis,
        "energy (−log Σ exp logits)": energy,
        "softmax confidence": softmax,
    }


def method_lines(model: DigitModel, train: dict, validation_X: np.ndarray, style: dict) -> list[str]:
    """How the method was chosen: each candidate's threshold at 1 % of the validation digits, and what it
    turns away of the touches made from the style-validation writers' digits ``style`` (X, digit; no
    scored set is read)."""
    style_X = style["X"]
    made = non_digits(style_X, np.random.default_rng(1), labels=style["digit"])
    candidates = _other_scores(model, train["X"], train["digit"])
    scorer = model.novelty
    candidates["nearest training features alone"] = lambda X: scorer.feature_distance(features(model, X))
    combined = NoveltyScorer(bank=scorer.bank, k=scorer.k)
    combined.calibrate(features(model, validation_X), validation_X[..., WRENCH], rejected=REJECTED_SHARE)
    candidates["nearest features or roughness (`--feature-check`)"] = lambda X: combined.score(
        features(model, X), X[..., WRENCH]
    )
    candidates["roughness alone"] = lambda X: roughness(X[..., WRENCH])
    if model.config.no_digit_class:
        candidates["the network's no-digit class (its probability)"] = lambda X: (
            model.classify(X, CHANNEL_NAMES).no_digit
        )
    header = "| method | style-validation digits | " + " | ".join(made) + " |"
    lines = [header, "|---|---|" + "---|" * len(made)]
    for name, score in candidates.items():
        threshold = np.quantile(score(validation_X), 1.0 - REJECTED_SHARE)
        cells = [f"{(score(style_X) > threshold).mean() * 100:.1f} %"]
        cells += [f"{(score(X) > threshold).mean() * 100:.0f} %" for X in made.values()]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def per_digit_cost_ms(model: DigitModel, repeats: int = 300) -> tuple[float, float]:
    """(with, without the scorer) the median wall time of ``predict`` on one digit [ms], one thread,
    as benchmarks/classifier.py times it (runs interleaved, so the machine's wander hits both alike)."""
    X = np.random.default_rng(0).normal(size=(1, 100, 13)).astype(np.float32)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    scorer = model.novelty
    times = {True: [], False: []}
    try:
        for _ in range(repeats):
            for on in (True, False):
                model.novelty = scorer if on else None
                started = time.perf_counter()
                model.predict(X)
                times[on].append((time.perf_counter() - started) * 1e3)
    finally:
        model.novelty = scorer
        torch.set_num_threads(threads)
    return float(np.median(times[True][10:])), float(np.median(times[False][10:]))


def made_non_digits(groups: dict[str, dict]) -> dict[str, dict[str, np.ndarray]]:
    """{writers' name: {kind: touches}}: the touches that are no digit made from each of ``groups``' digits."""
    return {
        name: non_digits(group["X"], np.random.default_rng(2), labels=group["digit"]) for name, group in groups.items()
    }


def rejection_lines(
    model: DigitModel, groups: dict[str, dict], made: dict[str, dict[str, np.ndarray]], validation_X: np.ndarray
) -> tuple[list[str], dict[str, float]]:
    """The table of touches turned away, by kind (rows) and the writers whose digits made them (columns,
    ``groups``: {name: {"X", "digit"}}; ``made``: their touches, ``made_non_digits``): the share rejected in
    all (either rule) and as no digit; then the real digits rejected as no digit."""
    lines = [
        "| touch | " + " | ".join(f"{name}: rejected (not a digit / unsure only)" for name in groups) + " |",
        "|---|" + "---|" * len(groups),
    ]
    summary = {}
    kinds = next(iter(made.values()))
    for kind in kinds:
        cells = []
        for name in groups:
            p = model.classify(made[name][kind], CHANNEL_NAMES)
            cells.append(
                f"**{p.rejected.mean() * 100:.1f} %** ({p.not_a_digit.mean() * 100:.1f} % / "
                f"{(p.unsure & ~p.not_a_digit).mean() * 100:.1f} %) of {len(p.rejected)}"
            )
            summary[f"{name}/{kind}"] = float(p.rejected.mean())
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    real = {"validation writers": validation_X, **{name: group["X"] for name, group in groups.items()}}
    for name, X in real.items():
        p = model.classify(X, CHANNEL_NAMES)
        summary[f"{name}/real digits"] = float(p.not_a_digit.mean())
    cells = [
        f"{summary[f'{name}/real digits'] * 100:.2f} % ({round(summary[f'{name}/real digits'] * len(real[name]))} "
        f"of {len(real[name])}) as not a digit"
        for name in groups
    ]
    lines.append("| real digits | " + " | ".join(cells) + " |")
    return lines, summary


PARTS = ("a third of a digit", "half a digit")


def joined_note(visibility: JoinVisibility) -> str:
    """Why two half digits pass: their join does not show in the touch path (``join_visibility``'s figures)."""
    return (
        "Two half digits are the first half of one digit joined to the second half of another. No finger draws "
        "one: the touch point jumps where the halves meet. But the touch path recovered from joint torques "
        "wanders as far within a real digit (`learning/evaluation/join_visibility.py`, on the held-out "
        f"writers' digits: the touch point's shift between the {visibility.window} resampled samples before "
        f"and after an index, at its largest in each real digit, is {visibility.real_largest_median_m * 1000:.0f} "
        f"mm at the median and {visibility.real_largest_p99_m * 1000:.0f} mm at the 99th percentile; at the "
        f"joins it is {visibility.join_median_m * 1000:.0f} mm at the median, and a threshold that turns away "
        f"1 % of the real digits would catch {visibility.joins_above_real_p99 * 100:.1f} % of the joins), so no "
        "check on it is made; and the no-digit class, trained on such joins too, finds a digit in about half "
        "of them."
    )


def shortfall_lines(
    summary: dict[str, float], no_digit_class: bool, digits: np.ndarray, joins: np.ndarray
) -> list[str]:
    """A paragraph naming the kinds of touch below the target and why (a line saying so if none is);
    ``digits`` and ``joins``: the held-out writers' digits and the two half digits made from them, whose
    touch paths say why joins pass (``join_visibility``)."""
    short = sorted(
        {key.split("/")[1] for key, value in summary.items() if "real digits" not in key and value < TARGET_REJECTED}
    )
    if not short:
        return [f"Every kind of touch is rejected at ≥ {TARGET_REJECTED * 100:.0f} % for each kind of writer.", ""]
    why = []
    if any(kind in PARTS for kind in short):
        why.append(
            "Parts of digits are smooth strokes of a digit's press that a hand can draw, and a network trained "
            "to read digits at any angle with up to 15 % of their ends cropped finds digits in them (the first "
            "third of a 7 is a 1 turned by 90°). "
            + (
                "The network's no-digit class, trained on parts and pieces of the training digits, takes most "
                "of them; what it leaves is read as a whole digit at some angle, which the resampled series (no "
                "duration, no size beyond the path's) cannot tell from one."
                if no_digit_class
                else "Telling them apart needs the network trained with such touches as a class of their own "
                "(a retraining), or a rule on the touch's size or duration, which the resampled series no "
                "longer holds."
            )
        )
    if "two half digits" in short:
        why.append(joined_note(join_visibility(digits, joins)))
    return [
        f"Where it falls short of the target (≥ {TARGET_REJECTED * 100:.0f} % of each kind): "
        + ", ".join(short)
        + ". "
        + " ".join(why),
        "",
    ]


def novelty_section(
    model: DigitModel, train: dict, validation_X: np.ndarray, style: dict, groups: dict[str, dict]
) -> tuple[list[str], dict[str, float]]:
    """The report's section "Touches that are no digit" and the figures for model.json's summary."""
    made = made_non_digits(groups)
    table, summary = rejection_lines(model, groups, made, validation_X)
    with_ms, without_ms = per_digit_cost_ms(model)
    scorer = model.novelty
    rough = (
        f"its wrench is rough (the median share of a channel that a 9-sample moving average leaves, above "
        f"{scorer.roughness_threshold:.3f}: a drawn stroke is smooth)"
    )
    if scorer.uses_features:
        rule = (
            "its pooled Bi-LSTM features, as a direction, lie far from those of every training digit (1 − the "
            f"mean cosine similarity of the {scorer.k} nearest of {len(scorer.bank)} training vectors, averaged "
            f"over the inference rotations, above {scorer.feature_threshold:.4f}), or {rough}. Both thresholds"
        )
    else:
        rule = f"{rough}. The threshold"
    rule = f"the novelty scorer (`service/recognition/novelty.py`, `novelty.pt`) says so: {rule}"
    if model.config.no_digit_class:
        rule = (
            f'the network\'s own "no digit" class (trained on touches made from the training digits: parts '
            f"of digits, two digits' pieces, taps and garbage, `learning/no_digit_cases.py`) has a probability "
            f"above {model.no_digit_threshold:g} (chosen on the validation writers alone: the largest threshold "
            f"at which every kind of touch below made from their digits is still rejected at ≥ 95 %, "
            f"`python tools/no_digit_threshold.py`, which also checks it on fresh unseen-style writers), or "
            f"{rule[0].lower()}{rule[1:]}"
        )
    lines = [
        "## Touches that are no digit",
        "",
        "A touch is rejected when the softmax is unsure (confidence below "
        f"{model.reject_threshold:g}) or when it is no digit: {rule} "
        f"{'were' if scorer.uses_features else 'was'} chosen on the validation writers' real digits alone "
        f"({len(validation_X)}: "
        f"{summary['validation writers/real digits'] * 100:.2f} % turned away as no digit); the touches below "
        "are made (`learning/evaluation/non_digits.py`) from the held-out writers' and the unseen style's digits "
        "and were never used to choose anything.",
        "",
        *table,
        "",
        f"Cost: {with_ms:.3f} ms per digit with the scorer, {without_ms:.3f} ms without "
        f"(+{with_ms - without_ms:.3f} ms; `predict` on one digit, one thread, median of interleaved runs).",
        "",
        *shortfall_lines(
            summary,
            model.config.no_digit_class,
            groups["held-out writers"]["X"],
            made["held-out writers"]["two half digits"],
        ),
        *([] if scorer.uses_features else [UNSEEN_STYLE_NOTE, ""]),
        "How the method was chosen: each candidate's threshold at 1 % of the validation digits, what it turns "
        "away of touches made from the style-validation writers' digits (a training family; no scored set read):",
        "",
        *method_lines(model, train, validation_X, style),
        "",
    ]
    summary.update(
        {
            "cost_ms_with": with_ms,
            "cost_ms_without": without_ms,
            "feature_threshold": scorer.feature_threshold,
            "roughness_threshold": scorer.roughness_threshold,
        }
    )
    return lines, summary
