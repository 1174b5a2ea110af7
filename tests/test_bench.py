"""``tigrain bench --json``: the records' keys and values are what the issues name.

Speed itself is never asserted here (shared machines are noisy; ``docs/performance.md``
quotes medians); this checks that the command measures what it says: the settled case
timed on one core, and the defaults' speed-against-error point against its reference.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "assets" / "scenes" / "quick.toml"
KEYS = {"case", "n_grains", "n_scenes", "workers", "dt", "integrator", "steps_per_s",
        "grain_steps_per_s", "peak_rss_mb"}


def bench(tmp_path, *args):
    env = dict(os.environ, TIGRAIN_CACHE=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-m", "apps.cli", "bench", "--json", *args],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)  # stdout holds the JSON alone


def test_settled_case_record(tmp_path):
    (rec,) = bench(tmp_path, "--case", "settled-175", "--workers", "1", "--steps", "200",
                   "--repeats", "2", "--scene", str(QUICK))
    assert KEYS <= rec.keys()
    assert rec["case"] == "settled-175" and rec["n_grains"] == 40
    assert (rec["n_scenes"], rec["workers"], rec["integrator"]) == (1, 1, "verlet")
    assert rec["grain_steps_per_s"] == rec["steps_per_s"] * 40
    assert rec["grain_steps_per_s_min"] <= rec["grain_steps_per_s"] <= rec[
        "grain_steps_per_s_max"]
    assert rec["peak_rss_mb"] > 10
    from tigrain.io.provenance import source_commit

    assert (rec["git_commit"], rec["git_modified"]) == source_commit()  # the code measured
    # the machine's noise over the timed segments (Linux: /proc/stat, the load average);
    # None where the system does not count them (test_machine_noise covers the arithmetic)
    steal, load = rec["steal_percent"], rec["load_average"]
    assert steal is None or 0.0 <= steal <= 100.0
    assert load is None or load >= 0.0


def test_machine_noise(tmp_path, monkeypatch):
    import tigrain.bench as tb

    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 800 10 0 0 40 0 0\ncpu0 50 0 25 400 5 0 0 20 0 0\n")
    assert tb._cpu_ticks(str(stat)) == (40, 1000)
    stat.write_text("cpu  100 0 50\n")  # a kernel that gives fewer counters
    assert tb._cpu_ticks(str(stat)) is None
    assert tb._cpu_ticks(str(tmp_path / "absent")) is None
    monkeypatch.setattr(tb, "_cpu_ticks", lambda: (70, 1400))
    assert tb.machine_noise((40, 1000), 1.5) == {"steal_percent": 7.5, "load_average": 1.5}
    # counters that did not move, or none at the start: no figure rather than a made-up one
    assert tb.machine_noise((70, 1400), None)["steal_percent"] is None
    assert tb.machine_noise(None, 0.2) == {"steal_percent": None, "load_average": 0.2}


def test_speed_error_record_of_the_defaults(tmp_path):
    (rec,) = bench(tmp_path, "--case", "speed-error", "--error-cycles", "3")
    assert KEYS <= rec.keys()
    assert rec["case"] == "speed-error-defaults" and rec["cycles"] == 3
    # the defaults' step is the scene's (2e-6 s rounded to whole steps a sample), the
    # reference's 8 times smaller, and the reference takes longer
    assert abs(rec["dt"] - 2e-6) < 0.01 * 2e-6
    assert abs(rec["reference_dt"] - 2.5e-7) < 0.01 * 2.5e-7
    assert rec["reference_wall_s"] > rec["wall_s"]
    for key in ("settlement_error", "B_error", "permanent_error"):
        assert 0.0 <= rec[key] < 10.0, key  # finite, and not a different bed


def test_scale_record_names_its_schedule_and_threads(tmp_path):
    """Two copies of the small bed side by side on the grain-parallel schedule, two
    threads: the record says so, and the tiled bed is in contact."""
    (rec,) = bench(tmp_path, "--case", "scale", "--grains", "80", "--steps", "100",
                   "--repeats", "2", "--threads", "2", "--scene", str(QUICK),
                   "--set", "solver.schedule=grain")
    assert KEYS <= rec.keys()
    assert (rec["case"], rec["n_grains"], rec["schedule"], rec["threads"], rec["arch"]) == (
        "scale-80", 80, "grain", 2, "x64")
    assert rec["contacts"] > 80  # a settled bed: more contacts than grains
    assert rec["grain_steps_per_s_min"] <= rec["grain_steps_per_s"] <= rec[
        "grain_steps_per_s_max"]


def test_lammps_reference_offsets_each_outline_by_its_rounding():
    """``benchmarks/lammps_reference.py`` gives LAMMPS each hexagon moved inwards by the
    rounding radius, so that the rounded outline is the grain's: every offset edge is
    parallel to the grain's edge, ``r`` inside it."""
    import numpy as np

    from benchmarks import lammps_reference

    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        # a convex CCW hexagon: an ellipse's points at sorted random angles
        ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, 6))
        a, b = rng.uniform(2e-3, 6e-3, 2)
        poly = np.c_[a * np.cos(ang), b * np.sin(ang)]
        if np.min(np.diff(np.r_[ang, ang[0] + 2.0 * np.pi])) < 0.2:
            continue  # (nearly coincident vertices)
        r = 5e-6
        inner = lammps_reference.inward_offset(poly.copy(), r)
        for k in range(6):
            e = poly[(k + 1) % 6] - poly[k]
            n_in = np.array([-e[1], e[0]]) / np.linalg.norm(e)  # inward normal (CCW)
            for end in (inner[k], inner[(k + 1) % 6]):
                assert (end - poly[k]) @ n_in == pytest.approx(r, rel=1e-6)
        checked += 1
    assert checked >= 10


