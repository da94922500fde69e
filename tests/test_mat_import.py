"""The .mat importer on files written here in several plausible layouts (v5 and v7.3)."""

import re

import h5py
import numpy as np
import pytest
import scipy.io

from digitact.cli import main
from digitact.learning.mat_import import MatImportError, import_mat

N = 30
RNG = np.random.default_rng(0)
LABELS = np.arange(N) % 10
SERIES = RNG.normal(size=(N, 100, 13))


def cell(items):
    out = np.empty((1, len(items)), dtype=object)
    for i, item in enumerate(items):
        out[0, i] = item
    return out


V5_LAYOUTS = {
    "cases x time x channels, labels 0-9": {"X": SERIES, "Y": LABELS[:, None].astype(float)},
    "channels x time x cases, labels 1-10": {"data": SERIES.transpose(2, 1, 0), "labels": (LABELS + 9) % 10 + 1},
    "cell of time x channels, string labels": {"series": cell(list(SERIES)), "digit": cell([str(d) for d in LABELS])},
    "cell of channels x time": {"XTrain": cell([s.T for s in SERIES]), "YTrain": LABELS.astype(np.uint8)},
    "wrench only, variable lengths": {
        "wrench": cell([RNG.normal(size=(80 + 7 * i, 6)) for i in range(N)]),
        "class": LABELS.astype(float),
    },
    "struct with fields": {"dataset": {"X": SERIES, "Y": LABELS}},
}


@pytest.mark.parametrize("layout", list(V5_LAYOUTS))
def test_v5_layouts(tmp_path, layout):
    path = tmp_path / "MultipleUsers.mat"
    scipy.io.savemat(path, V5_LAYOUTS[layout])
    data = import_mat(path)
    assert data.X.shape[:2] == (N, 100)
    assert data.X.shape[2] == (6 if "wrench" in layout else 13)
    np.testing.assert_array_equal(data.digit, LABELS)
    if "time x channels" in layout and "wrench" not in layout:
        np.testing.assert_allclose(data.X, SERIES, atol=1e-6)


def test_one_variable_per_digit(tmp_path):
    path = tmp_path / "per_digit.mat"
    scipy.io.savemat(path, {f"digit{d}": SERIES[LABELS == d] for d in range(10)})
    data = import_mat(path)
    assert data.X.shape == (N, 100, 13)
    assert sorted(np.bincount(data.digit)) == [3] * 10


def write_v73(path, arrays: dict, cells: dict | None = None):
    """An HDF5 file laid out as MATLAB v7.3 writes one (column-major, cells as references)."""
    with h5py.File(path, "w", userblock_size=512) as handle:
        for name, value in arrays.items():
            handle.create_dataset(name, data=np.asarray(value).T).attrs["MATLAB_class"] = np.bytes_("double")
        refs = handle.create_group("#refs#")
        for name, items in (cells or {}).items():
            references = []
            for i, item in enumerate(items):
                refs.create_dataset(f"{name}_{i}", data=np.asarray(item).T)
                references.append(refs[f"{name}_{i}"].ref)
            handle.create_dataset(name, data=np.array(references, dtype=h5py.ref_dtype).reshape(-1, 1))
    with open(path, "r+b") as handle:  # MATLAB's text header in the user block
        handle.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Fri Dec 11 2026 HDF5 schema 1.00 .")


def test_v73_hdf5_arrays_and_cells(tmp_path):
    path = tmp_path / "MultipleUsers_Reversed.mat"
    write_v73(path, {"X": SERIES, "Y": LABELS.astype(float)})
    data = import_mat(path)
    np.testing.assert_allclose(data.X, SERIES, atol=1e-6)
    np.testing.assert_array_equal(data.digit, LABELS)
    assert data.variant == "reversed"
    path = tmp_path / "rotated_cells.mat"
    write_v73(path, {"labels": LABELS.astype(float) + 1}, cells={"series": list(SERIES)})
    data = import_mat(path)
    np.testing.assert_allclose(data.X, SERIES, atol=1e-6)
    np.testing.assert_array_equal(data.digit, (LABELS + 1) % 10)


