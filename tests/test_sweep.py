"""``tigrain sweep``: sweep files, run ids, refusals, and sweeps run on a local Dask cluster.

The first part needs no Taichi (parsing, expansion, planning, tables). The simulated tests
run the 40-grain quick scene for 3 cycles in worker processes (a local cluster of 2), never
Taichi in the test process itself:

* the quick preset gives 4 recordings and the table; a rerun skips them; a recording cut
  off (an interrupted run) is run again;
* a run that fails in the engine (a deposition given too little time to reach equilibrium)
  is reported with its error while the other completes;
* a sweep over an unknown key is refused before anything runs.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from apps import cli
from tigrain.errors import SceneError
from tigrain.sweep import (ROW_COLUMNS, SweepError, check_key, expand, format_rows,
                           load_sweep, plan, result_row, run_id, write_tables)

ROOT = Path(__file__).resolve().parent.parent
QUICK_SCENE = ROOT / "assets" / "scenes" / "quick.toml"
PRESETS = ROOT / "assets" / "sweeps"


@pytest.fixture(autouse=True)
def quiet_env(monkeypatch):
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")


def sweep_file(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    """A sweep file in ``tmp_path`` over a copy of the quick scene lying beside it."""
    shutil.copy(QUICK_SCENE, tmp_path / "quick.toml")
    path = tmp_path / name
    path.write_text('scene = "quick.toml"\n' + body, encoding="utf-8")
    return path


def rows_of(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------------------------
# Sweep files, ids and plans (no Taichi)
# ---------------------------------------------------------------------------------------------


def test_grid_times_runs_expands_in_file_order_with_readable_ids(tmp_path):
    path = sweep_file(tmp_path, """