def test_lammps_reference_times_tigrain_inside_the_lammps_window_only():
    """``--together``: tigrain's rate comes from its segments lying wholly inside LAMMPS's
    timed window; a segment that starts before or ends after it does not count."""
    from benchmarks import lammps_reference

    out = "\n".join(["[Taichi] version ...", "READY",
                     "SEG 9.5 10.5 1000",  # starts before the window
                     "SEG 10.5 11.0 1000", "SEG 11.0 12.0 1000",  # inside: 2000 in 1.5 s
                     "SEG 12.0 13.5 1000"])  # ends after it
    assert lammps_reference.rate_inside(out, 10.0, 13.0) == pytest.approx(2000 / 1.5)
    with pytest.raises(SystemExit, match="no tigrain segment"):
        lammps_reference.rate_inside(out, 10.6, 10.9)


def test_settlement_bursts_reads_a_staircase():
    """``benchmarks/settlement_bursts.py`` on a staircase of known steps: two bursts of 3 mm
    in 3 cycles each over a creep of 0.01 mm a cycle."""
    from benchmarks.settlement_bursts import bursts

    step = np.full(99, 0.01)
    step[[10, 11, 12, 60, 61, 62]] = 1.0
    h = np.concatenate([[0.0], np.cumsum(step)])
    b = bursts(h, rate_mm=0.05, window=20)
    assert b["final_mm"] == pytest.approx(6.0 + 93 * 0.01)
    assert b["fast_cycles"] == 6
    assert b["fast_share"] == pytest.approx(6.0 / b["final_mm"])
    assert b["max_rise_mm"] == pytest.approx(3.0 + 17 * 0.01)
    with pytest.raises(ValueError, match="no increments"):
        bursts(h[:1], 0.05, 20)


def test_map_explains_finds_the_variable_that_sets_b():
    """``benchmarks/map_explains.py`` on a map whose B is set by the peak load alone (a
    step at 2 kN) while the acceleration rises with frequency inside each load: the load's
    step fits exactly and predicts a bed left out exactly; the acceleration's does not."""
    from benchmarks.map_explains import scores

    rows = []
    for seed in (1, 2, 3):
        for dF in (500.0, 1000.0, 1500.0, 2000.0, 2500.0):
            for k, f in enumerate((20.0, 30.0, 40.0)):
                load = 500.0 + dF
                rows.append({"B": 1e-3 * (3.0 if load >= 2000.0 else 0.5) + 1e-6 * seed,
                             "acc": 1e-4 * dF * (1 + k), "load": load, "seed": seed,
                             "width_fraction": 0.5})
    by_model = {t["model"]: t for t in scores(rows)}
    assert by_model["peak load"]["r2"] > 0.999 and by_model["peak load"]["cv_rms_mm"] < 0.01
    assert "step at 1.75 kN: 0.50 / 3.00 mm" in by_model["peak load"]["fit"]
    assert by_model["acceleration"]["r2"] < 0.9 and by_model["acceleration"]["cv_rms_mm"] > 0.3
    assert by_model["both"]["r2"] >= by_model["peak load"]["r2"] - 1e-12
    assert by_model["both"]["aic"] > by_model["peak load"]["aic"]  # two parameters for nothing
