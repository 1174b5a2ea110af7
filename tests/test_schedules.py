"""The grain-parallel schedule drives the same physics as the scene-serial one.

Both schedules call one set of ``ti.func`` physics; the grain schedule launches a kernel
a stage, each a parallel loop over (scene, grain), and scatters contact forces with
atomic adds. A batch of loaded beds large enough to spread over the thread pool (more
than 1024 (scene, grain) iterations) must follow the scene-serial trajectories to
round-off, and a run that blows up must stop with the same kind of error.
"""

from pathlib import Path

import numpy as np
import pytest

from conftest import two_grain_scene
from tigrain.errors import SimulationError
from tigrain.scene import compile_key, load_scene
from tigrain.protocol.observers import Observer
from tigrain.protocol.simulation import Simulation, schedule_for

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "assets" / "scenes" / "quick.toml"
N_SCENES = 48  # x 40 grains: 1920 iterations a stage, over every thread of the pool
SEGMENTS, STEPS = 3, 700
ENERGY = ["record.energy=true"]  # the energy sums are gathered with atomic adds too


@pytest.fixture(scope="module")
def loaded_bed():
    """quick.toml's bed deposited, with its sleeper placed: engine state and height."""
    sim = Simulation(load_scene(QUICK, ENERGY))
    sim.deposit()
    sim.place_sleeper()
    return sim.engine.state_arrays(), sim.snapshot(0).sleeper_y


class Openings(Observer):
    """Collects each scene's contact openings as the engine hands them over."""

    def __init__(self):
        self.by_scene = {}

    def on_openings(self, s, t, pos, pairs):
        self.by_scene.setdefault(s, []).extend(
            (float(a), tuple(p), tuple(q)) for a, p, q in zip(t, pos, pairs.tolist()))


def batch(schedule, start, sleeper_y):
    """N_SCENES copies of the bed under cyclic loads of different amplitudes."""
    scenes = [load_scene(QUICK, [*ENERGY, f"solver.schedule={schedule}",
                                 f"load.dF={400 + 25 * s}"])
              for s in range(N_SCENES)]
    sim = Simulation(scenes, observer=Openings())
    e = sim.engine  # (one-slot placeholders of features that are off stay one slot)
    sim.engine.restore_arrays({k: np.repeat(v, N_SCENES, axis=0)
                               if getattr(e, k).shape[0] == N_SCENES else v
                               for k, v in start.items()})
    for s in range(N_SCENES):
        sim.set_sleeper(s, sleeper_y, load="cyclic")
    samples = [sim.step(STEPS) for _ in range(SEGMENTS)]
    counts = sim.engine.event_count.to_numpy()
    sim._emit_openings()  # what a recorded run does at each frame (clears the buffers)
    return sim, samples, counts


@pytest.fixture(scope="module")
def both(loaded_bed):
    return {sched: batch(sched, *loaded_bed) for sched in ("scene", "grain")}


def test_grain_schedule_follows_the_scene_schedule(both):
    (ref, ref_samples, ref_ev), (par, par_samples, par_ev) = both["scene"], both["grain"]
    assert ref.layout.schedule == "scene" and par.layout.schedule == "grain"
    moved = []
    for s in range(N_SCENES):
        a, b = ref.snapshot(s), par.snapshot(s)
        # round-off of differently ordered force sums, grown over 2100 steps of a bed
        assert np.abs(a.pos - b.pos).max() < 1e-10, s
        assert np.abs(a.angle - b.angle).max() < 1e-8, s
        assert abs(a.sleeper_y - b.sleeper_y) < 1e-11, s
        assert a.time == b.time
        assert sorted(map(tuple, a.contact_pairs.tolist())) == sorted(
            map(tuple, b.contact_pairs.tolist())), s
        for seg in range(SEGMENTS):
            x, y = ref_samples[seg][s], par_samples[seg][s]
            for name in ("contacts", "boundary_contacts", "permanent", "time"):
                assert x[name] == y[name], (s, seg, name)
            for name in ("sleeper_y", "sleeper_v", "kinetic", "depth_max", "work_load",
                         "dissipated_viscous", "dissipated_friction", "contact_residual",
                         "elastic", "potential"):
                assert y[name] == pytest.approx(x[name], rel=1e-6, abs=1e-12), (s, name)
            assert abs(x["work_load"]) > 1e-4  # the load did work
        moved.append(a.sleeper_y)
    # the loads differ, so the scenes do: nothing was shared between them
    assert len(set(np.round(moved, 12))) == N_SCENES
    # the openings of each scene: time and pair exactly, the point to round-off (their
    # order within one step is the threads')
    assert np.array_equal(ref_ev, par_ev) and ref_ev.sum() > 0
    got_ref, got_par = ref.observer.by_scene, par.observer.by_scene
    assert sorted(got_ref) == sorted(got_par) and len(got_ref) > N_SCENES // 2
    for s in got_ref:
        a, b = (sorted(g[s], key=lambda e: (e[0], e[2])) for g in (got_ref, got_par))
        assert len(a) == ref_ev[s]
        assert [(t, q) for t, _, q in a] == [(t, q) for t, _, q in b], s
        assert np.abs(np.array([p for _, p, _ in a]) - np.array([p for _, p, _ in b])).max() < 1e-9
    assert np.array_equal(ref.engine.rebuilds.to_numpy(), par.engine.rebuilds.to_numpy())


