"""Score digit models on realistic streams: the shipped model's report, and the comparison of candidates.

The shipped model is trained by its recipe, ``digitact train --recipe recipes/default_model.yaml`` (the
network, the training and the three training sets: 60 writers × 5 of each digit at 6 random poses, fast
physics; 40 others × 3 at 3 poses in full contact; 40 more × 2 drawn reversed, full contact). This tool
reads models against the sets that are never trained on, every one simulated as a real robot streams it
(link-side torques with noise, offsets, drift and the gear's ripple; v exact, noisy or absent; 100–1000 Hz;
each session's robot a little off the model; writers of the wider writer model, one style family never
trained on and scored as the "unseen style"):

1. Validation (chooses settings, ``--compare``): 8 writers × 2 of each digit in every variant below,
   fast physics; 8 × 1 in full contact. The rule: the mean of the 12 cells (6 variants × 2 sets). The
   style-validation writers (the ``loopy`` family) stand in for unseen styles for candidates trained
   without their family (a recipe with ``exclude_styles: [loopy]``, compared with ``--exclude-styles loopy``).
2. Scored only: held-out writers of the training families (16 × 3, fast; 12 × 1, full contact) and
   writers of the unseen style family (12 × 2, fast; 8 × 1, full contact), every variant drawn for
   real, at poses never trained on. The report gives, for each, the matrix of kinds of stream ×
   variants, what segmentation found (digits, spurious ones, hands on the arm found and on the right
   link, digits during a hand on the arm or a motion).
3. Touches that are no digit (``tools/novelty_report.py``): ``--fit-novelty`` fits the model's novelty
   scorer (``novelty.pt``) on the recipe's training sets and chooses its thresholds on the validation
   writers' digits (1 % of them turned away; 0.1 % beside a "no digit" class, which catches the garbage
   too); the report tells what the class and the scorer reject of touches made from the held-out and
   unseen-style digits.

How the shipped recipe was chosen: the crop by training candidates without the ``loopy`` writers and
scoring them on validation and on loopy writers, so that a setting for unseen styles was chosen without
reading the unseen-style sets: 95.43 + 98.39 against 95.80 + 97.29 (the declared rule: the mean of the
two; the crop wins by 0.36 points). The "no digit" class (issue 18: touches that are no digit rejected
by a trained class, ``no_digit_share: 0.5`` of the training digits made into parts, joins, taps and
garbage) was added when the same recipe without it scored 96.61 % on validation (98.70 % on the loopy
writers) and with it 96.98 % (98.54 %), so it costs no accuracy by the rule; a variant with half the
random rotations drawn near multiples of 45° scored 96.35 % (99.01 %) and was not kept; one with each
case's shape through a random affine map (scales e^±0.15, shear ±0.15) and its timing warped (±30 %)
scored 97.14 % (98.80 %) but its no-digit class took 86 % of half digits made from the loopy writers'
digits (the kept model: 97 %; the target ≥ 95 %), so it was not kept either; nor was a fourth training
set of 60 more fast-physics writers (96.51 %, 99.17 %). The rotation grid (each case turned by a multiple
of 45° plus up to ±10° instead of any angle, read at 4 rotations 90° apart; ``rotation_step_deg``) came
when 43 of the 47 validation digits the uniform-angle model read wrong were 1s and 7s, which a network
blind to every angle cannot tell apart (the variant above drew only half its angles near the grid and
read at 3 rotations 120° apart, off it): it scored 97.50 % (99.32 %) against the model before's 96.98 %
(98.54 %) and the same recipe with uniform angles on the same segments' 96.61 % (98.23 %); its "no
digit" threshold by the rule, 0.5. On uniform angles, the shape and timing warps (``shape_log_scale``
0.15, ``shape_shear`` 0.15, ``time_warp`` 0.3) scored 96.88 % (98.85 %) and were not kept. The elastic
bend and the friction scaling (``elastic_warp`` 0.25, ``friction_log_scale`` 0.8) came when fresh writers
drawing with a finger of friction 1 (the writer model's: 0.45) read 95.0 % against 98.8 % at 0.45, and
98.8 % once their friction was scaled back (``tools/finger_friction.py``): with them 97.55 % (99.01 %)
against the grid model's 97.50 % (99.32 %), and 93.3-98.8 % at every friction tried against 91.2-98.8 %;
kept by the rule and that table, before the scored sets were read. Its "no digit" threshold by the
rule: 0.8. Checked afterwards by the declared style rule (both recipes trained without the loopy
writers, ``--exclude-styles loopy``): validation 97.15 % and loopy 98.70 % (mean 97.93) against the grid
recipe's 96.18 % and 98.91 % (97.55); the same with the affine and timing warps on top (the values
above) 96.07 % and 98.18 % (97.13), not kept. A training run's seed moves the declared rule by about 0.3
points (the shipped recipe's, without loopy, seed 1: 96.39 % and 98.85 %, mean 97.62, against seed 0's
97.93), so smaller differences choose nothing; a stronger bend (``elastic_warp`` 0.4) read 98.06 and
97.44 with seeds 0 and 1 (0.25: 97.93 and 97.62), not kept; a longer crop (``crop_fraction`` 0.25) 97.75
and 96.81, not kept; two seeds' models averaged (``--compare A+B``) read 96.99 % and 98.91 % (97.95), no
better than the better seed at twice the classifier's cost, not kept.

Datasets are cached in out/default_model_work/ (the recipe's cache too; delete it to simulate again:
about an hour on two cores).

    digitact train --recipe recipes/default_model.yaml -o out/cand/A          # a model (or a candidate's recipe)
    python tools/make_default_model.py --model out/cand/A --fit-novelty       # its novelty scorer and REPORT.md
    python tools/make_default_model.py --compare service/recognition/default_model out/cand/A
    python tools/make_default_model.py --compare out/cand/A+out/cand/B        # two training runs averaged
    python tools/make_default_model.py --fit-novelty                          # the shipped model's report
"""