[set]
"load.cycles" = 4
[grid]
"load.frequency" = [20.0, 40.0]
"load.dF" = [100, 150.5]
[[runs]]
id = "partial"
"sleeper.width_fraction" = 0.5
[[runs]]
"sleeper.width_fraction" = 1.0
seed = 3
""")
    sweep = load_sweep(path)
    assert sweep.name == "s" and sweep.fixed == {"load.cycles": 4}
    assert sweep.swept_keys == ["sleeper.width_fraction", "seed", "load.frequency", "load.dF"]
    runs = expand(sweep)
    assert [r for r, _ in runs] == [
        "partial_f20_dF100", "partial_f20_dF150.5", "partial_f40_dF100", "partial_f40_dF150.5",
        "wf1_seed3_f20_dF100", "wf1_seed3_f20_dF150.5", "wf1_seed3_f40_dF100",
        "wf1_seed3_f40_dF150.5"]
    assert runs[5][1] == {"sleeper.width_fraction": 1.0, "seed": 3, "load.frequency": 20.0,
                          "load.dF": 150.5}

    specs = plan(sweep, tmp_path / "out")
    assert len(specs) == 8 and all(s.state == "new" for s in specs)
    s = specs[5]
    assert s.path == tmp_path / "out" / "wf1_seed3_f20_dF150.5.rrd"
    assert s.log == tmp_path / "out" / "wf1_seed3_f20_dF150.5.log"
    assert (s.scene.load.frequency, s.scene.load.dF, s.scene.seed) == (20.0, 150.5, 3)
    assert s.scene.sleeper.width_fraction == 1.0 and s.scene.load.cycles == 4
    assert s.scene.name == "quick_wf1_seed3_f20_dF150.5"
    assert specs[0].scene.sleeper.width_fraction == 0.5
    # every row gets every swept key, at its resolved value (the base seed 7 where not set)
    assert specs[0].params == {"sleeper.width_fraction": 0.5, "seed": 7, "load.frequency": 20.0,
                               "load.dF": 100.0}
    assert not (tmp_path / "out").exists()  # planning writes nothing


def test_ids_depend_on_the_run_alone_so_a_growing_grid_keeps_them(tmp_path):
    small = load_sweep(sweep_file(tmp_path, '[grid]\n"load.dF" = [100.0, 200.0]\n', "a.toml"))
    big = load_sweep(sweep_file(tmp_path, '[grid]\n"load.dF" = [50.0, 100.0, 200.0]\n'
                                '"seed" = [1]\n', "b.toml"))
    assert [r for r, _ in expand(small)] == ["dF100", "dF200"]
    assert [r for r, _ in expand(big)] == ["dF50_seed1", "dF100_seed1", "dF200_seed1"]
    grown = load_sweep(sweep_file(tmp_path, '[grid]\n"load.dF" = [50.0, 100.0, 200.0]\n',
                                  "c.toml"))
    assert {"dF100", "dF200"} <= {r for r, _ in expand(grown)}
    assert run_id({"load.frequency": 30.0, "grains.r2_ratio": [0.25, 0.5],
                   "contact.sliding": "capped", "record.energy": True}) == \
        "f30_r2_ratio0.25-0.5_slidingcapped_energytrue"
    assert run_id({}) == "base" and run_id({}, "alone") == "alone"


def test_dotted_keys_and_nested_tables_mean_the_same(tmp_path):
    quoted = load_sweep(sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0]\n', "q.toml"))
    dotted = load_sweep(sweep_file(tmp_path, '[grid]\nload.frequency = [20.0]\n', "d.toml"))
    nested = load_sweep(sweep_file(tmp_path, '[grid.load]\nfrequency = [20.0]\n', "n.toml"))
    assert quoted.grid == dotted.grid == nested.grid == {"load.frequency": [20.0]}


@pytest.mark.parametrize("body, words", [
    ('[grid]\n"load.freq" = [20.0, 30.0]\n', ["load.freq", "unknown key", "frequency"]),
    ('[grid]\n"loads.dF" = [1.0]\n', ["loads.dF", "sections"]),
    ('[set]\n"load.dF" = 5.0\n[grid]\n"load.dF" = [1.0]\n', ["both fixed", "load.dF"]),
    ('[grid]\n"load.dF" = 100.0\n', ["non-empty list", "load.dF"]),
    ('[grid]\n"load.dF" = []\n', ["non-empty list"]),
    ('[grid]\n"load.dF" = [1.0, 1.0]\n', ["repeats a value"]),
    ('grid = 3\n', ["[grid] must be a table"]),
    ('[[runs]]\n"load.dF" = 1.0\n[[runs]]\n"load.dF" = 1.0\n', ["two runs get the id 'dF1'"]),
    ('[[runs]]\nid = "a b"\n', ["id = 'a b'"]),
    ('[[runs]]\n"load.frequency" = 20.0\n[grid]\n"load.frequency" = [30.0]\n',
     ["also swept in [grid]"]),
    ('cycles = 3\n', ["unknown key 'cycles'"]),
    ('[grid]\n"name" = ["a", "b"]\n', ["name", "unknown key"]),
])
def test_bad_sweep_files_are_refused_naming_the_problem(tmp_path, body, words):
    with pytest.raises(SweepError) as err:
        expand(load_sweep(sweep_file(tmp_path, body)))
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_missing_scene_and_files_are_refused(tmp_path):
    with pytest.raises(SweepError, match="not found"):
        load_sweep(tmp_path / "nope.toml")
    (tmp_path / "a.toml").write_text('[grid]\n"load.dF" = [1.0]\n')
    with pytest.raises(SweepError, match="no base scene"):
        load_sweep(tmp_path / "a.toml")
    (tmp_path / "b.toml").write_text('scene = "missing.toml"\n')
    with pytest.raises(SweepError, match="relative to the sweep file"):
        load_sweep(tmp_path / "b.toml")
    (tmp_path / "c.toml").write_text('scene = [1\n')
    with pytest.raises(SweepError, match="not valid TOML"):
        load_sweep(tmp_path / "c.toml")


def test_plan_validates_every_scene_and_the_overrides_of_every_run(tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0, -5.0]\n'))
    with pytest.raises(SweepError) as err:
        plan(sweep, tmp_path / "out")
    assert "run 'f-5'" in str(err.value) and "load.frequency" in str(err.value)

    sweep = load_sweep(sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0, 40.0]\n'))
    with pytest.raises(SweepError, match=r"--set load.frequency: 'load.frequency' is swept"):
        plan(sweep, tmp_path, ["load.frequency=30"])
    with pytest.raises(SweepError, match="load.dFF"):
        plan(sweep, tmp_path, ["load.dFF=30"])
    with pytest.raises(SweepError, match="load.dF"):
        plan(sweep, tmp_path, ["load.dF=-3"])
    with pytest.raises(SweepError, match="key=value"):
        plan(sweep, tmp_path, ["load.dF"])
    specs = plan(sweep, tmp_path, ["load.dF=120", "protocol.max_time=3"], cycles=2)
    assert all((s.scene.load.dF, s.scene.load.cycles, s.scene.protocol.max_time) == (120.0, 2, 3.0)
               for s in specs)
    assert [s.scene.name for s in specs] == ["quick_f20", "quick_f40"]
    assert plan(sweep, tmp_path, ["name=bed"])[0].scene.name == "bed_f20"

    cycled = load_sweep(sweep_file(tmp_path, '[grid]\n"load.cycles" = [2, 3]\n'))
    with pytest.raises(SweepError, match="--cycles: 'load.cycles' is swept"):
        plan(cycled, tmp_path, cycles=5)
    mixed = load_sweep(sweep_file(tmp_path, '[grid]\n"solver.precision" = ["f32", "f64"]\n'))
    with pytest.raises(SweepError, match="solver.precision"):
        plan(mixed, tmp_path)


def test_a_bad_base_scene_is_named(tmp_path):
    (tmp_path / "bed.toml").write_text("[load]\nfrequency = -1.0\n")
    (tmp_path / "s.toml").write_text('scene = "bed.toml"\n')
    with pytest.raises(SweepError, match=r"base scene .*bed.toml.*load.frequency"):
        plan(load_sweep(tmp_path / "s.toml"), tmp_path)


def test_a_finished_recording_must_hold_the_scene_asked_for(tmp_path, monkeypatch):
    from tigrain.scene import scene_to_flat
    from tigrain.sweep import Reader, check_recording

    (spec,) = plan(load_sweep(sweep_file(tmp_path, '[grid]\n"load.dF" = [120.0]\n')), tmp_path)
    spec.path.write_bytes(b"")
    recorded = scene_to_flat(spec.scene)

    class Recording:
        ok, stop_reason, scene = True, "completed", recorded

    # the static part decides; a finished run is then read whole for its readings
    read = Reader(static=lambda path: {"ok": Recording.ok, "stop_reason": Recording.stop_reason,
                                       "scene": Recording.scene},
                  readings=lambda path: {"B_m": 1.0})
    assert check_recording(spec, read) == ("finished", {"B_m": 1.0})
    assert check_recording(spec, read)[0] == "finished"
    Recording.scene = dict(recorded, **{"load.dF": 100.0})
    assert check_recording(spec, read)[0] == ("made with other values (load.dF: 100.0 recorded, "
                                        "120.0 asked)")
    # a key added to tigrain after the recording was made: the same run at its default only
    Recording.scene = {k: v for k, v in recorded.items() if k != "contact.mu"}
    assert check_recording(spec, read)[0] == "finished"  # contact.mu is at its default
    Recording.scene = {k: v for k, v in recorded.items() if k != "record.energy"}
    assert check_recording(spec, read)[0].startswith(  # quick.toml sets record.energy = true
        "made with other values (record.energy: None recorded, True asked)")
    Recording.ok, Recording.stop_reason = False, "interrupted (KeyboardInterrupt)"
    assert check_recording(spec, read)[0] == "not finished before (interrupted (KeyboardInterrupt))"


def test_batches_hold_runs_of_one_compile_key_and_cycle_count(tmp_path):
    from tigrain.sweep import batches

    path = sweep_file(tmp_path, """