def test_an_unknown_layout_lists_what_the_file_contains(tmp_path):
    path = tmp_path / "odd.mat"
    scipy.io.savemat(path, {"signals": RNG.normal(size=(N, 100, 5)), "who": "nobody"})
    with pytest.raises(MatImportError) as error:
        import_mat(path)
    message = str(error.value)
    assert "signals: float64 array (30, 100, 5)" in message and "who:" in message


def test_series_without_matching_labels(tmp_path):
    path = tmp_path / "nolabels.mat"
    scipy.io.savemat(path, {"X": SERIES, "Y": np.arange(N + 1)})
    with pytest.raises(MatImportError, match="series in X"):
        import_mat(path)


def test_import_mat_command(tmp_path, capsys):
    path = tmp_path / "SingleUser.mat"
    scipy.io.savemat(path, V5_LAYOUTS["cases x time x channels, labels 0-9"])
    assert main(["import-mat", str(path), "-o", str(tmp_path / "out")]) == 0
    assert "30 series (13 channels)" in capsys.readouterr().out
    with np.load(tmp_path / "out" / "dataset.npz") as data:
        assert data["X"].shape == (30, 100, 13)
    (tmp_path / "garbage.mat").write_bytes(b"not matlab")
    assert main(["import-mat", str(tmp_path / "garbage.mat"), "-o", str(tmp_path / "g.npz")]) == 2
    err = capsys.readouterr().err
    assert "not a readable MATLAB file" in err and err.count("\n") == 1