import argparse
import json
import os
from collections import Counter
from pathlib import Path

import numpy as np
from novelty_report import fit_novelty, novelty_section

from digitact.clients.simulation.digits import HELD_OUT_FAMILY
from digitact.clients.simulation.sensors import STREAM_KINDS
from digitact.clients.simulation.writers import parse_variant
from digitact.learning.datasets import DatasetSpec, cached_dataset
from digitact.learning.evaluation.figures import confusion_matrix_png
from digitact.learning.recipes import build_datasets, load_recipe, weights_digest
from digitact.service.atomic_files import write_atomically
from digitact.service.recognition.augmentation import rotate_physical
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel, wrench_view

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "out" / "default_model_work"
RECIPE = REPO / "recipes" / "default_model.yaml"
TEST_VARIANTS = "standard,reversed,rot+90,rot-90,rot:45,rot:135"
# Issue 15's targets per variant (unseen writers and the unseen style family, every kind of stream).
TARGETS = {"standard": 0.98, "reversed": 0.97, "rot+90": 0.97, "rot-90": 0.97, "rot+45": 0.95, "rot+135": 0.95}
STREAM_NAMES = {"exact": "exact q, v", "noisy_v": "noisy q, noisy v", "no_v": "noisy q, no v"}


def every_variant(users: int, per_digit: int, poses: str, physics: str, *, seed: int, first_user: int, styles=None):
    """A scoring set: ``users`` writers drawing every digit ``per_digit`` times in each of TEST_VARIANTS."""
    return DatasetSpec(
        users=users,
        per_digit=per_digit,
        variants=[parse_variant(v) for v in TEST_VARIANTS.split(",")],
        poses=poses,
        physics=physics,
        seed=seed,
        first_user=first_user,
        styles=styles,
    )


