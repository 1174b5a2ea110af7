"""The examples (``examples/``) run as documented and give what they print."""

import runpy
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def example(name: str):
    return runpy.run_path(str(ROOT / "examples" / f"{name}.py"), run_name="example")


def test_simulation_example(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    cycles = example("simulation")["main"](2)
    assert list(cycles["n"]) == [1, 2] and np.all(np.isfinite(cycles["settlement"]))
    text = capsys.readouterr().out
    assert "bed: " in text and "cycle 2: settlement" in text


def test_batch_example_scenes_differ_only_in_their_load(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = example("batch")["main"](2)
    assert len(out) == 3
    # the same bed under other loads: other cycles
    assert out[0]["settlement"][-1] != out[1]["settlement"][-1]
    assert "quick_sine_f40" in capsys.readouterr().out


def test_observer_example_counts_openings(capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    obs = example("observer")["main"](2)
    assert obs.counts.sum() > 0 and len(obs.lowest) > 0
    assert "openings" in capsys.readouterr().out