def learnable_series(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(series (n, 100, 13), labels): each digit a press with its own in-plane force pattern, plus noise."""
    rng = np.random.default_rng(seed)
    labels = np.arange(n) % 10
    s = np.linspace(0.0, 1.0, 100)
    series = rng.normal(0.0, 0.05, (n, 100, 13))
    for i, digit in enumerate(labels):
        direction = 2 * np.pi * digit / 10 + np.pi * s * (digit % 2)  # straight or curving strokes
        series[i, :, 7] += np.cos(direction)  # Fx
        series[i, :, 8] += np.sin(direction)  # Fy
        series[i, :, 9] -= 2.0  # Fz: the press
    return series, labels


def test_evaluate_runs_on_imported_recordings(tmp_path, capsys):
    """Recordings in .mat files → import-mat → evaluate --dataset: Table 2's networks, scored offline and
    on a second recording, without simulating anything."""
    for name, seed in (("DigitsUser1.mat", 1), ("DigitsUser2.mat", 2)):
        series, labels = learnable_series(60, seed)
        scipy.io.savemat(tmp_path / name, {"X": series, "Y": labels[:, None].astype(float)})
        assert main(["import-mat", str(tmp_path / name), "-o", str(tmp_path / name.removesuffix(".mat"))]) == 0
    out = tmp_path / "report"
    arguments = ["evaluate", "--dataset", str(tmp_path / "DigitsUser1"), "--epochs", "25", "-o", str(out)]
    assert main([*arguments, "--test", f"other writer={tmp_path / 'DigitsUser2'}"]) == 0
    report = (out / "report.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| ") and " %" in line]
    assert [row.split(" | ")[0] for row in rows] == [
        "| Multi-user",
        "| rev. aug. (paper)",
        "| rev. aug. (ours)",
        "| rot. aug. (paper)",
        "| rot. aug. (ours)",
    ]
    plain = [float(value) / 100 for value in re.findall(r"([\d.]+) %", rows[0])]
    assert len(plain) == 2 and min(plain) > 0.5  # offline and the other recording, far above chance (10 %)
    assert "other writer (60)" in report
    for figure in ("confusion.png", "tsne.png", "digit4.png"):
        assert figure in report and (out / figure).stat().st_size > 5000, figure
    assert main([*arguments, "--test", "no-equals-sign"]) == 2
    assert "NAME=DATASET" in capsys.readouterr().err


def paper_copies(series: np.ndarray, kind: str, reversal_signs=None) -> np.ndarray:
    """The augmented copies the published files add: Eq. (1) or Eq. (2) at ±90° on the wrench channels
    of raw series (torques copied as they are: the files' torques of copies are not known here)."""
    from digitact.service.recognition.augmentation import PAPER_REVERSAL_SIGNS, rotate_paper

    wrench = series[..., 7:]
    if kind == "reversed":
        copy = series[:, ::-1].copy()
        copy[..., 7:] = wrench[:, ::-1] * (PAPER_REVERSAL_SIGNS if reversal_signs is None else reversal_signs)
        return copy
    copies = []
    for angle in (90.0, -90.0):
        copy = series.copy()
        copy[..., 7:] = rotate_paper(wrench, angle)
        copies.append(copy)
    return np.concatenate(copies)


def test_a_reversed_file_tells_recordings_from_copies(tmp_path, capsys):
    # Raw series of 237 samples: the reversal must survive the resampling to 100, and with 83 cases the
    # labels' length, not nearness to 100, tells the case axis from the time axis.
    originals, labels = learnable_series(40, 3)
    raw = np.repeat(originals, 3, axis=1)[:, :237] + np.random.default_rng(4).normal(0, 0.01, (40, 237, 13))
    strays = np.random.default_rng(5).normal(size=(3, 237, 13))  # series with no partner
    series = np.concatenate([raw, paper_copies(raw, "reversed"), strays])
    path = tmp_path / "pHRI-DIGI-TACT_MultipleUsers_Reversed.mat"
    scipy.io.savemat(path, {"X": series, "Y": np.r_[labels, labels, [1, 2, 3]][:, None].astype(float)})
    data = import_mat(path)
    assert data.variant == "reversed"
    assert list(data.case_variant) == ["standard"] * 40 + ["reversed"] * 40 + ["reversed"] * 3
    assert "40 recorded series and their copies by the paper's Eq. (1)" in data.copies_summary
    assert "3 series matched nothing" in data.copies_summary
    # A reversal that keeps Mx's sign (ours) is found as well, and named.
    from digitact.service.recognition.augmentation import PHYSICAL_REVERSAL_SIGNS

    physical = np.concatenate([raw, paper_copies(raw, "reversed", PHYSICAL_REVERSAL_SIGNS)])
    scipy.io.savemat(path, {"X": physical, "Y": np.r_[labels, labels][:, None].astype(float)})
    data = import_mat(path)
    assert (data.case_variant[:40] == "standard").all() and (data.case_variant[40:] == "reversed").all()
    assert "keeping Mx" in data.copies_summary
    assert main(["import-mat", str(path), "-o", str(tmp_path / "rev")]) == 0
    assert "variants: 40 recorded series" in capsys.readouterr().out
    with np.load(tmp_path / "rev" / "dataset.npz") as saved:
        assert list(saved["variant"]) == ["standard"] * 40 + ["reversed"] * 40
        assert saved["reversed"].sum() == 40


def test_a_rotated_file_places_every_copy_in_any_order(tmp_path):
    originals, labels = learnable_series(30, 6)
    series = np.concatenate([originals, paper_copies(originals, "rotated")])
    truth = np.array(["standard"] * 30 + ["rot+90"] * 30 + ["rot-90"] * 30)
    order = np.random.default_rng(7).permutation(90)  # the file's order must not matter here
    path = tmp_path / "pHRI-DIGI-TACT_MultipleUsers_Rotated.mat"
    scipy.io.savemat(path, {"X": series[order], "Y": np.tile(labels, 3)[order][:, None].astype(float)})
    data = import_mat(path)
    assert list(data.case_variant) == list(truth[order])
    expected_angle = {"standard": 0.0, "rot+90": 90.0, "rot-90": -90.0}
    np.testing.assert_array_equal(data.case_angle_deg, [expected_angle[v] for v in truth[order]])
    assert "0 series matched nothing" in data.copies_summary


def test_a_rotated_file_without_copies_keeps_its_name(tmp_path):
    path = tmp_path / "SomethingRotated.mat"
    scipy.io.savemat(path, {"X": SERIES, "Y": LABELS[:, None].astype(float)})
    data = import_mat(path)
    assert (data.case_variant == "rotated").all() and np.isnan(data.case_angle_deg).all()
    assert data.copies_summary.startswith("0 recorded series")


def test_finding_copies_refuses_bad_input():
    from digitact.learning.augmented_copies import find_augmented_copies

    with pytest.raises(ValueError, match="file_variant must be 'reversed' or 'rotated'"):
        find_augmented_copies(np.zeros((3, 100, 6)), "standard")
    with pytest.raises(ValueError, match=r"W must be \(n, T, 6\) wrench series, got shape \(3, 100, 13\)"):
        find_augmented_copies(np.zeros((3, 100, 13)), "reversed")
