"""``digitact evaluate`` end to end at a tiny scale: every table cell and figure is produced, and the
Bi-LSTM vs CNN comparison on the writer not in training."""

import re

from digitact.cli import main


def test_evaluate_writes_the_papers_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["evaluate", "--scale", "tiny", "--workers", "2", "-o", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "## Table 1" in report and "## Table 2" in report
    assert "2 epochs, fast physics" in report  # the tiny scale's quasi-static contact keeps this test short
    assert re.search(r"\| Single-user \| F, M \| 30 \|", report)
    assert re.search(r"\| Multi-user \| F, M \| 30 \|", report)
    for name in ("rev. aug. (paper)", "rot. aug. (paper)", "rev. aug. (ours)", "rot. aug. (ours)"):
        assert f"Multi-user, {name}" in report
    table_rows = [
        line
        for line in report.splitlines()
        if line.startswith("| Multi-user, ") or line.startswith("| Single-user") or line.startswith("| Multi-user |")
    ]
    assert len(table_rows) == 6
    # The paper's figures beside ours, for reading the tables against it.
    assert "| *Multi-user, the paper* | F, M | 1500 | 99.77 % | 100 % | 92 % |" in report
    assert "| *Multi-user, rot. aug., the paper* | 4500 | 98.77 % | 100 % | — | 86 % | 81 % |" in report
    assert all("%" in row for row in table_rows)
    architectures = report.split("## Bi-LSTM vs CNN on writers not in training", 1)[1].split("## Figures")[0]
    rows = [line for line in architectures.splitlines() if line.startswith(("| Bi-LSTM |", "| CNN |"))]
    assert len(rows) == 2
    for row in rows:
        accuracies = [float(value) / 100 for value in re.findall(r"([\d.]+) %", row)]
        assert len(accuracies) == 3 and all(0 <= value <= 1 for value in accuracies), row
        assert re.search(r"\| [\d.]+ s \| [\d.]+ ms \|$", row), row
    assert re.search(r"of the 20 held-out digits right|both networks read \d+ of the 20", architectures)
    assert re.search(r"difference is (not )?clear \(exact McNemar test, p = [01]\.\d\d\)", architectures)
    matrix = report.split("## Across kinds of joint stream", 1)[1].split("## Figures")[0]
    assert "**writers not in training**" in matrix and "**unseen style (continental)**" in matrix
    for label in ("exact q, v", "noisy q, noisy v", "noisy q, no v", "all kinds"):
        assert matrix.count(f"| {label} |") == 2, label
    assert len(re.findall(r"\| all kinds \|( [\d.]+ % \(\d+\) \|){6}", matrix)) == 2
    for figure in ("confusion.png", "tsne.png", "digit4.png", "touch_paths.png"):
        assert (out / figure).stat().st_size > 5000, figure
    assert "wrote" in capsys.readouterr().out
