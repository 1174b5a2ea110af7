"""Gravity deposition of 60 default grains to the protocol's equilibrium criterion.

One deposition (a few seconds) is shared by every test of the module; each test states
one property of the bed it leaves: at rest by the criterion, carried by the boundaries,
plausibly dense and connected, shallow overlaps, nothing outside the container.
"""

import math

import numpy as np
import pytest

from conftest import bed_scene
from tigrain.engine import FLOOR, SYMMETRY, WALL
from tigrain.scene import G
from tigrain.protocol.simulation import Simulation


@pytest.fixture(scope="module")
def bed():
    sc = bed_scene("seed=5")
    sim = Simulation(sc)
    sim.deposit()
    return sim, sim.snapshot(0), sim.bed_state(0)


def test_equilibrium_criterion_holds_at_the_end(bed):
    sim, snap, _ = bed
    st = sim.states[0]
    pr = st.scene.protocol
    info = st.deposition
    assert info["v_rms"] < pr.v_rms and info["v_max"] < pr.v_max
    assert info["time"] < pr.max_time
    # recomputed from the state itself: rms speed sqrt(2 E_kin / M) and fastest grain
    g = st.grains
    kinetic = 0.5 * (g["mass"] * (snap.vel[:, 0] ** 2 + snap.vel[:, 1] ** 2)).sum() \
        + 0.5 * (g["inertia"] * snap.vel[:, 2] ** 2).sum()
    assert math.sqrt(2 * kinetic / g["mass"].sum()) < pr.v_rms
    assert np.hypot(snap.vel[:, 0], snap.vel[:, 1]).max() < pr.v_max


def boundary_lift(snap, n):
    """Vertical force of floor, side wall (friction) and symmetry plane on the grains, N.

    The force on a grain is -(fn n + ft t), t = perp(n): floor n = (0, -1), t = (1, 0);
    wall n = (1, 0), t = (0, 1); symmetry plane n = (-1, 0), t = (0, -1)."""
    other = snap.contact_pairs[:, 1]
    return (snap.contact_fn[other == n + FLOOR].sum() - snap.contact_ft[other == n + WALL].sum()
            + snap.contact_ft[other == n + SYMMETRY].sum())


def test_boundaries_carry_the_weight_of_the_bed(bed):
    """Newton's second law for the whole bed over a window T after deposition: the
    boundaries' vertical impulse minus the weight's equals the change of momentum
    (grain-grain forces cancel in pairs). The residual vibration (v_rms up to the
    criterion, at contact frequencies) makes the instantaneous balance off by up to a
    percent, so the impulse is summed step by step; the bed is essentially at rest, so
    the time-averaged lift is the weight. T = 5 ms: over 1 ms the average still follows
    the bed's residual oscillation, by a few per cent."""
    sim, snap, _ = bed
    n = sim.scenes[0].grains.count
    m = sim.states[0].grains["mass"]
    weight = m.sum() * G
    dt = sim.scenes[0].solver.dt
    p0 = (m * sim.snapshot(0).vel[:, 1]).sum()
    impulse, steps = 0.0, 2500
    for _ in range(steps):
        sim.step(1, dt)
        now = sim.snapshot(0)
        impulse += boundary_lift(now, n) * dt
    p1 = (m * now.vel[:, 1]).sum()
    T = steps * dt
    assert impulse - weight * T == pytest.approx(p1 - p0, abs=1e-4 * weight * T)
    assert impulse / T == pytest.approx(weight, rel=2e-2)
    assert now.contact_fn[now.contact_pairs[:, 1] == n + FLOOR].sum() > 0.5 * weight


def test_bed_is_dense_and_connected(bed):
    sim, snap, state = bed
    n = sim.scenes[0].grains.count
    assert 0.6 < state["solid_fraction"] < 0.9
    # the whole bed (rough top included) is looser than its core
    area = sim.states[0].grains["area"].sum()
    overall = area / (sim.scenes[0].container.width * state["bed_height"])
    assert 0.45 < overall < state["solid_fraction"]
    # grain-grain coordination of a small frictional bed with a free surface
    assert 2.0 < state["coordination"] < 4.5
    # a grain at rest under gravity touches something: no grain floats
    touches = np.bincount(snap.contact_pairs.ravel(), minlength=n + 4)[:n]
    assert touches.min() >= 1


def test_overlaps_are_small(bed):
    sim, snap, state = bed
    r_min = sim.scenes[0].grains.r_min
    assert 0 < state["max_overlap"] < 0.01 * r_min
    assert snap.contact_depth.max() == state["max_overlap"]
    assert np.all(snap.contact_fn >= 0)


def test_no_grain_outside_the_container(bed):
    sim, snap, state = bed
    sc = sim.scenes[0]
    verts = sim.outlines(0, snap)
    tol = 4 * state["max_overlap"]  # a vertex may sink deeper than the mean depth
    assert verts[..., 0].min() > -tol
    assert verts[..., 0].max() < sc.container.width + tol
    assert verts[..., 1].min() > -tol
    assert state["bed_height"] < 0.9 * sc.container.height
    assert np.all(np.isfinite(snap.pos)) and np.all(np.isfinite(snap.vel))


def test_sleeper_is_placed_on_the_outline_not_only_the_vertices_under_it():
    """A grain straddling the sleeper's edge reaches highest where its edge crosses
    x = x_R, above each of its vertices under the sleeper: the sleeper goes there."""
    from tigrain.protocol.simulation import outline_top

    x_r = 0.025
    # seed 4 of quick.toml at dt 5e-7 s: grain 34 after deposition
    grain = np.array([[0.02555884, 0.04474259], [0.02308783, 0.04310134],
                      [0.02106678, 0.03852801], [0.02151675, 0.03559592],
                      [0.02398776, 0.03723717], [0.0260088, 0.04181051]])
    crossing = 0.04310134 + (x_r - 0.02308783) / (0.02555884 - 0.02308783) * (0.04474259 - 0.04310134)
    assert outline_top(grain[None], x_r) == pytest.approx(crossing, rel=1e-12)
    assert outline_top(grain[None], 0.03) == pytest.approx(0.04474259)  # all under it
    assert outline_top(grain[None], 0.02) == -np.inf  # nothing under it
    beside = grain + [0.01, 0.0]
    assert outline_top(np.stack([grain, beside]), x_r) == pytest.approx(crossing, rel=1e-12)


def test_triangles_carry_the_sleeper():
    """Grains with fewer vertices than the sleeper's rectangle (the engine's second
    polygon call site, ``W != V``): a bed of triangles deposits and carries the static
    load ``F0 + m_s g`` on its sleeper contacts (normal forces, averaged over 200 steps)."""
    from tigrain.engine import SLEEPER
    from tigrain.scene import load_scene

    sc = load_scene("assets/scenes/quick.toml", ["grains.vertices=3"])
    sim = Simulation(sc)
    sim.setup()
    n = sc.grains.count
    total, steps = 0.0, 200
    for _ in range(steps):
        sim.step(1)
        snap = sim.snapshot(0)
        total += snap.contact_fn[snap.contact_pairs[:, 1] == n + SLEEPER].sum()
    assert total / steps == pytest.approx(sc.load.F0 + sc.sleeper.mass * G, rel=0.05)
