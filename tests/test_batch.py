"""A scene in a batch is the same scene alone; run-time parameters never recompile.

The scene-serial schedule gives each scene one thread and a fixed order of force
accumulation, so a scene's trajectory cannot depend on its batch neighbours nor on how
the steps are split into launches: equality is to the bit. Mirror-image scenes mirror
(to round-off, which floating point does not make symmetric).
"""

from pathlib import Path

import numpy as np
import pytest

from conftest import bed_scene, two_grain_scene
from tigrain.errors import SceneError
from tigrain.scene import compile_key
from tigrain.physics.shapes import centred, ellipse_hexagon
from tigrain.protocol.simulation import _ENGINES, Simulation, layout_for

ROOT = Path(__file__).resolve().parents[1]

SEGMENTS, STEPS = 3, 15000  # 90 ms at 2 us: the lattice lands and piles up


def scenes():
    a = bed_scene("seed=3")
    b = bed_scene("seed=4", "contact.mu=0.5", "contact.alpha_n=0.5", "load.dF=1000",
                  "load.frequency=40", "solver.dt=2.5e-6")
    return a, b


def state(sim, s):
    snap = sim.snapshot(0 if len(sim.scenes) == 1 else s)
    return {name: getattr(snap, name) for name in (
        "pos", "angle", "vel", "contact_pairs", "contact_fn", "contact_ft", "contact_depth",
        "contact_age", "time")}


def run(sim, segments=SEGMENTS, steps=STEPS):
    samples = []
    for _ in range(segments):
        samples.append(sim.step(steps))
    return samples


def assert_identical(x, y):
    for name in x:
        assert np.array_equal(x[name], y[name]), name


@pytest.fixture(scope="module")
def batch_run():
    a, b = scenes()
    batch = Simulation([a, b])
    samples = run(batch)
    return [state(batch, 0), state(batch, 1)], samples, batch.engine


def test_scene_in_a_batch_equals_the_scene_alone(batch_run):
    states, samples, _ = batch_run
    for s, sc in enumerate(scenes()):
        alone = Simulation(sc)
        alone_samples = run(alone)
        got = state(alone, 0)
        assert_identical(got, states[s])
        for seg in range(SEGMENTS):
            assert alone_samples[seg][0] == samples[seg][s]
    # the segment did something: grains landed and touch each other
    for st in states:
        assert (st["contact_pairs"][:, 1] < 60).sum() > 10  # grains landed on each other
        assert np.abs(st["vel"]).max() > 1e-3
    # and the two scenes differ
    assert not np.array_equal(states[0]["pos"], states[1]["pos"])