[grid]
"load.dF" = [100.0, 150.0, 200.0]
[[runs]]
id = "short"
"load.cycles" = 3
[[runs]]
id = "long"
"load.cycles" = 4
[[runs]]
id = "capped"
"load.cycles" = 3
"contact.sliding" = "capped"
""")
    specs = plan(load_sweep(path), tmp_path / "out")
    groups = batches(specs, 2)
    assert sorted(len(g) for g in groups) == [1, 1, 1, 2, 2, 2]
    for g in groups:
        assert len({s.run_id.split("_")[0] for s in g}) == 1  # one entry of [[runs]] a batch
    assert [len(g) for g in batches(specs, 1)] == [1] * 9
    assert sorted(len(g) for g in batches(specs, 100)) == [3, 3, 3]


def test_check_key():
    check_key("load.dF")
    check_key("seed")
    check_key("name", allow_name=True)
    for bad in ("name", "load", "load.dF.x", "loads.dF", "load.df", ""):
        with pytest.raises(SceneError):
            check_key(bad)


def test_presets_plan_the_runs_they_document(tmp_path):
    quick = plan(load_sweep(PRESETS / "quick.toml"), tmp_path)
    assert [s.run_id for s in quick] == ["f20_dF100", "f20_dF150", "f40_dF100", "f40_dF150"]
    assert all(s.scene.grains.count == 40 for s in quick)

    table1 = plan(load_sweep(PRESETS / "table1.toml"), tmp_path)
    cases = {(s.scene.load.frequency, s.scene.load.dF) for s in table1}
    assert cases == {(f, d) for f in (20.0, 30.0, 40.0) for d in (500.0, 1000.0, 1500.0)}
    assert all((s.scene.load.F0, s.scene.load.cycles, s.scene.grains.count,
                s.scene.sleeper.width_fraction) == (500.0, 1000, 175, 0.5) for s in table1)

    accel = plan(load_sweep(PRESETS / "accel.toml"), tmp_path)
    assert len(accel) == 36
    assert {s.scene.sleeper.width_fraction for s in accel} == {0.5, 1.0}
    assert {s.scene.load.dF for s in accel} == {500.0 * k for k in range(1, 7)}
    assert {s.scene.load.frequency for s in accel} == {20.0, 30.0, 40.0}
    assert all((s.scene.grains.r_min, s.scene.grains.r_max) == (0.005, 0.010) for s in accel)
    assert accel[0].run_id == "partial_dF500_f20" and accel[-1].run_id == "full_dF3000_f40"
    for preset in PRESETS.glob("*.toml"):  # the format is documented at the top of each
        assert "Sweep file format" in preset.read_text()


def test_tables_keep_a_row_for_every_run(tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, '[grid]\n"load.dF" = [100.0, 150.0]\n'))
    a, b = plan(sweep, tmp_path)
    rows = [result_row(a, "completed", {"B_m": 2e-5, "se_B_hac_m": 1e-6, "acc_max_g": 0.8,
                                        "joint_F": 12.5, "joint_reject": True,
                                        "wall_time_s": 10.0}),
            result_row(b, "failed", None, error="SimulationError: blew up\nmore", wall_time_s=3.0)]
    assert list(rows[0]) == ["run_id", "load.dF", *ROW_COLUMNS[1:]]
    written = write_tables(rows, tmp_path)
    assert [p.name for p in written] == ["sweep.csv", "sweep.parquet"]
    got = rows_of(tmp_path / "sweep.csv")
    assert [r["run_id"] for r in got] == ["dF100", "dF150"]
    assert got[0]["load.dF"] == "100.0" and got[0]["status"] == "completed"
    assert got[1]["status"] == "failed" and got[1]["error"].startswith("SimulationError: blew up")
    assert got[1]["B_m"] == "" and got[1]["wall_time_s"] == "3.0"
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "sweep.parquet")
    assert table.num_rows == 2 and table.column("B_m").to_pylist() == [2e-5, None]
    text = format_rows(rows)
    assert "dF100" in text and "0.02" in text and "failed" in text and "yes" in text


def test_table1_preset_gets_the_paper_layout(tmp_path, capsys):
    from apps.sweep import _print_table1

    sweep = load_sweep(PRESETS / "table1.toml")
    rows = [result_row(s, "completed", {"frequency_hz": s.scene.load.frequency,
                                        "dF_N": s.scene.load.dF, "joint_F": 100.0 + k})
            for k, s in enumerate(plan(sweep, tmp_path))]
    _print_table1(sweep, rows)
    text = capsys.readouterr().out
    assert "Table 1 layout" in text and "621.57" in text and "685.42" in text
    _print_table1(load_sweep(PRESETS / "accel.toml"), rows)  # swept over more: no layout
    assert capsys.readouterr().out == ""


def test_planning_imports_no_taichi(tmp_path):
    code = ("import sys; from tigrain.sweep import load_sweep, plan; import apps.sweep; "
            "from analysis.readings import READER; "
            f"plan(load_sweep({str(PRESETS / 'table1.toml')!r}), {str(tmp_path)!r}, reader=READER); "
            "assert 'taichi' not in sys.modules, 'taichi imported'")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=120)


def test_unknown_key_is_refused_before_anything_runs(tmp_path, capsys):
    path = sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0, 40.0]\n'
                      '"load.amplitude" = [1.0]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "tigrain sweep: error:" in err and "load.amplitude" in err and "unknown key" in err
    assert not out.exists()
    # the same for a --set of an unknown key, and for one bad value among good runs
    good = sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0, 40.0]\n', "good.toml")
    assert cli.main(["sweep", str(good), "-o", str(out), "--set", "load.amplitude=3"]) == 2
    assert "load.amplitude" in capsys.readouterr().err
    bad = sweep_file(tmp_path, '[grid]\n"load.frequency" = [20.0, 0.0]\n', "bad.toml")
    assert cli.main(["sweep", str(bad), "-o", str(out)]) == 2
    assert "run 'f0'" in capsys.readouterr().err
    assert not out.exists()


def test_dry_run_lists_runs_and_runs_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["sweep", str(PRESETS / "quick.toml"), "-o", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "4 runs of quick.toml" in text and "f40_dF150" in text and "4 to run" in text
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# Sweeps that simulate (local Dask cluster of 2 worker processes)
# ---------------------------------------------------------------------------------------------


def test_quick_preset_on_two_workers_then_resume(tmp_path, capsys):
    out = tmp_path / "quick"
    args = ["sweep", str(PRESETS / "quick.toml"), "-o", str(out), "--workers", "2",
            "--cycles", "3", "--no-progress"]
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    ids = ["f20_dF100", "f20_dF150", "f40_dF100", "f40_dF150"]
    assert sorted(p.stem for p in out.glob("*.rrd")) == ids
    rows = rows_of(out / "sweep.csv")
    assert [r["run_id"] for r in rows] == ids
    assert all(r["status"] == "completed" and r["error"] == "" for r in rows)
    assert [r["load.frequency"] for r in rows] == ["20.0", "20.0", "40.0", "40.0"]
    assert all(r["n_cycles"] == "3" and float(r["B_m"]) > 0 and float(r["se_B_hac_m"]) >= 0
               and float(r["acc_max_g"]) > 0 and 0 < float(r["acc_harmonic_g"]) < float(r["acc_max_g"])
               and r["contact_loss_percent"] != ""
               and float(r["wall_time_s"]) > 0 for r in rows)
    assert all(r["setup_damped"] == "False" for r in rows)  # off: the scene asks for none
    assert all(r["granger_error"] for r in rows)  # 3 cycles: too few, and the row says why
    from tigrain.io.provenance import source_commit

    commit, modified = source_commit()  # the code that made the runs, in every row
    assert all((r["git_commit"], r["git_modified"]) == (commit, str(modified)) for r in rows)
    assert all(r["resumes"] == "0" for r in rows)
    import pyarrow.parquet as pq

    assert pq.read_table(out / "sweep.parquet").column("run_id").to_pylist() == ids
    assert "4 to run on a local Dask cluster of 2 workers" in text
    assert "f40_dF150" in text and "B (mm)" in text
    # The four runs of one bed share its set-up: one run made it, three took it.
    from analysis.io import load_run

    assert len(list((out / "setups").glob("setup-*.npz"))) == 1
    took = [r for r in ids if any(e.text.startswith("set-up shared")
                                  for e in load_run(out / f"{r}.rrd").log())]
    assert len(took) == 3

    # A rerun skips every finished run and rewrites the table from the recordings.
    stamps = {p.name: p.stat().st_mtime_ns for p in out.glob("*.rrd")}
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "4 finished (skipped), 0 to run" in text
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.rrd")} == stamps
    again = rows_of(out / "sweep.csv")
    assert [r["status"] for r in again] == ["skipped"] * 4
    assert [r["B_m"] for r in again] == [r["B_m"] for r in rows]

    # Other values for every run (--set) would run them all again: the plan says so.
    from analysis.readings import READER
    from tigrain.sweep import load_sweep, plan

    changed = plan(load_sweep(PRESETS / "quick.toml"), out, ["load.F0=160"], cycles=3,
                   reader=READER)
    assert all(s.state.startswith("made with other values (load.F0") for s in changed)

    # An interrupted run (its recording cut off before it closed) runs again, alone.
    victim = out / "f40_dF100.rrd"
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "3 finished (skipped), 1 to run" in text and "f40_dF100: runs again" in text
    final = rows_of(out / "sweep.csv")
    assert [r["status"] for r in final] == ["skipped", "skipped", "completed", "skipped"]
    assert final[2]["B_m"] == rows[2]["B_m"]  # the same scene and seed: the same run


def test_a_failing_run_is_reported_and_the_others_complete(tmp_path, capsys):
    # A deposition given 1 ms of simulated time cannot reach equilibrium: the engine stops it.
    path = sweep_file(tmp_path, """
