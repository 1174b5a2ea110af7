"""The engine's whole step against a second implementation of the model.

``tests/reference_dem.py`` is the model in plain numpy, written from its statement and
sharing no code with the engine but the scene's numbers: every pair and boundary tested
every step, Sutherland-Hodgman clipping, crossing points by brute force, history in a
dict. Six grains are thrown into a corner of the container (floor, side wall, symmetry
plane) with the sleeper coming down on them under a static load, with friction, and
both run 5,000 steps (10 ms) from the same state. What the closed forms of the other
physics tests check one at a time (the law, its history, the frame, the moments, the
integrators, the boundaries) is checked here together, through the engine's neighbour
lists, screens and pair gaps.

The two agree to round-off amplified by the collisions: positions within 1e-14 m (Verlet)
and 1e-11 m (Gear) after 5,000 steps (``python -m pytest -s
tests/test_reference_dem.py``), against a tolerance of 1e-9 m. A reference that reads the
model differently departs far beyond it (``test_the_comparison_sees_a_different_reading``):
the force at the segment's middle instead of the overlap's centroid, by 1e-7 m in 1,000
steps; a friction coefficient larger by one part in a million (the same start with
``ref.mu *= 1 + 1e-6``), by 3e-12 m in 1,000 steps and 9e-10 m in 6,000.
"""

import numpy as np
import pytest

from oracles import area, clip_polygon
from reference_dem import FLOOR, SLEEPER, SYMMETRY, WALL, ReferenceDEM
from tigrain.engine import Engine
from tigrain.scene import G, load_scene
from tigrain.protocol.simulation import Simulation

N = 6
STEPS, CHUNK = 5000, 500
TOL_POS = 1e-9  # m (grains of 4-6 mm)
TOL_ANGLE = 1e-7  # rad
KINDS = {FLOOR: "floor", WALL: "wall", SYMMETRY: "symmetry", SLEEPER: "sleeper"}


def scene(integrator, sliding, symmetry_dashpot=True, extra=()):
    return load_scene(None, [
        f"grains.count={N}", "grains.r_min=0.004", "grains.r_max=0.006", "seed=3",
        "container.width=0.036", "container.height=0.1", "record.openings=false",
        "contact.friction=on", "contact.mu=0.3", "contact.mu_wall=0.4",
        f"solver.integrator={integrator}", f"contact.sliding={sliding}",
        f"contact.symmetry_dashpot={str(symmetry_dashpot).lower()}",
        "sleeper.mass=2", "load.F0=20", *extra])


def dropped(sim, x, angle, body):
    """Heights that put each grain, in order, just above the floor or the grains before it
    (lowered in 0.1 mm steps until the next would overlap)."""
    placed, y_out = [], []
    for k in range(len(x)):
        c, s = np.cos(angle[k]), np.sin(angle[k])
        outline = body[k] @ np.array([[c, -s], [s, c]]).T
        y = 0.06
        while True:
            w = outline + (x[k], y - 1e-4)
            if w[:, 1].min() < 0 or any(area(clip_polygon(w, o)) > 0 for o in placed):
                break
            y -= 1e-4
        placed.append(outline + (x[k], y))
        y_out.append(y)
    return np.array(y_out)


def start(integrator, sliding, symmetry_dashpot=True, cyclic_form=None):
    """The engine and the reference at the same state: grains dropped in two rows and one
    on top, thrown towards the walls and down, the sleeper 0.5 mm above them, falling;
    under the static load ``F0``, or with ``cyclic_form`` under the cyclic load of that
    ``load.form`` (``tests/test_load_forms.py``)."""
    extra = () if cyclic_form is None else (
        f"load.form={cyclic_form}", "load.dF=60", "load.frequency=250")
    sc = scene(integrator, sliding, symmetry_dashpot, extra)
    sim = Simulation(sc)
    g = sim.states[0].grains
    rng = np.random.default_rng(1)
    x = np.array([0.0062, 0.0181, 0.0305, 0.0121, 0.0241, 0.0058])
    angle = rng.uniform(0, np.pi, N)
    vel = rng.normal(0, 0.1, (N, 2))
    vel[:, 1] -= 0.2
    vel[0], vel[2], vel[5] = (-0.3, -0.2), (0.6, -0.1), (-0.3, -0.3)
    omega = rng.normal(0, 20, N)
    pos = np.stack([x, dropped(sim, x, angle, g["vertices"])], axis=1)
    sim.set_state(0, pos, angle, vel, omega)
    v_sleeper = -0.3
    sim.set_sleeper(0, sim.outlines(0)[:, :, 1].max() + 5e-4, v=v_sleeper,
                    load="static" if cyclic_form is None else "cyclic")
    P = sim.params[0]
    ref = ReferenceDEM(
        body=g["vertices"], mass=g["mass"], inertia=g["inertia"], width=sc.container.width,
        k_n=sc.k_n, k_t=sc.k_t, alpha_n=sc.contact.alpha_n, alpha_t=sc.contact.alpha_t,
        mu=sc.contact.mu, mu_wall=sc.contact.mu_wall, dt=sc.solver.dt, g=G,
        sliding=sliding, force_point=sc.contact.force_point, integrator=integrator,
        gear_values=sc.solver.gear_values, symmetry_dashpot=sc.contact.symmetry_dashpot,
        sleeper=dict(x0=P[Engine.P_SLEEPER_XL], x1=P[Engine.P_SLEEPER_XR],
                     height=P[Engine.P_SLEEPER_H], mass=sc.sleeper.mass, F0=sc.load.F0,
                     dF=sc.load.dF, omega=P[Engine.P_OMEGA], cyclic=cyclic_form is not None,
                     form=cyclic_form or "sine"))
    snap = sim.snapshot(0)
    ref.q[:, :2], ref.q[:, 2], ref.v[:] = snap.pos, snap.angle, snap.vel
    ref.s[0], ref.s[1], ref.time = snap.sleeper_y, v_sleeper, snap.time
    return sc, sim, ref