UNSEEN_STYLE = [HELD_OUT_FAMILY]
# The sets never trained on (the training sets are the recipe's).
DATASETS = {
    "validation, fast physics": every_variant(8, 2, "random:3", "fast", seed=4000, first_user=301),
    "validation, full physics": every_variant(8, 1, "random:3", "full", seed=4100, first_user=321),
    # Style validation: writers of a training family (loopy) for candidates trained without it
    # (``--exclude-styles loopy``), so that settings for unseen styles are chosen without reading the
    # unseen-style sets below.
    "style validation (loopy), fast physics": every_variant(
        8, 2, "random:3", "fast", seed=4300, first_user=341, styles=["loopy"]
    ),
    "style validation (loopy), full physics": every_variant(
        4, 1, "random:3", "full", seed=4400, first_user=361, styles=["loopy"]
    ),
    "held-out writers, fast physics": every_variant(16, 3, "random:4", "fast", seed=2000, first_user=101),
    "held-out writers, full physics": every_variant(12, 1, "random:3", "full", seed=3000, first_user=201),
    "unseen style, fast physics": every_variant(
        12, 2, "random:4", "fast", seed=2500, first_user=501, styles=UNSEEN_STYLE
    ),
    "unseen style, full physics": every_variant(
        8, 1, "random:3", "full", seed=3500, first_user=521, styles=UNSEEN_STYLE
    ),
}
VALIDATION_SETS = [name for name in DATASETS if name.startswith("validation")]
STYLE_VALIDATION_SETS = [name for name in DATASETS if name.startswith("style validation")]
SCORED_SETS = [name for name in DATASETS if name.startswith(("held-out", "unseen"))]


def training_sets(recipe_path: Path) -> list[dict]:
    """The arrays of the recipe's training sets (from its cache, simulated first if not there)."""
    recipe = load_recipe(recipe_path)
    return build_datasets(recipe, cache_dir=REPO / recipe.cache_dir, progress=print)


def dataset(name: str, specs: dict[str, DatasetSpec] = DATASETS) -> tuple[dict, dict]:
    """The named dataset's arrays and metadata (simulated first if not cached); ``specs`` names it."""
    folder = WORK / name.replace(" ", "_").replace(",", "")
    arrays = cached_dataset(specs[name], folder, workers=os.cpu_count() or 1, progress=print)
    return arrays, json.loads(str(arrays["metadata"]))


def stacked(parts: list[dict], keys: tuple[str, ...]) -> dict:
    """The ``keys`` columns of several datasets one after the other, with their (equal) channels."""
    channels = [tuple(part["channels"]) for part in parts]
    if len(set(channels)) != 1:
        raise ValueError(f"datasets with different channels cannot be pooled: {channels}")
    return {key: np.concatenate([part[key] for part in parts]) for key in keys} | {"channels": channels[0]}


def variant_names() -> list[str]:
    return [parse_variant(text).name for text in TEST_VARIANTS.split(",")]


def cell(right: np.ndarray) -> str:
    """ "98.1 % (160)" for a boolean array of right readings, "–" for none."""
    return f"{right.mean() * 100:.1f} % ({right.size})" if right.size else "–"


def variant_accuracies(truth, predicted, variants) -> dict[str, float]:
    """{variant: accuracy} for the variants the set has."""
    out = {}
    for variant in variant_names():
        mask = variants == variant
        if mask.any():
            out[variant] = float((predicted[mask] == truth[mask]).mean())
    return out


def compare_on_validation(
    folders: list[Path], rotations: int | None, exclude_styles: list[str], off_axis_deg: list[float] = ()
) -> None:
    """Prints each model's accuracy on the validation sets, by variant, and the mean of those cells:
    the rule that chooses the shipped model's settings (the writers of ``exclude_styles`` left out of
    the validation sets, as of the training); then the mean on the style-validation sets; then, for each
    angle of ``off_axis_deg``, the rule's mean with every validation digit turned a further that much (a
    writer off the pad's axes: what a model trained on a rotation grid pays). No scored set is read.
    ``rotations``: the inference rotations (None: each model's own)."""
    validation = {name: dataset(name)[0] for name in VALIDATION_SETS}
    if exclude_styles:
        validation = {name: only(data, ~np.isin(data["style"], exclude_styles)) for name, data in validation.items()}
    style = {name: dataset(name)[0] for name in STYLE_VALIDATION_SETS}
    for folder in folders:
        model = load_compared(folder)
        if rotations is not None:
            model.inference_rotations = rotations
        for label, sets in (("validation", validation), ("style validation", style)):
            cells = []
            for name, data in sets.items():
                accuracies = validation_accuracies(model, data)
                cells += accuracies.values()
                print(f"{folder}: {name}: " + " | ".join(f"{v} {a * 100:.1f} %" for v, a in accuracies.items()))
            print(f"{folder}: {label}: mean of the {len(cells)} cells {np.mean(cells) * 100:.2f} %")
        for delta in off_axis_deg:
            cells = [a for data in validation.values() for a in validation_accuracies(model, data, delta).values()]
            print(f"{folder}: validation, every digit turned {delta:+g}°: mean of the {len(cells)} cells "
                  f"{np.mean(cells) * 100:.2f} %")  # fmt: skip


