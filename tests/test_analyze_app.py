"""``tigrain analyze``: printed readings, CSV files, figures and user errors, on quick recordings.

The recordings come from ``tests/recordings.py`` (made once per session, shared with
``test_notebooks.py``). The figure helpers the app uses are checked here too.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import recordings
from apps import cli

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    return recordings.recording(tmp_path_factory, *recordings.SHORT)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    return recordings.recording(tmp_path_factory, *recordings.PAPER_CASE)


@pytest.fixture(autouse=True)
def headless(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG


def test_one_run_prints_fits_and_writes_summary_and_figures(short_run, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["analyze", str(short_run), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for expected in ("log law", "h = A + B ln n over cycles 1..5", "A = ", "B = ", "(classical)", "(HAC)",
                     "r2 = ", "peak |a| per cycle: median", "load-frequency amplitude: median",
                     "contact loss", "% of the permanent contacts"):
        assert expected in text, expected
    # Five cycles are too few for l = 1: the reason is printed instead of a reading.
    assert "causality     not computed" in text and "need at least 8 cycles" in text
    assert "Table 1" not in text
    from analysis.io import load_run
    from tigrain.io.provenance import describe

    assert f"   code          {describe(load_run(short_run).provenance)}\n" in text
    assert "   code          tigrain " in text  # the recording says what made it

    rows = _rows(out / "summary.csv")
    assert len(rows) == 1
    row = rows[0]
    assert float(row["frequency_hz"]) == 30.0 and float(row["width_fraction"]) == 0.5
    assert row["n_cycles"] == "5" and row["law_error"] == ""
    assert np.isfinite(float(row["B_m"])) and float(row["se_B_hac_m"]) > 0 and float(row["se_A_hac_m"]) > 0
    # the log law's columns carry their unit (m); no bare A, B or se_* is left
    assert {"A_m", "B_m", "se_A_m", "se_B_m", "se_A_hac_m", "se_B_hac_m"} <= set(row)
    assert not {"A", "B", "se_A", "se_B", "se_A_hac", "se_B_hac"} & set(row)
    assert float(row["acc_median_g"]) > 0 and float(row["acc_harmonic_g"]) > 0
    assert row["joint_F"] == "" and "too short" in row["granger_error"]
    assert not (out / "table1.csv").exists()
    assert _is_png(out / "short_settlement.png") and _is_png(out / "short_contacts.png")
    assert not (out / "B_acceleration.png").exists()


def test_two_runs_print_table_1_and_write_table1_csv(short_run, paper_run, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["analyze", str(short_run), str(paper_run), "-o", str(out), "--lags", "1"]) == 0
    text = capsys.readouterr().out
    # Both readings, each named, with F, df, critical value and decision.
    assert "joint, the paper's measure (H0: b = 0 and c = 0" in text
    assert "directional z -> h (H0: b = 0, z does not cause h" in text
    assert "df = 2, critical chi2_2(0.99) = 9.21" in text and "df = 1, critical chi2_1(0.99) = 6.635" in text
    assert "reject H0" in text
    assert "Table 1" in text and "chi2 (paper)" in text and "621.57" in text
    assert "paper cases covered: 1 of 9 (20 Hz/0.5 kN)" in text

    table = _rows(out / "table1.csv")
    assert [float(r["frequency_hz"]) for r in table] == [20.0, 30.0]  # sorted by f, then dF
    paper, short = table
    assert float(paper["dF_kN"]) == 0.5 and float(paper["paper_chi2"]) == 621.57
    assert paper["joint_F"] != "" and paper["directional_F"] != "" and paper["lags"] == "1"
    assert short["paper_chi2"] == "" and short["joint_F"] == ""
    assert len(_rows(out / "summary.csv")) == 2
    for name in ("short_settlement.png", "paper_case_contacts.png", "B_acceleration.png"):
        assert _is_png(out / name), name


def test_folder_argument_and_default_output_folder(short_run, tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    shutil.copy(short_run, runs / "a.rrd")
    assert cli.main(["analyze", str(runs), "--no-figures", "--n-min", "2"]) == 0
    assert "over cycles 2..5 (4 points, n >= 2)" in capsys.readouterr().out
    assert [r["n_used"] for r in _rows(runs / "analysis" / "summary.csv")] == ["4"]
    assert not list((runs / "analysis").glob("*.png"))


def test_run_without_cycles_is_reported_not_fatal(tmp_path, capsys):
    import tigrain
    from tigrain.io.recorder import Recorder

    path = tmp_path / "stopped.rrd"
    scene = {"name": "stopped", "load.frequency": 30.0, "load.dF": 100.0, "sleeper.width_fraction": 0.5}
    with Recorder(path, scene=scene, scene_toml="", version="0", schema_version=tigrain.SCHEMA_VERSION) as rec:
        t = np.linspace(-0.01, 0.02, 50)
        rec.log_series(t, {"/sleeper/settlement": np.maximum(t, 0.0) * 1e-3})
    assert cli.main(["analyze", str(path), "-o", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "log law       not fitted: no loading cycle recorded" in text
    assert "causality     not computed" in text
    row = _rows(tmp_path / "out" / "summary.csv")[0]
    assert row["n_cycles"] == "0" and row["B_m"] == "" and "no loading cycle" in row["law_error"]
    assert _is_png(tmp_path / "out" / "stopped_settlement.png")


def test_missing_file_is_a_user_error(tmp_path, capsys):
    assert cli.main(["analyze", str(tmp_path / "nope.rrd")]) == 2
    err = capsys.readouterr().err
    assert "tigrain analyze: error:" in err and "nope.rrd': no such file or folder" in err
    assert "Traceback" not in err


def test_empty_folder_is_a_user_error(tmp_path, capsys):
    assert cli.main(["analyze", str(tmp_path)]) == 2
    assert "holds no recordings (*.rrd)" in capsys.readouterr().err


def test_non_recording_file_exits_2_with_a_message(tmp_path):
    bad = tmp_path / "notes.rrd"
    bad.write_text("not a recording\n")
    # The `tigrain` entry point (apps.cli:main) in a fresh process.
    entry = "import sys; from apps.cli import main; sys.exit(main())"
    proc = subprocess.run([sys.executable, "-c", entry, "analyze", str(bad)], capture_output=True,
                          text=True, cwd=recordings.ROOT, env=dict(os.environ, MPLBACKEND="Agg"), timeout=120)
    assert proc.returncode == 2
    assert "tigrain analyze: error:" in proc.stderr and "is not a Rerun recording" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_option_values_exit_2(short_run, capsys):
    for option in (["--alpha", "2"], ["--lags", "0"], ["--n-min", "-1"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(["analyze", str(short_run), *option])
        assert exc.value.code == 2
    assert "argument --n-min: expected a number > 0" in capsys.readouterr().err


def test_B_acceleration_transition_on_synthetic_summaries(tmp_path):
    from analysis import figures
    from analysis.transition import TransitionFit, transition_fits
    from apps.analyze import _format_transition

    rng = np.random.default_rng(5)
    acc = np.linspace(0.4, 2.6, 12)
    B = np.where(acc < 1.4, 0.01 * acc, 0.014 + 0.2 * (acc - 1.4)) * 1e-3 + 1e-7 * rng.standard_normal(12)
    summaries = [{"acc_harmonic_g": a, "B_m": b, "se_B_hac_m": 2e-7, "width_fraction": 0.5} for a, b in zip(acc, B)]
    summaries += [{"acc_harmonic_g": a, "B_m": 0.02e-3 * a, "se_B_hac_m": 1e-7, "width_fraction": 1.0} for a in acc[:3]]
    fits = transition_fits(summaries)
    assert isinstance(fits[0.5], TransitionFit) and abs(fits[0.5].breakpoint - 1.4) < 0.05
    assert isinstance(fits[1.0], str) and "needs 4" in fits[1.0]
    assert "partially confined" in _format_transition(0.5, fits[0.5], "acc_harmonic_g")
    fig = figures.plot_B_acceleration(summaries, fits=fits)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(lab.startswith("hinge: a_c = 1.4") for lab in labels)
    assert any("no hinge fit" in lab for lab in labels)
    assert _is_png(Path(figures.save(fig, tmp_path / "B.png")))
    # the step model: levels either side of one threshold, drawn and printed
    steps = transition_fits(summaries, model="step")
    assert 1.4 < steps[0.5].threshold < 2.2 and steps[0.5].level_above > steps[0.5].level_below
    assert "needs 4" in steps[1.0]
    line = _format_transition(0.5, steps[0.5], "acc_harmonic_g")
    assert line.startswith("   partially confined") and "step at" in line
    fig = figures.plot_B_acceleration(summaries, fits=fits, steps=steps)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(lab.startswith("step: at ") for lab in labels)
    with pytest.raises(ValueError, match="model must be"):
        transition_fits(summaries, model="sigmoid")
    # transition.csv: a row a group and model, the reason where a fit could not run
    from apps.analyze import _transition_rows, _write_csv

    rows = _transition_rows(fits, steps, "acc_harmonic_g")
    assert [(r["width_fraction"], r["model"]) for r in rows] == [
        (0.5, "hinge"), (1.0, "hinge"), (0.5, "step"), (1.0, "step")]
    assert rows[0]["acc_c_g"] == fits[0.5].breakpoint and rows[0]["n_runs"] == 12
    assert rows[2]["gap_lo_g"] == steps[0.5].gap[0] and rows[2]["n_below"] == steps[0.5].n_below
    assert "needs 4" in rows[1]["error"] and "acc_c_g" not in rows[3]
    assert rows[0]["slope_above_m_per_g"] == fits[0.5].slope_above
    assert rows[0]["value_at_c_m"] == fits[0.5].value and rows[0]["wrss_m2"] == fits[0.5].wrss
    assert rows[2]["level_below_m"] == steps[0.5].level_below
    assert rows[2]["se_above_m"] == steps[0.5].se_above
    _write_csv(tmp_path / "transition.csv", rows)
    with open(tmp_path / "transition.csv", encoding="utf-8") as fh:
        back = list(csv.DictReader(fh))
    assert len(back) == 4 and float(back[2]["acc_c_g"]) == pytest.approx(steps[0.5].threshold)


def test_model_estimates_from_granger_match_a_least_squares_refit(paper_run):
    from analysis.causality import granger, model_estimates
    from analysis.io import load_run
    from analysis.summary import paired_cycles

    n, h, z = paired_cycles(load_run(paper_run))
    result = granger(h, z, 1, first_cycle=int(n[0]))
    from_result = model_estimates(h, z, 1, result=result)
    refit = model_estimates(h, z, 1, first_cycle=int(n[0]))
    np.testing.assert_array_equal(from_result["cycles"], refit["cycles"])
    for key in ("h_in", "z_in", "h_1", "z_1", "h_2", "z_2"):
        scale = np.abs(refit[key.replace("_1", "_in").replace("_2", "_in")]).max()
        np.testing.assert_allclose(from_result[key], refit[key], rtol=0, atol=1e-9 * scale, err_msg=key)


def test_analysis_imports_no_taichi():
    code = ("import sys, analysis.figures, analysis.fields, analysis.io, analysis.summary, "
            "analysis.transition, apps.analyze; "
            "sys.exit(1 if 'taichi' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], cwd=recordings.ROOT, timeout=120).returncode == 0
