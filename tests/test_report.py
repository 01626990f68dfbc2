"""Results pages: a table3 output folder written as a page with its provenance, the index rebuilt
from the pages' rows, and the README's block replaced between its markers."""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pandas as pd
import pytest

from experiments import metrics, report
from experiments.table3 import write_outputs

ROWS = 12


def _table3_folder(path, *, method="fit", seed=0):
    """A table3 output folder from made-up estimates (write_outputs is table3's own writer)."""
    rng = np.random.default_rng(3)
    true_r = rng.uniform(5.0, 20.0, ROWS)
    true_a = rng.uniform(0.0, 180.0, ROWS)
    matched = np.arange(ROWS) % 4 != 0
    est_r = np.where(matched, true_r + rng.normal(-0.3, 0.2, ROWS), np.nan)
    est_a = np.where(matched, true_a + rng.normal(2.0, 5.0, ROWS), np.nan)
    df = pd.DataFrame(
        {
            "case": ["e"] * ROWS,
            "target": [f"t{i}" for i in range(ROWS)],
            "kind": ["person", "drone", "car"] * (ROWS // 3),
            "true_range_m": true_r,
            "true_angle_deg": true_a,
            "true_measurable_range_m": true_r - 0.1,
            "true_measurable_angle_deg": true_a,
            "est_range_m": est_r,
            "est_angle_deg": est_a,
            "matched": matched,
            "deflection": np.full(ROWS, 10.0),
            "p_detect": np.full(ROWS, 0.9),
            "range_lo": est_r - 0.5,
            "range_hi": est_r + 0.5,
            "angle_lo": est_a - 8.0,
            "angle_hi": est_a + 8.0,
        }
    )
    cases = pd.DataFrame(
        {"case": ["e"], "targets": [ROWS], "detections": [9], "missed": [3]}
        | {"false_alarms": [2], "gospa": [7.5]}
    )
    dets = pd.DataFrame({"case": ["e"], "target": ["t1"], "range_m": [1.0], "angle_deg": [2.0]})
    write_outputs(
        path,
        df,
        cases,
        dets,
        method=method,
        source="map",
        seed=seed,
        text_car=False,
        background=False,
        glint=[0.035, 0.035],
        leakage="coherent",
        match="measurable",
    )
    return df


def test_page_carries_provenance_and_the_runs_own_numbers(tmp_path, capsys):
    df = _table3_folder(tmp_path / "run")
    capsys.readouterr()
    rep = tmp_path / "results"
    command = ["rotsim", "table3", "--method", "fit", "--out", "run dir"]
    page = report.write_table3_report(tmp_path / "run", rep, command=command, wall_s=754.2)
    text = page.read_text()
    assert page.name == "table3-fit-map.md"
    assert "`rotsim table3 --method fit --out 'run dir'`" in text
    assert "wall time: 12 min 34 s" in text
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert f"commit: `{head.stdout.strip()}`" in text
    assert re.search(r"date: \d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", text)
    # the statistics are the run's: bias and SD of the matched range errors (eqs. 19-23)
    m = df[df["matched"]]
    s = metrics.bland_altman(m["true_range_m"].to_numpy(), m["est_range_m"].to_numpy())
    row = next(line for line in text.splitlines() if line.startswith("| Range: rotsim vs Table"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[2]) == pytest.approx(s["Bias"], rel=1e-3)
    assert float(cells[3]) == pytest.approx(s["SD"], rel=1e-3)
    # 90% intervals: every matched range interval is +-0.5 m about an estimate 0.3 +- 0.2 m off
    inside = np.abs(m["est_range_m"] - m["true_measurable_range_m"]) <= 0.5
    assert f"range: {int(inside.sum())} of {len(m)}" in text
    for f in report.FIGURES:
        assert (rep / "table3-fit-map" / f).is_file() and f"table3-fit-map/{f}" in text
    row_json = json.loads((rep / "table3-fit-map.json").read_text())
    assert row_json["row"]["matched"] == f"{len(m)} / {ROWS}"
    assert row_json["run"]["command"] == report.run_info(command, 0.0)["command"]


def test_index_has_one_row_per_page_in_method_order_and_reruns_replace(tmp_path, capsys):
    rep = tmp_path / "results"
    for method in ("posterior", "fit"):
        _table3_folder(tmp_path / method, method=method)
        report.write_table3_report(tmp_path / method, rep, command=["x"], wall_s=1.0)
    report.write_table3_report(tmp_path / "fit", rep, command=["y"], wall_s=2.0)
    capsys.readouterr()
    index = (rep / "index.md").read_text()
    rows = [line for line in index.splitlines() if line.startswith("| [")]
    assert [r.split("]")[0] for r in rows] == ["| [fit", "| [posterior"]
    assert "| paper (real data) |" in index
    assert "table3-fit-map\ntable3-posterior-map" in index  # the hidden toctree


def test_readme_block_replaced_between_markers_only(tmp_path, capsys):
    rep = tmp_path / "docs" / "results"
    _table3_folder(tmp_path / "run")
    report.write_table3_report(tmp_path / "run", rep, command=["x"], wall_s=1.0)
    capsys.readouterr()
    readme = tmp_path / "README.md"
    before, after = "# title\n\ntext before\n", "\ntext after\n"
    readme.write_text(before + report.README_BEGIN + "\nold table\n" + report.README_END + after)
    report.update_readme(readme, rep)
    text = readme.read_text()
    assert text.startswith(before) and text.endswith(report.README_END + after)
    assert "old table" not in text and "](docs/results/table3-fit-map.md)" in text
    once = text
    report.update_readme(readme, rep)
    assert readme.read_text() == once


def test_readme_without_markers_is_refused_and_left_alone(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# no block\n")
    with pytest.raises(ValueError, match="has no results block"):
        report.update_readme(readme, tmp_path)
    assert readme.read_text() == "# no block\n"


def test_a_folder_without_a_summary_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a rotsim table3 output folder"):
        report.write_table3_report(tmp_path, tmp_path / "r", command=["x"], wall_s=1.0)
    assert not (tmp_path / "r").exists()


def test_table3_report_flag_writes_the_page_of_the_command_as_typed(tmp_path, monkeypatch, capsys):
    import experiments.table3
    from experiments.cli import main

    calls = []

    def fake_run(out, **options):  # the run's own output folder, without simulating
        calls.append(options)
        _table3_folder(out, method=options["method"])

    monkeypatch.setattr(experiments.table3, "run", fake_run)
    argv = ["table3", "--method", "fit", "--cases", "e", "--out", str(tmp_path / "t3")]
    assert main([*argv, "--report", str(tmp_path / "results"), "--quiet"]) == 0
    assert calls and calls[0]["cases"] == ["e"]
    page = tmp_path / "results" / "table3-fit-map-cases-e.md"
    assert f"results page: {page}" in capsys.readouterr().out
    assert "- command: `rotsim table3 --method fit --cases e --out " in page.read_text()


def test_a_seeds_run_s_page_is_its_first_seed_s_with_the_seeds_table(tmp_path, capsys):
    """``rotsim table3 --seeds N`` writes seed<S>/ folders and seeds.json: the page holds the
    first seed's tables and the seeds' mean and spread of each statistic beside the paper's."""
    from experiments.table3 import seeds_summary

    run = tmp_path / "run"
    for s in (0, 1):
        _table3_folder(run / f"seed{s}", seed=s)
    summaries = [json.loads((run / f"seed{s}" / "summary.json").read_text()) for s in (0, 1)]
    agg = seeds_summary(summaries)
    (run / "seeds.json").write_text(json.dumps(agg))
    capsys.readouterr()
    page = report.write_table3_report(run, tmp_path / "results", command=["rotsim"], wall_s=1.0)
    text = page.read_text()
    assert page.name == "table3-fit-map.md"
    assert "## 2 seeds (0, 1)" in text and "## Statistics (seed 0)" in text
    row = next(line for line in text.splitlines() if line.startswith("| Range Bias"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(agg["table3"]["Range"]["Bias"]["mean"], rel=1e-3)
    assert float(cells[5]) == pytest.approx(-0.4143)  # the paper's
    assert "2 seeds (this row: seed 0)" in text
    with pytest.raises(FileNotFoundError, match="holds no summary.json"):
        (run / "seed0" / "summary.json").unlink()
        report.write_table3_report(run, tmp_path / "results", command=["rotsim"], wall_s=1.0)