class AveragedModels:
    """Several models read as one (``--compare A+B``): their digit probabilities averaged, each model's at
    its own inference rotations. What an ensemble of training runs would read, for the comparison only."""

    def __init__(self, models: list[DigitModel]) -> None:
        self.models = models

    @property
    def inference_rotations(self) -> int:
        return self.models[0].inference_rotations

    @inference_rotations.setter
    def inference_rotations(self, value: int) -> None:
        for model in self.models:
            model.inference_rotations = value

    def predict(self, X: np.ndarray, source_channels: tuple[str, ...]) -> tuple[np.ndarray, ...]:
        """(digits, confidence, None, probabilities): the argmax of the members' mean probabilities."""
        p = np.mean([model.predict_proba(X, source_channels) for model in self.models], axis=0)
        return p.argmax(axis=1), p.max(axis=1), None, p


def load_compared(folder: Path) -> "DigitModel | AveragedModels":
    """The model in ``folder``, or the members' average for folders joined by "+" (``A+B``; a folder
    that exists under the whole name is read as itself)."""
    parts = str(folder).split("+")
    if len(parts) == 1 or Path(folder).is_dir():
        return DigitModel.load(folder)
    return AveragedModels([DigitModel.load(Path(part)) for part in parts])


def validation_accuracies(model: DigitModel, data: dict, turned_deg: float = 0.0) -> dict[str, float]:
    """``variant_accuracies`` of ``model`` on a dataset's digits, each turned a further ``turned_deg``
    (physical rotation of the wrench channels; 0: as drawn)."""
    X, source = data["X"], tuple(data["channels"])
    if turned_deg:
        X, view = np.array(X, np.float32), wrench_view(source)
        X[..., view] = rotate_physical(X[..., view].astype(np.float64), turned_deg)
    predicted = model.predict(X, source)[0]
    return variant_accuracies(data["digit"], predicted, data["variant"])


def only(data: dict, keep: np.ndarray) -> dict:
    """The cases of a dataset where ``keep`` (n,) holds (the per-case arrays only)."""
    n = len(data["digit"])
    return {key: value[keep] if np.ndim(value) and len(value) == n else value for key, value in data.items()}


def matrix_lines(name: str, data: dict, predicted: np.ndarray) -> list[str]:
    """The set's accuracy table: kinds of stream (rows, then all together) × variants."""
    variants = variant_names()
    lines = [
        f"**{name}**",
        "",
        "| stream | " + " | ".join(v.replace("rot", "rot ") for v in variants) + " |",
        "|---|" + "---|" * len(variants),
    ]
    right = predicted == data["digit"]
    for kind in (*STREAM_KINDS, None):
        rows = np.ones(len(right), bool) if kind is None else data["stream"] == kind
        label = "all kinds" if kind is None else STREAM_NAMES[kind]
        cells = [cell(right[rows & (data["variant"] == v)]) for v in variants]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def segmentation_line(name: str, meta: dict) -> str:
    """One table row: what the online chain found in the set's sessions."""
    drawn, found = meta["digits_drawn"], meta["cases"]
    arm = meta.get("arm_touches", 0)
    arm_found = f"{meta['arm_touches_found']} of {arm}" if arm else "–"
    arm_link = f"{meta['arm_touches_right_link']} of {arm}" if arm else "–"
    return (
        f"| {name} | {found} of {drawn} | {meta['spurious']} ({meta['spurious'] / max(drawn, 1) * 100:.2f} per 100) | "
        f"{arm_found} | {arm_link} | {meta.get('digits_on_arm_or_motion', 0)} |"
    )