def engine_run(integrator, sliding, symmetry_dashpot=True):
    """Snapshots of the engine every CHUNK steps, and the reference at the start."""
    sc, sim, ref = start(integrator, sliding, symmetry_dashpot)
    snaps = []
    for _ in range(STEPS // CHUNK):
        sim.step(CHUNK, sc.solver.dt)
        snaps.append(sim.snapshot(0))
    return snaps, ref


def departure(snap, ref):
    return (np.abs(snap.pos - ref.q[:, :2]).max(), np.abs(snap.angle - ref.q[:, 2]).max(),
            abs(snap.sleeper_y - ref.s[0]))


@pytest.mark.parametrize("integrator,sliding,symmetry_dashpot", [
    ("verlet", "paper", True), ("gear", "capped", True), ("gear", "paper", False)])
def test_engine_follows_the_reference(integrator, sliding, symmetry_dashpot):
    snaps, ref = engine_run(integrator, sliding, symmetry_dashpot)
    steps = {"stick": 0, "slide": 0}
    kinds = dict.fromkeys(["grain", *KINDS.values()], 0)
    for c, snap in enumerate(snaps):
        for _ in range(CHUNK):
            ref.step()
            for (i, j), ct in ref.contacts.items():
                kinds["grain" if j < N else KINDS[j - N]] += 1
                mu = ref.mu if j < N else (0.0 if j == N + SYMMETRY else ref.mu_wall)
                slid = ct.f_n > 0 and abs(ref.k_t * ct.u_t) >= mu * ct.f_n * (1 - 1e-12)
                steps["slide" if slid else "stick"] += 1
        d_pos, d_angle, d_sleeper = departure(snap, ref)
        print(f"{integrator}/{sliding} step {(c + 1) * CHUNK}: position {d_pos:.1e} m, "
              f"angle {d_angle:.1e} rad, sleeper {d_sleeper:.1e} m, "
              f"{len(ref.contacts)} contacts")
        assert d_pos < TOL_POS and d_sleeper < TOL_POS and d_angle < TOL_ANGLE
        pairs = [tuple(p) for p in snap.contact_pairs]
        assert sorted(pairs) == sorted(ref.contacts)
        for k, p in enumerate(pairs):
            ct = ref.contacts[p]
            scale = max(ct.f_n, 1e-3)  # N
            assert abs(snap.contact_fn[k] - ct.f_n) < 1e-4 * scale, p
            assert abs(snap.contact_ft[k] - ct.f_t) < 1e-4 * scale, p
            assert snap.contact_age[k] == pytest.approx(ct.age, abs=1e-12), p
    print(f"contact-steps: {kinds}, {steps}")
    # the run met every kind of contact, sticking and sliding
    assert min(kinds.values()) > 0, kinds
    assert min(steps.values()) > 0, steps


def test_the_comparison_sees_a_different_reading():
    """The same start with the reference's force at the segment's middle (the paper's
    ``o``) instead of the overlap's centroid: the departure passes the tolerance."""
    snaps, ref = engine_run("verlet", "paper")
    ref.force_point = "middle"
    for _ in range(2 * CHUNK):
        ref.step()
    d_pos, d_angle, _ = departure(snaps[1], ref)
    print(f"force at the middle: position {d_pos:.1e} m, angle {d_angle:.1e} rad")
    assert d_pos > 10 * TOL_POS
