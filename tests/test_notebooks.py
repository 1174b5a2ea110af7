"""The analysis notebooks (``analysis/notebooks/*.py``, jupytext percent format) run headless.

Each one is executed as a script (``runpy.run_path``) in smoke mode on the two quick
recordings of ``tests/recordings.py`` (one partially confined and too short for the Granger
tests, one fully confined at a Table 1 case), and must write its figures.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

import recordings

NOTEBOOKS = recordings.ROOT / "analysis" / "notebooks"

#: notebook -> figures it writes
FIGURES = {
    "settlement": ("settlement.png", "response_Acc.png"),
    "causality": ("filtre.png", "causality.png"),
    "acceleration": ("B_acceleration.png",),
    "fields": ("fields.png", "openings.png", "residual_displacement.png"),
}


@pytest.fixture(scope="module")
def runs_folder(tmp_path_factory) -> Path:
    recordings.recording(tmp_path_factory, *recordings.SHORT)
    recordings.recording(tmp_path_factory, *recordings.PAPER_CASE)
    return recordings.folder(tmp_path_factory)


def _execute(name: str, runs: Path, figures: Path, monkeypatch) -> dict:
    monkeypatch.setenv("TIGRAIN_RUNS", str(runs))
    monkeypatch.setenv("TIGRAIN_SMOKE", "1")
    monkeypatch.setenv("TIGRAIN_FIGURES", str(figures))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    for var in ("TIGRAIN_RUN", "TIGRAIN_LAGS", "TIGRAIN_N_MIN", "TIGRAIN_ACC"):
        monkeypatch.delenv(var, raising=False)
    return runpy.run_path(str(NOTEBOOKS / f"{name}.py"))


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_notebook_runs_in_smoke_mode_and_writes_its_figures(name, runs_folder, tmp_path, monkeypatch, capsys):
    ns = _execute(name, runs_folder, tmp_path, monkeypatch)
    for fig in FIGURES[name]:
        path = tmp_path / fig
        assert path.is_file() and path.read_bytes()[:4] == b"\x89PNG", fig
    out = capsys.readouterr().out
    if name == "causality":
        assert len(ns["missing"]) == 8  # only the 20 Hz / 0.5 kN case of Table 1 is present
        assert "missing paper cases" in out and "no causality reading" in out
    if name == "acceleration":
        assert [len(ns["groups"][k]) for k in (0.5, 1.0)] == [1, 1]
        assert "no transition fit" in out
    if name == "fields":
        assert ns["run"].path.name == "short.rrd"  # the partially confined run is mapped
        assert set(ns["maps"]) == {"coordination", "solid_fraction"}


def test_notebook_executes_as_a_notebook_through_a_kernel(runs_folder, tmp_path):
    """``jupytext --to notebook --execute`` on the settlement notebook, as the README says:
    a real Jupyter kernel runs its cells, the notebook gets their outputs and the figures
    are written."""
    import json
    import os
    import shutil
    import subprocess
    import sys

    src = tmp_path / "settlement.py"
    shutil.copyfile(NOTEBOOKS / "settlement.py", src)
    env = dict(os.environ, TIGRAIN_RUNS=str(runs_folder), TIGRAIN_SMOKE="1",
               TIGRAIN_FIGURES=str(tmp_path / "figures"), MPLBACKEND="Agg",
               OPENBLAS_NUM_THREADS="1",
               PATH=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))
    done = subprocess.run([sys.executable, "-m", "jupytext", "--to", "notebook", "--execute",
                           str(src)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    nb = json.loads((tmp_path / "settlement.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code and all(c.get("execution_count") for c in code)
    assert any(o.get("output_type") == "stream" for c in code for o in c.get("outputs", []))
    for fig in FIGURES["settlement"]:
        assert (tmp_path / "figures" / fig).read_bytes()[:4] == b"\x89PNG", fig


def test_notebook_without_recordings_says_so(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="no recordings in TIGRAIN_RUNS"):
        _execute("settlement", tmp_path / "empty", tmp_path, monkeypatch)


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_notebook_is_percent_format_with_a_markdown_header(name):
    import jupytext

    nb = jupytext.read(NOTEBOOKS / f"{name}.py")
    first = nb.cells[0]
    assert first.cell_type == "markdown" and "Reproduces the paper's" in first.source
    assert sum(c.cell_type == "code" for c in nb.cells) >= 3
    assert "TIGRAIN_SMOKE" in first.source and "TIGRAIN_RUNS" in first.source