def error_summary(name: str, data: dict, predicted: np.ndarray) -> str:
    """One line: how many of ``name``'s digits were read wrong, as what, and by whom."""
    wrong = predicted != data["digit"]
    pairs = Counter(zip(data["digit"][wrong].tolist(), predicted[wrong].tolist(), strict=True)).most_common(5)
    writers = Counter(data["user"][wrong].tolist()).most_common(1)
    top = f"; most by one writer: {writers[0][1]} ({writers[0][0]})" if writers else ""
    listed = ", ".join(f"{a} → {b}: {n}" for (a, b), n in pairs)
    return f"- {name}: {int(wrong.sum())} of {len(wrong)} wrong; {listed or 'none'}{top}"


def targets_lines(readings: dict) -> list[str]:
    """Each target against the pooled reading of every scored set (all kinds of stream)."""
    lines = ["| variant | target | unseen writers | unseen style |", "|---|---|---|---|"]
    for variant, target in TARGETS.items():
        cells = []
        for prefix in ("held-out", "unseen"):
            right = np.concatenate(
                [
                    (predicted == data["digit"])[data["variant"] == variant]
                    for name, (data, predicted) in readings.items()
                    if name.startswith(prefix)
                ]
            )
            mark = "✓" if right.mean() >= target else "✗"
            cells.append(f"{cell(right)} {mark}")
        lines.append(f"| {variant} | ≥ {target * 100:.0f} % | " + " | ".join(cells) + " |")
    return lines


def reject_table(model: DigitModel, data: dict, digits: np.ndarray, confidence: np.ndarray) -> list[str]:
    """What the confidence threshold ("please draw it again") turns away of the real digits ``data`` (read
    by ``model`` as ``digits`` with ``confidence``), by threshold; touches that are no digit are the next
    section's."""
    right = digits == data["digit"]
    lines = [
        "## Reject threshold (unsure digits)",
        "",
        f"On the validation writers ({len(right)} digits, {int((~right).sum())} read wrong): what each confidence "
        f"threshold turns away. The model ships with {model.reject_threshold:g}.",
        "",
        "| threshold | right digits refused | wrong digits refused |",
        "|---|---|---|",
    ]
    for threshold in (0.5, 0.6, 0.7, 0.8, 0.9):
        lines.append(
            f"| {threshold:g} | {(confidence[right] < threshold).mean() * 100:.1f} % | "
            f"{int((confidence[~right] < threshold).sum())} of {int((~right).sum())} |"
        )
    return [*lines, ""]


def novelty_lines(
    model: DigitModel, readings: dict, recipe: Path, refit: bool, feature_check: bool = False
) -> list[str]:
    """The section "Touches that are no digit" (after fitting the model's novelty scorer on the recipe's
    training sets and the validation writers if ``refit``); none for a model without a scorer."""
    if not refit and model.novelty is None:
        return []
    train = stacked(training_sets(recipe), ("X", "digit"))
    validation_X = stacked([readings[name][0] for name in VALIDATION_SETS], ("X",))["X"]
    if refit:
        model.novelty = fit_novelty(model, train["X"], validation_X, feature_check=feature_check)
    # The digits with their labels: two half digits are made of two different digits.
    style = stacked([readings[name][0] for name in STYLE_VALIDATION_SETS], ("X", "digit"))
    groups = {
        kind: stacked([readings[name][0] for name in SCORED_SETS if name.startswith(prefix)], ("X", "digit"))
        for kind, prefix in (("held-out writers", "held-out"), ("unseen style", "unseen"))
    }
    lines, figures = novelty_section(model, train, validation_X, style, groups)
    model.summary["novelty"] = figures
    return lines


def rebuild_lines(folder: Path) -> list[str]:
    """The section "Rebuilding it": the commands, and the hash of the weights the report is about."""
    digest = weights_digest(folder)
    return [
        "## Rebuilding it",
        "",
        "```",
        "digitact train --recipe recipes/default_model.yaml -o out/rebuilt        # weights.pt, model.json",
        "python tools/make_default_model.py --model out/rebuilt --fit-novelty    # novelty.pt, this report",
        "digitact train --recipe recipes/default_model.yaml --check               # rebuild, compare the weights",
        "```",
        "",
        "The check trains the recipe on its cached datasets (out/default_model_work/; simulated first when",
        "missing, about an hour on two cores) and prints the rebuilt weights' hash beside the shipped one's;",
        "it exits 1 when they differ and says whether the training data did. The hash is SHA-256 over every",
        "tensor of weights.pt (name, dtype, shape, bytes) in name order (`digitact.learning.recipes.weights_digest`):",
        "",
        f"- these weights: `{digest}`",
        "",
        *last_check(folder / "REPORT.md", digest),
    ]