def test_launch_split_does_not_change_the_trajectory(batch_run):
    """Thirty launches of 1000 steps give the same bits as three of 10000."""
    states, _, _ = batch_run
    alone = Simulation(scenes()[0])
    run(alone, segments=SEGMENTS * 10, steps=STEPS // 10)
    assert_identical(state(alone, 0), states[0])


def test_host_reads_equal_to_numpy(batch_run):
    """Engine.read (a serial copy on the CPU) gives every field's values, whole and a
    scene's, as Field.to_numpy does: every shape, element type and vector width."""
    engine = batch_run[2]
    names = [n for n, v in vars(engine).items()
             if hasattr(v, "to_numpy") and hasattr(v, "shape")]
    assert {"grain_q", "contact_other", "sample_buf", "event_pair", "time"} <= set(names)
    for name in names:
        whole = getattr(engine, name).to_numpy()
        got = engine.read(name)
        assert got.dtype == whole.dtype and np.array_equal(got, whole, equal_nan=True), name
        for s in range(whole.shape[0]):
            assert np.array_equal(engine.read(name, s), whole[s], equal_nan=True), (name, s)
    with pytest.raises(IndexError):
        engine.read("grain_q", 2)
    counts = engine.event_count.to_numpy()
    engine.event_count.from_numpy(counts + 7)
    engine.zero("event_count")
    assert not engine.event_count.to_numpy().any()
    engine.event_count.from_numpy(counts)


def test_run_time_parameters_share_one_engine(batch_run):
    """Load, frequency, friction, damping, seed, time step, thickness: all run-time."""
    a, _ = scenes()
    variants = [bed_scene(*o) for o in (["load.dF=1000"], ["load.frequency=40"],
                                        ["contact.mu=0.3"], ["contact.alpha_n=0.2"],
                                        ["seed=11"], ["solver.dt=1e-6"],
                                        ["container.thickness=0.5"])]
    assert all(compile_key(v) == compile_key(a) for v in variants)
    first = Simulation(a).engine
    count = len(_ENGINES)
    for v in variants:
        assert Simulation(v).engine is first
    # any two of them batch into the engine the batch test compiled
    assert Simulation(variants[:2]).engine is batch_run[2]
    assert Simulation(variants[4:6]).engine is batch_run[2]
    assert len(_ENGINES) == count


def test_a_compile_time_key_splits_batches():
    a, _ = scenes()
    other = bed_scene("contact.sliding=capped")
    assert compile_key(other) != compile_key(a)
    with pytest.raises(SceneError, match="contact.sliding"):
        layout_for([a, other])


def mirror(vertices):
    """Mirror image x -> -x of a CCW polygon (reversed to stay CCW)."""
    m = vertices * np.array([-1.0, 1.0])
    return m[::-1].copy()


def mirrored_pair(vel, omega, x_offset):
    """Scene with a hexagon at c - x_offset and its mirror image at c + x_offset."""
    sc = two_grain_scene()
    shape = centred(ellipse_hexagon(5e-3, 2.5e-3, 0.4))[0]
    sim = Simulation(sc, shapes=[np.stack([shape, mirror(shape)])])
    c = 0.5 * sc.container.width
    sim.set_state(0, pos=np.array([[c - x_offset, 0.02], [c + x_offset, 0.02]]),
                  angle=np.array([0.3, -0.3]),
                  vel=np.array([[vel[0], vel[1]], [-vel[0], vel[1]]]),
                  omega=np.array([omega, -omega]))
    return sim, c


def assert_mirrored(snap, c, tol):
    x, y, v = snap.pos[:, 0], snap.pos[:, 1], snap.vel
    assert x[0] + x[1] == pytest.approx(2 * c, abs=tol)
    assert y[0] == pytest.approx(y[1], abs=tol)
    assert snap.angle[0] == pytest.approx(-snap.angle[1], abs=tol / 5e-3)
    assert v[0, 0] == pytest.approx(-v[1, 0], abs=1e3 * tol)
    assert v[0, 1] == pytest.approx(v[1, 1], abs=1e3 * tol)
    assert v[0, 2] == pytest.approx(-v[1, 2], abs=1e3 * tol / 5e-3)


def test_mirror_image_grains_mirror():
    """A hexagon thrown with spin onto the frictional floor, and its mirror image thrown
    the mirrored way (far apart): they bounce, slide and rock, and stay mirror images
    about x = c. This checks the handedness of friction, torques and the tangential
    spring on mirrored (CCW re-ordered) outlines."""
    sim, c = mirrored_pair(vel=(-0.1, -0.2), omega=5.0, x_offset=12e-3)
    touched = set()
    for k in range(50):
        sim.step(1000)
        snap = sim.snapshot(0)
        touched |= {tuple(p) for p in snap.contact_pairs.tolist()}
        # round-off is not mirror-symmetric: 1e-18 at the first impact (step 20000),
        # amplified about 1e4-fold by each bounce of a spinning grain; a sign error in
        # a force or torque would show at once, at the 1e-4 m level
        assert_mirrored(snap, c, tol=1e-12 if k < 25 else 1e-7)
    assert touched == {(0, 2), (1, 2)}  # the floor, many times; never each other
    assert abs(snap.pos[0, 0] - (c - 12e-3)) > 5e-4 and abs(snap.angle[0] - 0.3) > 0.1


def test_mirror_image_grains_colliding_mirror():
    """The same pair thrown at each other: they meet on the mirror line, tip to tip.

    (Mirror-exact since the overlap's shoelace sums are taken about the overlap's own first
    point: about P's centroid their rounding broke the symmetry at the first tip-to-tip
    contact by 2e-9 m and gave the contact a tangential force of 0.22 N.)"""
    sim, c = mirrored_pair(vel=(0.3, -0.1), omega=2.0, x_offset=8e-3)
    for _ in range(20):
        sim.step(500)
        assert_mirrored(sim.snapshot(0), c, tol=1e-12)


def test_launch_split_under_the_loaded_sleeper():
    """The sleeper under cyclic load, from a deposited bed: 2 x 1000 steps give the same
    bits as 1 x 2000 (the case where Taichi's optimiser once read stale sleeper values)."""
    from tigrain.scene import load_scene

    sc = load_scene(ROOT / "assets" / "scenes" / "quick.toml", ["record.openings=false"])
    sim = Simulation(sc)
    sim.deposit()
    sim.place_sleeper()
    sim.set_sleeper(0, sim.snapshot(0).sleeper_y, load="cyclic")
    start = sim.engine.state_arrays()

    def advance(chunks):
        sim.engine.restore_arrays(start)
        for n in chunks:
            sim.step(n)
        return sim.snapshot(0)

    a, b = advance([1000, 1000]), advance([2000])
    assert np.array_equal(a.pos, b.pos) and a.sleeper_y == b.sleeper_y
    assert abs(a.sleeper_y - start["sleeper_q"][0, 1]) > 1e-7  # the sleeper moved


def test_a_batch_that_cannot_open_a_recording_closes_those_it_opened(tmp_path):
    """The second scene's folder does not exist: the batch stops before any kernel runs,
    and the first scene's recording, already open, is closed as failed (not left open)."""
    from analysis.io import load_run
    from tigrain.errors import RecordingError
    from tigrain.run import run_batch
    from tigrain.scene import load_scene

    sc = load_scene(ROOT / "assets" / "scenes" / "quick.toml")
    with pytest.raises(RecordingError, match="does not exist"):
        run_batch([sc, sc], [tmp_path / "a.rrd", tmp_path / "missing" / "b.rrd"],
                  progress=False)
    first = load_run(tmp_path / "a.rrd")
    assert not first.ok and "RecordingError" in first.stop_reason