def test_schedule_is_a_compile_time_key_and_auto_picks_by_arch():
    a = load_scene(QUICK, ["solver.schedule=scene"])
    b = load_scene(QUICK, ["solver.schedule=grain"])
    assert compile_key(a) != compile_key(b)
    assert schedule_for("auto", "cpu") == "scene"
    assert schedule_for("auto", "cuda") == "grain"
    assert schedule_for("grain", "cpu") == "grain"


@pytest.mark.parametrize("schedule", ["scene", "grain"])
def test_a_collision_too_fast_for_the_step_stops_with_an_error(schedule):
    """Two grains thrown at each other at 50 m/s: the first step of contact goes past the
    overlap limit; the run stops there naming the scene, the step and a grain."""
    sc = two_grain_scene(f"solver.schedule={schedule}")
    sim = Simulation(sc)
    c = 0.5 * sc.container.width
    x = np.array([c - 6e-3, c + 6e-3])
    sim.set_state(0, pos=np.stack([x, [0.02, 0.02]], axis=1), angle=np.zeros(2),
                  vel=np.array([[50.0, 0.0], [-50.0, 0.0]]))
    body = sim.states[0].grains["vertices"]
    gap = (x[1] + body[1, :, 0].min()) - (x[0] + body[0, :, 0].max())
    assert gap > 0
    first_touch = gap / 100.0 / sc.solver.dt  # steps to close the gap (upper bound)
    with pytest.raises(SimulationError, match=r"stopped at step \d+ .*overlap beyond.*"
                                              r"at grain [01]") as err:
        for _ in range(20):
            sim.step(100)
    step = int(str(err.value).split("stopped at step ")[1].split()[0])
    # never before touching; soon after (0.2 mm of approach a step, a limit of 0.5 mm)
    assert first_touch < step < first_touch + 20


@pytest.mark.parametrize("schedule", ["scene", "grain"])
def test_a_non_finite_state_stops_with_an_error_naming_the_grain(schedule):
    """A NaN put into one grain's velocity (what a blow-up leaves) is caught at the next
    step's check, never carried on silently: the error names the state, the grain and the
    likely cause."""
    sc = two_grain_scene(f"solver.schedule={schedule}")
    sim = Simulation(sc)
    c = 0.5 * sc.container.width
    sim.set_state(0, pos=np.array([[c - 0.02, 0.05], [c + 0.02, 0.05]]), angle=np.zeros(2),
                  vel=np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(SimulationError, match=r"stopped at step \d+ .*non-finite position "
                                              r"or velocity at grain 1.*likely cause: the "
                                              r"time step is too large"):
        sim.step(10)


@pytest.mark.parametrize("schedule", ["scene", "grain"])
def test_a_grain_leaving_the_container_stops_with_an_error(schedule):
    """A grain thrown upwards at 20 m/s from 1 cm below the container's top reaches it
    after 0.5 ms: the run stops there, at that step, naming the grain (its position is
    not clamped back)."""
    sc = two_grain_scene(f"solver.schedule={schedule}")
    sim = Simulation(sc)
    c = 0.5 * sc.container.width
    top = sc.container.height
    sim.set_state(0, pos=np.array([[c - 0.02, 0.05], [c + 0.02, top - 0.01]]),
                  angle=np.zeros(2), vel=np.array([[0.0, 0.0], [0.0, 20.0]]))
    with pytest.raises(SimulationError, match=r"stopped at step \d+ .*a grain left the "
                                              r"container at grain 1") as err:
        for _ in range(10):
            sim.step(100)
    step = int(str(err.value).split("stopped at step ")[1].split()[0])
    crossing = 0.01 / (20.0 * sc.solver.dt)  # steps to the top (gravity: 1 um less)
    assert 0.99 * crossing <= step <= 1.01 * crossing