LAST_CHECK = "### Last rebuild check"


def last_check(report: Path, digest: str) -> list[str]:
    """The report's "Last rebuild check" subsection, kept as it was written (by whoever ran the check:
    this tool does not train) while it is about these weights (it names their ``digest``), or nothing."""
    if not report.is_file() or LAST_CHECK not in (text := report.read_text()):
        return []
    section = text[text.index(LAST_CHECK) :].rstrip("\n")
    return [*section.split("\n"), ""] if digest in section else []


def friction_lines(model: DigitModel) -> list[str]:
    """The report's section on fingers of other friction (``tools/finger_friction.py``'s fresh writers)."""
    from finger_friction import friction_accuracies, friction_table  # it imports this module's sets

    return [
        "## Another finger: friction",
        "",
        "The writer model's finger has one friction coefficient on the pad, 0.45; a real one's runs from about",
        "0.2 to 1 and beyond, and another simulator's may be its default. Fresh writers (seeds no other set",
        "uses) drawn at other coefficients, standard digits, every kind of stream (`python tools/finger_friction.py`):",
        "",
        *friction_table(friction_accuracies(model)),
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, help="the model to score (default: the shipped one)")
    parser.add_argument("--out", type=Path, default=None, help="where model and REPORT.md go (default: --model's)")
    parser.add_argument("--recipe", type=Path, default=RECIPE, help="its training sets (for the novelty scorer)")
    parser.add_argument(
        "--inference-rotations", type=int, default=None, help="read at this many rotations (default: the model's)"
    )
    parser.add_argument(
        "--exclude-styles", default="", help="with --compare: comma-separated style families left out of validation"
    )
    parser.add_argument(
        "--off-axis", default="", help="with --compare: comma-separated angles [deg] to turn every validation digit by"
    )
    parser.add_argument("--fit-novelty", action="store_true", help="fit the novelty scorer (novelty.pt) again")
    parser.add_argument(
        "--feature-check", action="store_true", help="the novelty scorer also checks the network's features"
    )
    parser.add_argument("--simulate-only", action="store_true", help="simulate (cache) every dataset, then stop")
    parser.add_argument("--only-sets", default="", help="with --simulate-only: ';'-separated dataset names")
    parser.add_argument(
        "--compare",
        type=Path,
        nargs="+",
        metavar="MODEL_DIR",
        help="score on validation only (A+B: the models' probabilities averaged)",
    )
    args = parser.parse_args()
    if args.simulate_only:
        for name in DATASETS if not args.only_sets else [n for n in DATASETS if n in args.only_sets.split(";")]:
            meta = dataset(name)[1]
            print(f"{name}: {meta['cases']} of {meta['digits_drawn']} digits", flush=True)
        return
    exclude = [name for name in args.exclude_styles.split(",") if name]
    if args.compare:
        off_axis = [float(angle) for angle in args.off_axis.split(",") if angle]
        compare_on_validation(args.compare, args.inference_rotations, exclude, off_axis)
        return
    source = args.model or default_model_dir()
    out = args.out or source
    out.mkdir(parents=True, exist_ok=True)
    model = DigitModel.load(source)
    if args.inference_rotations is not None:
        model.inference_rotations = args.inference_rotations
        model.summary["training"]["inference_rotations"] = args.inference_rotations
    summary, training = model.summary, model.summary["training"]
    trained_on = list(summary.get("training_sets", {}))

    readings, errors, scores = {}, [], {}
    segmentation = ["| set | digits segmented | spurious digits | hands on the arm found | on the right link |"
                    " digits during a hand on the arm or a motion |", "|---|---|---|---|---|---|"]  # fmt: skip
    validation_lines = []
    for name in [*VALIDATION_SETS, *STYLE_VALIDATION_SETS, *SCORED_SETS]:
        data, meta = dataset(name)
        predicted = model.predict(data["X"], tuple(data["channels"]))[0]
        readings[name] = (data, predicted)
        segmentation.append(segmentation_line(name, meta))
        errors.append(error_summary(name, data, predicted))
        accuracies = variant_accuracies(data["digit"], predicted, data["variant"])
        scores.update({f"{name}/{variant}": accuracy for variant, accuracy in accuracies.items()})
        if name in VALIDATION_SETS or name in STYLE_VALIDATION_SETS:
            validation_lines += matrix_lines(name, data, predicted)
    validation_mean = np.mean([v for k, v in scores.items() if k.split("/")[0] in VALIDATION_SETS])

    lines = [
        "# The default digit model",
        "",
        "Trained by `digitact train --recipe recipes/default_model.yaml`, scored by",
        "`python tools/make_default_model.py` (its docstring gives the scored sets).",
        "Every digit here was simulated as a real robot streams it (link-side torques with noise, offsets, drift",
        "and the gear's ripple; encoder noise; v exact, noisy or absent; 100–1000 Hz; a robot a little off the",
        "model) and read by the service's own chain. Writers and poses of the scored sets were never trained on;",
        f"the unseen-style writers draw in a style family ({HELD_OUT_FAMILY!r}) no training writer used.",
        "",
        f"- training data: {summary['cases']} digits of {len(trained_on)} sets ({', '.join(trained_on)});",
        f"  offline accuracy on the held-out {training.get('test_fraction', 0.3) * 100:.0f} %: "
        f"{summary['offline_test_accuracy'] * 100:.1f} %",
        f"- network: Bi-LSTM, {model.config.hidden} hidden per direction, {model.config.channels} input; "
        f"{training['epochs']} epochs, Adam {training['learning_rate']:g} ({training.get('lr_schedule', 'constant')})",
        f"- training time: {summary['training_seconds']:.0f} s on this machine (2 cores)",
        f"- inference: the mean of the class probabilities at {model.inference_rotations} rotations",
        f"- validation mean (the rule's {sum(1 for k in scores if k.split('/')[0] in VALIDATION_SETS)} cells): "
        f"{validation_mean * 100:.2f} %",
        "",
        "## Targets (issue 15), every scored digit of each kind of writer pooled over the kinds of stream",
        "",
        *targets_lines({name: readings[name] for name in SCORED_SETS}),
        "",
        "## Scored sets: kind of stream × variant",
        "",
    ]
    for name in SCORED_SETS:
        lines += matrix_lines(name, *readings[name])
    lines += [
        "## Validation sets (they choose settings)",
        "",
        "The style-validation writers (the `loopy` family) stand in for unseen styles when candidates are",
        "trained without their family (a recipe's `exclude_styles: [loopy]`); the shipped model is trained on it.",
        "",
        *validation_lines,
    ]
    lines += ["## Segmentation", "", *segmentation, ""]
    lines += ["## Errors, every variant together (true → read)", "", *errors, ""]
    lines += friction_lines(model)
    data, predicted = readings["held-out writers, fast physics"]
    standard = data["variant"] == "standard"
    confusion_matrix_png(
        data["digit"][standard], predicted[standard], out / "confusion.png", "held-out writers, standard"
    )
    lines += ["![Confusion matrix, held-out writers, standard digits](confusion.png)", ""]
    validation = stacked([readings[name][0] for name in VALIDATION_SETS], ("X", "digit"))
    digits, confidence, *_ = model.predict(validation["X"], tuple(validation["channels"]))
    lines += reject_table(model, validation, digits, confidence)
    lines += novelty_lines(model, readings, args.recipe, refit=args.fit_novelty, feature_check=args.feature_check)
    summary["accuracy_by_set"] = scores
    summary["validation_mean"] = float(validation_mean)
    document = json.loads((source / "model.json").read_text())
    # model.json's own keys beyond the model's (where it came from) are kept.
    model.save(out, extra={key: document[key] for key in ("dataset", "recipe") if key in document})
    lines += rebuild_lines(out)
    write_atomically(out / "REPORT.md", lambda handle: handle.write("\n".join(lines).encode()))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
