"""A set-up shared by the runs of one bed gives each run what its own set-up would have.

The first run of a key makes and stores the set-up; a run with another load restores it
and must record, to the bit, what that run records when it deposits and loads its bed
itself: the set-up's series, frames and messages, and every load cycle after it.
"""

from pathlib import Path

import pytest

from analysis.io import load_run
from test_determinism import assert_same_data
from tigrain.run import run_scene
from tigrain.scene import load_scene
from tigrain.protocol.checkpoint import read_extra, read_state, save_state
from tigrain.protocol.setups import SETUP_FREE_KEYS, setup_key, setup_path

ROOT = Path(__file__).resolve().parents[1]
SCENE = str(ROOT / "assets/scenes/quick.toml")
CYCLES = ("load.cycles=2",)


def scene(*changes):
    return load_scene(SCENE, [*CYCLES, *changes])


def test_the_key_ignores_the_load_cycles_keys_only():
    base = setup_key(scene())
    for same in (("load.dF=120",), ("load.frequency=40",), ("load.cycles=9",), ("name=x",),
                 ("load.form=sine",)):
        assert setup_key(scene(*same)) == base, same
    for other in (("seed=8",), ("load.F0=160",), ("sleeper.width_fraction=1.0",),
                  ("solver.dt=1e-6",), ("contact.mu=0.5",), ("record.deposition_frames=4",)):
        assert setup_key(scene(*other)) != base, other
    assert set(SETUP_FREE_KEYS) == {"name", "load.dF", "load.frequency", "load.form",
                                    "load.cycles"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run A makes the set-up; B (another load) takes it; B alone makes its own."""
    folder = tmp_path_factory.mktemp("setups")
    a, b = scene("load.dF=100"), scene("load.dF=140", "load.frequency=40", "name=other")
    made = run_scene(a, folder / "a.rrd", progress=False, setups=folder / "setups")
    stored = setup_path(folder / "setups", a)
    assert stored.is_file() and stored == setup_path(folder / "setups", b)
    reused = run_scene(b, folder / "b-shared.rrd", progress=False, setups=folder / "setups")
    alone = run_scene(b, folder / "b-alone.rrd", progress=False)
    return folder, made, reused, alone


def test_a_run_on_a_shared_set_up_records_what_it_records_alone(runs):
    folder, made, reused, alone = runs
    shared, own = load_run(folder / "b-shared.rrd"), load_run(folder / "b-alone.rrd")
    messages = [e.text for e in shared.log() if e.text.startswith("set-up shared")]
    assert len(messages) == 1 and "made_by=quick" in messages[0]
    assert_same_data(own, shared, setup_shared=True)
    assert reused.bed == alone.bed and reused.static == alone.static
    assert reused.wall_time["setup"] < alone.wall_time["setup"]
    # the load did act: A's other amplitude gave other cycles
    assert load_run(folder / "a.rrd").cycle_settlement[1].tolist() != \
        own.cycle_settlement[1].tolist()


def test_a_set_up_of_other_code_is_made_again(runs, tmp_path):
    folder, *_ = runs
    a = scene("load.dF=100")
    setups = tmp_path / "setups"
    setups.mkdir()
    path = setup_path(setups, a)
    stored = setup_path(folder / "setups", a)
    extra, arrays = read_extra(stored)
    meta, fields, params = read_state(stored)
    extra.pop("host")
    extra["setup"]["code"] = "0" * 40  # written by another version of the package
    save_state(path, fields, params, meta["host"], meta["compile_key"], meta["scenes"],
               extra, arrays)
    run_scene(a, tmp_path / "a.rrd", progress=False, setups=setups)
    assert not any(e.text.startswith("set-up shared") for e in load_run(tmp_path / "a.rrd").log())
    assert read_extra(path)[0]["setup"]["code"] != "0" * 40  # stored anew by this code


def test_tigrain_run_shares_set_ups_through_a_folder(tmp_path, capsys):
    from apps import cli

    base = ["run", SCENE, "--cycles", "1", "--setups", str(tmp_path / "setups")]
    assert cli.main([*base, "-o", str(tmp_path / "a.rrd")]) == 0
    assert "[set-up] stored as setup-" in capsys.readouterr().err
    assert cli.main([*base, "-o", str(tmp_path / "b.rrd"), "--set", "load.dF=130"]) == 0
    assert "[set-up] taken from setup-" in capsys.readouterr().err
    code = cli.main(["run", "--resume", str(tmp_path / "b.rrd"), "--setups", str(tmp_path)])
    assert code == 2 and "--setups" in capsys.readouterr().err


def test_paired_ensemble_beds_are_the_plain_runs_to_the_bit():
    """``benchmarks/ensemble.py --same-beds``: the beds set up once and tiled along the
    batch's scene axis for every variant give the first variant exactly what the same
    scenes give when they set up their own beds, and the other variant (another step)
    starts from the same bed (same first samples' heights, other results)."""
    import numpy as np

    from benchmarks import ensemble
    from tigrain.protocol.observers import SampleLog
    from tigrain.protocol.simulation import Simulation

    seeds = [1, 2]
    variants = [["solver.dt=2e-6"], ["solver.dt=1e-6"]]
    h, y1, _, _, damped = ensemble.run(SCENE, [], seeds, variants, 3, "loaded")
    assert damped == []
    scenes = [load_scene(SCENE, [f"seed={s}", "solver.dt=2e-6", "record.openings=false"])
              for s in seeds]
    log = SampleLog(len(scenes))
    sim = Simulation(scenes, observer=log)
    sim.setup()
    sim.load_cycles(3)
    plain = np.array([log.cycles(s)["settlement"] for s in range(len(seeds))])
    assert np.array_equal(h[0], plain)
    assert not np.array_equal(h[1], plain)
    assert np.abs(y1[1, :, 0] - y1[0, :, 0]).max() < 1e-8  # one bed, 1 % of a cycle on