[grid]
"load.frequency" = [40.0]
[[runs]]
id = "ok"
[[runs]]
id = "stuck"
"protocol.max_time" = 0.001
""")
    out = tmp_path / "out"
    code = cli.main(["sweep", str(path), "-o", str(out), "--workers", "2", "--cycles", "3"])
    captured = capsys.readouterr()
    assert code == 1
    rows = {r["run_id"]: r for r in rows_of(out / "sweep.csv")}
    assert rows["ok_f40"]["status"] == "completed" and float(rows["ok_f40"]["B_m"]) > 0
    stuck = rows["stuck_f40"]
    assert stuck["status"] == "failed" and stuck["B_m"] == ""
    assert "SimulationError" in stuck["error"] and "did not reach equilibrium" in stuck["error"]
    assert "1 of 2 runs failed" in captured.err and "stuck_f40: SimulationError" in captured.err
    assert "[sweep] failed" in captured.err and "[sweep] started  ok_f40" in captured.err
    log = (out / "stuck_f40.log").read_text()
    assert "Traceback" in log and "did not reach equilibrium" in log
    assert "(batch index 0, seed 7, dt 2e-06 s): deposition did not reach equilibrium" in log
    # which criterion failed: the speeds at the end, and how long all held against `hold`
    assert re.search(r"at the end: rms grain speed [-+.\de]+ m/s, limit 0\.002; fastest "
                     r"grain [-+.\de]+ m/s, limit 0\.05; all below their limits for at most "
                     r"0 ms at a time, protocol\.hold asks 5 ms\)", log)
    assert "[deposition]" in (out / "ok_f40.log").read_text()


def test_batched_runs_equal_runs_alone_and_a_failing_scene_leaves_the_others(tmp_path,
                                                                            capsys):
    """Four runs of one compile key as one batch on one worker: the two made to fail
    (their deposition given 1 ms) are reported, one after the other as each stops the
    batch, and the other two complete as a batch; their readings and cycle series are
    those of the same runs one a task."""
    from analysis.io import load_run

    body = """
