"""The neighbour list and the contact detection against brute force over all pairs.

A 60-grain bed is deposited in segments; after each one:

* the list holds exactly the pairs i < j whose circumcircles, at the positions of the
  last rebuild (``grain_ref``), are closer than r_i + r_j + skin (brute force), and
* every pair whose circumcircles overlap *now* is in it (the rebuild rule, a move of
  half the skin, keeps the list valid between rebuilds).

At a few instants the bed is frozen (gravity and velocities zero, so that the next
step detects contacts at exactly the given positions) and the engine's contacts are
compared with a numpy clipping oracle over all pairs and the three walls.

The gap stored with each listed pair (the contact loop skips a pair whose grains have
moved less than it since the build) is checked as a lower bound of the two outlines'
distance, and skipping is checked to change no result.
"""

import dataclasses
import itertools

import numpy as np
import pytest

import oracles
from conftest import bed_scene
from tigrain.engine import FLOOR, SYMMETRY, WALL, Engine
from tigrain.scene import G
from tigrain.protocol import simulation
from tigrain.scene import load_scene
from tigrain.protocol.simulation import Simulation


def listed_pairs(sim):
    e = sim.engine
    nbr, count = e.nbr.to_numpy()[0], e.nbr_count.to_numpy()[0]
    pairs = [(i, int(nbr[i, k])) for i in range(len(count)) for k in range(count[i])]
    assert len(pairs) == len(set(pairs)), "a neighbour listed twice"
    assert all(j > i for i, j in pairs), "a pair listed by its higher id"
    return set(pairs)


def close_pairs(centres, radius, extra=0.0):
    """Pairs i < j with |c_i - c_j| < r_i + r_j + extra (brute force)."""
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    reach = radius[:, None] + radius[None] + extra
    i, j = np.nonzero(np.triu(d < reach, k=1))
    return set(zip(i.tolist(), j.tolist()))


def check_neighbour_list(sim):
    e = sim.engine
    radius = e.grain_radius.to_numpy()[0]
    skin = sim.params[0, Engine.P_SKIN]
    listed = listed_pairs(sim)
    at_build = close_pairs(e.grain_ref.to_numpy()[0][:, :2], radius, skin)
    assert listed == at_build
    now = close_pairs(sim.snapshot(0).pos, radius)
    assert now <= listed, sorted(now - listed)
    check_gaps(sim)
    return len(listed), len(now)


def segment_distance(p, a, b):
    """Distance of point p to segment a-b."""
    d = b - a
    t = np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0)
    return np.linalg.norm(p - (a + t * d))


def polygon_distance(P, Q):
    """Distance of two disjoint convex polygons (a vertex of one to an edge of the other)."""
    best = np.inf
    for A, B in ((P, Q), (Q, P)):
        for p in A:
            for k in range(len(B)):
                best = min(best, segment_distance(p, B[k], B[(k + 1) % len(B)]))
    return best


def check_gaps(sim):
    """Each listed pair's gap, at the outlines of the last build (reconstructed from
    ``grain_ref``), is below the outlines' distance; it is negative for overlapping pairs."""
    e = sim.engine
    ref = e.grain_ref.to_numpy()[0]
    verts = outlines(sim, ref[:, :2], ref[:, 2])
    nbr, count, gap = e.nbr.to_numpy()[0], e.nbr_count.to_numpy()[0], e.nbr_gap.to_numpy()[0]
    n_apart = 0
    for i in range(len(count)):
        for k in range(count[i]):
            j = int(nbr[i, k])
            overlap = oracles.area(oracles.clip_polygon(verts[i], verts[j])) > 0
            if overlap:
                assert gap[i, k] < 0.0, (i, j, gap[i, k])
            elif gap[i, k] > 0.0:
                n_apart += 1
                assert gap[i, k] <= polygon_distance(verts[i], verts[j]), (i, j)
    assert n_apart > 0


def outlines(sim, pos, angle):
    body = sim.states[0].grains["vertices"]
    c, s = np.cos(angle), np.sin(angle)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    return np.einsum("nij,nvj->nvi", rot, body) + pos[:, None, :]


def oracle_contacts(sim, pos, angle):
    """Grain-grain pairs with a positive clipped overlap, and (grain, wall id) pairs."""
    n = len(pos)
    verts = outlines(sim, pos, angle)
    radius = sim.engine.grain_radius.to_numpy()[0]
    grains, areas = set(), {}
    for i, j in itertools.combinations(range(n), 2):
        if np.linalg.norm(pos[i] - pos[j]) >= radius[i] + radius[j]:
            continue
        a = oracles.area(oracles.clip_polygon(verts[i] - pos[i], verts[j] - pos[i]))
        areas[i, j] = a
        if a > 0:
            grains.add((i, j))
    width = sim.scenes[0].container.width
    walls = {(i, n + FLOOR) for i in range(n) if verts[i, :, 1].min() < 0}
    walls |= {(i, n + WALL) for i in range(n) if verts[i, :, 0].max() > width}
    walls |= {(i, n + SYMMETRY) for i in range(n) if verts[i, :, 0].min() < 0}
    return grains, walls, areas


def check_contacts(sim):
    """Freeze the bed, detect contacts once, compare with the oracle; then unfreeze."""
    snap = sim.snapshot(0)
    pos, angle = snap.pos.copy(), snap.angle.copy()
    n = len(pos)
    sim.set_gravity(0, 0.0, 0.0)
    sim.set_state(0, pos=pos, angle=angle)
    sim.step(1)
    frozen = sim.snapshot(0)
    pairs = {tuple(p) for p in frozen.contact_pairs.tolist()}
    engine_grains = {p for p in pairs if p[1] < n}
    engine_walls = pairs - engine_grains
    grains, walls, areas = oracle_contacts(sim, pos, angle)
    scale = sim.scenes[0].grains.r_min ** 2
    # identical, except possibly for touching pairs whose overlap is at round-off level
    for p in engine_grains ^ grains:
        assert abs(areas.get(p, 0.0)) < 1e-12 * scale, (p, areas.get(p))
    assert engine_walls == walls
    sim.set_gravity(0, 0.0, -G)
    sim.set_state(0, pos=pos, angle=angle)
    return len(grains), len(walls)


@pytest.fixture(scope="module")
def deposition():
    sim = Simulation(bed_scene("seed=9"))
    return sim


def test_neighbour_list_and_contacts_equal_brute_force_during_deposition(deposition):
    sim = deposition
    dt = sim.scenes[0].solver.dt
    listed, touching, contacts = [], [], []
    n_rebuilds = [int(sim.engine.rebuilds.to_numpy()[0])]
    for segment in range(24):
        sim.step(int(round(0.01 / dt)))  # 10 ms a segment
        a, b = check_neighbour_list(sim)
        listed.append(a)
        touching.append(b)
        n_rebuilds.append(int(sim.engine.rebuilds.to_numpy()[0]))
        if segment in (8, 16, 23):
            contacts.append(check_contacts(sim))
            check_neighbour_list(sim)
    # the test saw a dense, evolving bed: many rebuilds, many close pairs and contacts
    assert n_rebuilds[-1] - n_rebuilds[0] > 10
    assert max(touching) > 100 and max(listed) > max(touching)
    assert min(c[0] for c in contacts) >= 10 and max(c[0] for c in contacts) > 60
    assert min(c[1] for c in contacts) >= 3


def test_skipping_the_pairs_apart_changes_no_result(monkeypatch):
    """A bed deposited, statically loaded and loaded for two cycles holds the same bits
    with the pair gaps on (pairs apart skipped) and off (every pair's circumcircles and
    outlines tested), and the gaps did skip pairs."""
    scene = load_scene("assets/scenes/quick.toml", ["protocol.max_time=0.5"])
    layout_for = simulation.layout_for
    finals = {}
    for on in (True, False):
        monkeypatch.setattr(simulation, "layout_for", lambda scenes, on=on: dataclasses.replace(
            layout_for(scenes), pair_gaps=on))
        sim = Simulation(scene)
        assert sim.layout.pair_gaps is on
        e = sim.engine
        rebuilds = e.rebuilds.to_numpy()  # (an engine's counter lives across its runs)
        sim.setup()
        sim.load_cycles(2)
        finals[on] = {name: getattr(e, name).to_numpy() for name in (
            "grain_q", "grain_v", "sleeper_q", "contact_count", "event_count")}
        finals[on]["rebuilds"] = e.rebuilds.to_numpy() - rebuilds
        # the live contact slots only (an engine reused from another test keeps old values
        # in the slots past a grain's count)
        live = np.arange(e.layout.contacts_per_grain) < finals[on]["contact_count"][..., None]
        for name in ("contact_other", "contact_fn", "contact_ut", "contact_age"):
            finals[on][name] = getattr(e, name).to_numpy()[live]
        if on:  # pairs that the last step skipped
            move = e.grain_move.to_numpy()[0]
            nbr, count = e.nbr.to_numpy()[0], e.nbr_count.to_numpy()[0]
            gap = e.nbr_gap.to_numpy()[0]
            skipped = sum(move[i] + move[nbr[i, k]] < gap[i, k]
                          for i in range(len(count)) for k in range(count[i]))
            assert skipped > 0.2 * count.sum(), (skipped, count.sum())
    for name, a in finals[True].items():
        assert np.array_equal(a, finals[False][name]), name