[set]
"load.frequency" = 40.0
[grid]
"load.dF" = [100.0, 150.0]
[[runs]]
id = "ok"
"""
    stuck = '[[runs]]\nid = "stuck"\n"protocol.max_time" = 0.001\n'
    batched = sweep_file(tmp_path, body + stuck, "batched.toml")
    out_b = tmp_path / "batched"
    code = cli.main(["sweep", str(batched), "-o", str(out_b), "--workers", "1", "--batch", "4",
                     "--cycles", "3", "--no-progress"])
    captured = capsys.readouterr()
    assert code == 1
    assert "in 1 batch of up to 4" in captured.out
    rows = {r["run_id"]: r for r in rows_of(out_b / "sweep.csv")}
    for rid in ("stuck_dF100", "stuck_dF150"):
        assert rows[rid]["status"] == "failed" and "did not reach equilibrium" in rows[rid]["error"]
    ok_ids = ("ok_dF100", "ok_dF150")
    assert all(rows[r]["status"] == "completed" and float(rows[r]["B_m"]) > 0 for r in ok_ids)
    log = (out_b / "ok_dF100.log").read_text()
    assert "as one batch of 4" in log and "running again without it" in log
    assert "as one batch of 2" in log  # the two that were left, together again
    assert "Traceback" in (out_b / "stuck_dF150.log").read_text()

    alone = sweep_file(tmp_path, body, "alone.toml")
    out_a = tmp_path / "alone"
    assert cli.main(["sweep", str(alone), "-o", str(out_a), "--workers", "2", "--cycles", "3",
                     "--no-progress"]) == 0
    capsys.readouterr()
    rows_a = {r["run_id"]: r for r in rows_of(out_a / "sweep.csv")}
    for rid in ok_ids:
        for col in ("B_m", "se_B_hac_m", "acc_max_g", "contact_loss_percent", "n_cycles"):
            assert rows[rid][col] == rows_a[rid][col], (rid, col)
        run_b, run_a = load_run(out_b / f"{rid}.rrd"), load_run(out_a / f"{rid}.rrd")
        assert run_b.ok and run_a.ok
        for path in ("/sleeper/settlement", "/contacts/count"):
            for got, want in zip(run_b.series(path), run_a.series(path)):
                np.testing.assert_array_equal(got, want)
        for got, want in zip(run_b.cycle_series("/cycles/settlement"),
                             run_a.cycle_series("/cycles/settlement")):
            np.testing.assert_array_equal(got, want)


def test_serial_mode_reports_a_failure_without_dask(tmp_path):
    path = sweep_file(tmp_path, '[[runs]]\nid = "stuck"\n"protocol.max_time" = 0.001\n')
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", TIGRAIN_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "apps.cli", "sweep", str(path), "-o", str(out),
                           "--serial", "--cycles", "1"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "one after another in this process" in proc.stdout
    assert "[deposition]" in proc.stderr  # the run's own progress lines, echoed
    assert "stuck: SimulationError" in proc.stderr
    (row,) = rows_of(out / "sweep.csv")
    assert row["status"] == "failed" and "did not reach equilibrium" in row["error"]


def test_a_killed_run_resumes_from_its_checkpoint(tmp_path):
    """A sweep killed (SIGKILL) after a run's first checkpoint: the rerun continues that
    run from the checkpoint instead of starting it again, and completes it."""
    import signal
    import time

    path = sweep_file(tmp_path, '[[runs]]\nid = "long"\n"load.cycles" = 8\n'
                                '"record.checkpoint_cycles" = 2\n')
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", TIGRAIN_THREADS="1")
    cmd = [sys.executable, "-m", "apps.cli", "sweep", str(path), "-o", str(out), "--serial"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    ckpt = out / "long.ckpt.npz"
    deadline = time.monotonic() + 240
    while not ckpt.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert ckpt.exists(), "the run finished or failed before its first checkpoint"
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "resuming from its checkpoint" in (out / "long.log").read_text()
    (row,) = rows_of(out / "sweep.csv")
    assert row["status"] == "completed" and row["n_cycles"] == "8"
    assert row["resumes"] == "1"  # the row says the run was continued
    assert not ckpt.exists()
