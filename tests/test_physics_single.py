"""One grain against gravity and the floor: closed forms of the contact law's mechanics.

Every scene has two grains (one compiled layout per integrator and sliding law, shared
with ``test_integrators.py``); the second grain is a second, independent experiment
(another mass, speed or shape) far from the first, so each statement is checked twice.
Expected values come from the scene (``k_n``, ``k_t``, masses), never from defaults.

Conventions: ``N + FLOOR`` is the floor's id in ``contact_pairs``; the floor's normal
force on a grain is ``+fn`` upwards; gravity is set with ``set_gravity`` before
``set_state`` (which restarts the accelerations from the current gravity).
"""

import math

import numpy as np
import pytest

from conftest import rectangle, two_grain_scene
from tigrain.engine import FLOOR, SYMMETRY
from tigrain.scene import G
from tigrain.physics.shapes import centred, ellipse_hexagon
from tigrain.protocol.simulation import Simulation

N = 2
X0, X1 = 0.02, 0.05  # m, the two grains' positions along the floor


def floor_contact(snap, i):
    """Index of grain i's floor contact in the snapshot, or None."""
    k = np.flatnonzero((snap.contact_pairs[:, 0] == i) & (snap.contact_pairs[:, 1] == N + FLOOR))
    return int(k[0]) if len(k) else None


def masses(sim):
    g = sim.states[0].grains
    return g["mass"], g["inertia"]


# -- free fall ----------------------------------------------------------------------

@pytest.mark.parametrize("integrator", ["gear", "verlet"])
def test_free_fall_is_exact(integrator):
    """No contact: y(t) = y0 + vy0 t - g t^2/2 and x(t) = x0 + vx0 t to round-off."""
    sc = two_grain_scene(integrator=integrator)
    hexagon = centred(ellipse_hexagon(5e-3, 2e-3, 0.3))[0]
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), hexagon])])
    pos0 = np.array([[X0, 0.3], [X1, 0.5]])
    vel0 = np.array([[0.0, 0.0], [0.01, 0.2]])
    sim.set_state(0, pos=pos0, vel=vel0, omega=np.array([0.0, 3.0]))
    t0 = sim.snapshot(0).time
    dt, n = 2e-6, 100000
    for _ in range(4):
        sim.step(n // 4, dt)
    snap = sim.snapshot(0)
    t = n * dt
    assert snap.time - t0 == pytest.approx(t, rel=1e-12)
    assert len(snap.contact_pairs) == 0
    # round-off of 1e5 steps: ~1e-16 relative a step
    expect = pos0 + vel0 * t + np.array([0.0, -0.5 * G]) * t * t
    np.testing.assert_allclose(snap.pos, expect, rtol=0, atol=1e-12)
    np.testing.assert_allclose(snap.vel[:, :2], vel0 + np.array([0.0, -G]) * t, rtol=0,
                               atol=5e-11)
    assert snap.vel[1, 2] == pytest.approx(3.0, rel=1e-14)
    assert snap.angle[1] == pytest.approx(3.0 * t, rel=1e-12)


# -- resting ------------------------------------------------------------------------

def test_resting_grains_carry_their_weight():
    """A flat rectangle and a face-down hexagon at rest: F_n = m g, u_n = m g / k_n."""
    sc = two_grain_scene()
    rect = rectangle(8e-3, 4e-3)
    hexagon = centred(ellipse_hexagon(5e-3, 3e-3, 0.0))[0]  # a face at the bottom
    sim = Simulation(sc, shapes=[np.stack([rect, hexagon])])
    m, _ = masses(sim)
    half = np.array([2e-3, -hexagon[:, 1].min()])  # centroid height of each, touching
    sim.set_state(0, pos=np.stack([[X0, X1], half], axis=1))
    for _ in range(4):
        sim.step(5000, 2e-6)
    snap = sim.snapshot(0)
    assert len(snap.contact_pairs) == 2
    for i in range(2):
        k = floor_contact(snap, i)
        assert snap.contact_fn[k] == pytest.approx(m[i] * G, rel=1e-6)
        assert snap.contact_depth[k] == pytest.approx(m[i] * G / sc.k_n, rel=1e-6)
        assert abs(snap.contact_ft[k]) < 1e-9 * m[i] * G
    # at rest, upright, where they were put
    assert np.abs(snap.vel).max() < 1e-9
    assert np.abs(snap.angle).max() < 1e-9
    np.testing.assert_allclose(snap.pos[:, 0], [X0, X1], rtol=0, atol=1e-12)
    # the rectangle's flat face sinks by exactly the depth
    assert snap.pos[0, 1] == pytest.approx(2e-3 - m[0] * G / sc.k_n, rel=0, abs=1e-13)


# -- normal impact ------------------------------------------------------------------

def spring_dashpot_impact(alpha, m, k, v0):
    """Closed form of a linear spring-dashpot impact that never pulls (force >= 0).

    With x the overlap, m x'' = -k x - gamma x', gamma = alpha sqrt(m k), zeta = alpha / 2,
    w = sqrt(k / m), wd = w sqrt(1 - zeta^2): x(t) = (v0 / wd) e^{-zeta w t} sin(wd t).
    The force k x + gamma x' vanishes when tan(wd t) = -2 zeta sqrt(1 - zeta^2) / (1 - 2
    zeta^2), i.e. at wd t* = pi - atan(...) for zeta < 1/sqrt(2); the grain then flies off
    at x'(t*) while still overlapping. Returns (t*, restitution -x'(t*) / v0).
    """
    z = alpha / 2.0
    w = math.sqrt(k / m)
    wd = w * math.sqrt(1.0 - z * z)
    t_star = (math.pi - math.atan2(2 * z * math.sqrt(1 - z * z), 1 - 2 * z * z)) / wd
    xdot = (v0 / wd) * math.exp(-z * w * t_star) * (wd * math.cos(wd * t_star)
                                                  - z * w * math.sin(wd * t_star))
    return t_star, -xdot / v0


def test_spring_dashpot_closed_form_limits():
    """The closed form itself: alpha = 0 gives e = 1, t* = pi / w; e falls with alpha."""
    t, e = spring_dashpot_impact(0.0, 1.0, 1.0, 1.0)
    assert (t, e) == (pytest.approx(math.pi), pytest.approx(1.0))
    es = [spring_dashpot_impact(a, 1.0, 1.0, 1.0)[1] for a in (0.1, 0.3, 0.8, 1.2)]
    assert all(a > b for a, b in zip(es, es[1:]))


@pytest.mark.parametrize("integrator", ["gear", "verlet"])
@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.8])
def test_normal_impact_restitution_and_duration(alpha, integrator):
    """A flat face dropped on the floor without gravity, friction off (mu_wall = 0,
    alpha_t = 0: no tangential force). Two grains of different mass and speed.

    The onset is put in the middle of a step: contacts are detected at the ends of steps,
    so the first contact step carries the dashpot force gamma v0 for a whole step; the
    error this makes in e is proportional to (phase - 1/2) dt and vanishes at mid-step.
    """
    sc = two_grain_scene(f"contact.alpha_n={alpha}", "contact.alpha_t=0",
                         "contact.mu_wall=0", "contact.mu=0", integrator=integrator)
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(12e-3, 3e-3)])])
    m, _ = masses(sim)
    # Verlet's dashpot sees the half-step velocity, a first-order error (e off by 1.4e-3
    # at alpha 0.8 and 1 us, see test_integrators.py): a 4 x smaller step for it
    dt = 1e-6 if integrator == "gear" else 2.5e-7
    v0 = np.array([0.1, 0.3])
    heights = np.array([2e-3, 1.5e-3])
    gaps = v0 * dt * np.array([5.5, 7.5])  # contact starts at mid-step
    sim.set_gravity(0, 0.0, 0.0)
    sim.set_state(0, pos=np.stack([[X0, X1], heights + gaps], axis=1),
                  vel=np.stack([[0.0, 0.0], -v0], axis=1))
    t0 = sim.snapshot(0).time
    onset = gaps / v0
    t_end = [None, None]  # first step end at which the floor pushes no more
    clamped = [0, 0]  # steps with overlap but no force (the no-attraction clamp)
    seen = [False, False]
    for _ in range(4000):
        sim.step(1, dt)
        snap = sim.snapshot(0)
        t = snap.time - t0
        for i in range(2):
            k = floor_contact(snap, i)
            fn = snap.contact_fn[k] if k is not None else 0.0
            if k is not None:
                seen[i] = True
                assert fn >= 0.0
                if fn == 0.0 and snap.contact_depth[k] > 0:
                    clamped[i] += 1
            if seen[i] and fn == 0.0 and t_end[i] is None:
                t_end[i] = t
        if all(seen) and len(snap.contact_pairs) == 0:
            break
    assert all(seen) and len(snap.contact_pairs) == 0
    for i in range(2):
        t_star, e = spring_dashpot_impact(alpha, m[i], sc.k_n, v0[i])
        e_got = snap.vel[i, 1] / v0[i]
        print(f"{integrator} alpha {alpha} grain {i}: e {e_got:.6f} (closed form {e:.6f}), "
              f"t* {(t_end[i] - onset[i]) / dt:.1f} dt (closed form {t_star / dt:.2f} dt)")
        assert e_got == pytest.approx(e, abs=1e-3), (i, e_got, e)
        # t_end is the first step end without a push: after t*, within a step or two
        assert -dt <= (t_end[i] - onset[i]) - t_star <= 2 * dt, (i, t_end[i] - onset[i], t_star)
        assert snap.vel[i, 0] == 0.0 and abs(snap.vel[i, 2]) < 1e-9
        if alpha > 0:
            assert clamped[i] > 0  # the grain leaves before the overlap closes
        else:
            assert clamped[i] <= 1
    # restitution of the linear law does not depend on mass or speed
    assert snap.vel[0, 1] / v0[0] == pytest.approx(snap.vel[1, 1] / v0[1], abs=1e-3)


# -- oblique impact -----------------------------------------------------------------

THIN = (20e-3, 1e-3)  # a thin plank: the friction torque's lever (h/2) is small


def oblique_impact(sliding, alpha_n, alpha_t, vt, vn=0.1, dt=5e-7, per_step=None):
    """Two thin planks hit the floor face-down with tangential speeds vt (2,), spin 0.

    Returns (sim, the snapshot once both have left the floor, the list of
    ``per_step(sim, snap, t)`` for every step if given; t is the time since the onset)."""
    sc = two_grain_scene(f"contact.alpha_n={alpha_n}", f"contact.alpha_t={alpha_t}",
                         "contact.mu_wall=0.8", sliding=sliding)
    plank = rectangle(*THIN)
    sim = Simulation(sc, shapes=[np.stack([plank, plank])])
    gap = vn * dt * 10.5
    sim.set_gravity(0, 0.0, 0.0)
    sim.set_state(0, pos=np.array([[X0, THIN[1] / 2 + gap], [X1, THIN[1] / 2 + gap]]),
                  vel=np.stack([vt, [-vn, -vn]], axis=1))
    t0 = sim.snapshot(0).time
    records = []
    seen = False
    for _ in range(4000):
        sim.step(1, dt)
        snap = sim.snapshot(0)
        if per_step is not None:
            records.append(per_step(sim, snap, snap.time - t0 - gap / vn))
        seen = seen or len(snap.contact_pairs) > 0
        if seen and len(snap.contact_pairs) == 0:
            break
    assert seen and len(snap.contact_pairs) == 0
    return sim, snap, records


@pytest.mark.parametrize("alpha_n, alpha_t", [(0.0, 0.0), (0.8, 0.1)])
def test_sliding_impact_capped_law_takes_mu_times_the_normal_impulse(alpha_n, alpha_t):
    """Capped Coulomb law, sliding: |F_t| = mu F_n at every step, so the tangential
    impulse is mu times the normal one whatever the rotation: |dv_t| = mu |dv_n| (both
    grains, tangential speed 5 and 3 v_n). The cone is never exceeded, so |dv_t| <= mu
    |dv_n| always. With a normal dashpot F_n jumps to gamma_n v_n at the onset, and the
    first steps can stick (inside the cone): then |dv_t| = mu |dv_n| - sum over the stuck
    steps of (mu F_n - |F_t|) dt / m."""
    vn, mu, dt = 0.1, 0.8, 5e-7

    def forces(sim, snap, t):
        ks = [floor_contact(snap, i) for i in range(2)]
        return [(abs(snap.contact_ft[k]), snap.contact_fn[k]) if k is not None else (0, 0)
                for k in ks]

    sim, snap, rec = oblique_impact("capped", alpha_n, alpha_t, vt=np.array([0.5, 0.3]),
                                    vn=vn, dt=dt, per_step=forces)
    rec = np.array(rec)  # (steps, grain, (|F_t|, F_n))
    m = masses(sim)[0]
    for i, vt in enumerate((0.5, 0.3)):
        dvn = snap.vel[i, 1] + vn  # > 0: the floor pushed up
        dvt = snap.vel[i, 0] - vt  # < 0: friction opposed the slip
        assert dvn > 0 and dvt < 0
        assert -dvt <= mu * dvn * (1 + 1e-12)
        ft, fn = rec[:, i, 0], rec[:, i, 1]
        inside = ft < mu * fn * (1 - 1e-12)
        deficit = ((mu * fn - ft) * inside).sum() * dt / m[i]
        if alpha_n == 0:
            assert not inside.any()
            assert -dvt == pytest.approx(mu * dvn, rel=1e-9)
        else:
            pushing = np.flatnonzero(fn > 0)
            stuck = np.flatnonzero(inside)
            # only at the onset: within the first tenth of the steps the floor pushes
            assert len(stuck) > 0 and stuck.max() < pushing[0] + 0.1 * len(pushing)
            assert -dvt == pytest.approx(mu * dvn - deficit, rel=1e-6)
        _, e = spring_dashpot_impact(alpha_n, m[i], sim.scenes[0].k_n, vn)
        # rotation changes the normal motion of a plank only slightly
        assert dvn == pytest.approx((1 + e) * vn, rel=2e-2)
        # the contact point still slides at the end (the slip speed kept its sign)
        r_y = -THIN[1] / 2
        assert snap.vel[i, 0] - snap.vel[i, 2] * r_y > 0


def test_sliding_impact_paper_law_adds_the_dashpot():
    """The paper's sliding force sign(F_e) mu F_n - gamma_t v_t adds the dashpot to the
    Coulomb force: with alpha_t = 0 the impulse ratio is mu, with alpha_t > 0 it is
    larger (the dashpot acts on the slip speed the whole time)."""
    vn, mu = 0.1, 0.8
    ratios = {}
    for alpha_t in (0.0, 0.1):
        _, snap, _ = oblique_impact("paper", 0.0, alpha_t, vt=np.array([0.5, 0.3]), vn=vn)
        ratios[alpha_t] = [-(snap.vel[i, 0] - vt) / (snap.vel[i, 1] + vn)
                           for i, vt in enumerate((0.5, 0.3))]
    assert ratios[0.0] == pytest.approx([mu, mu], rel=1e-9)
    assert all(r > mu * 1.01 for r in ratios[0.1])


def test_sticking_impact_tangential_spring_oscillation():
    """Small tangential speed (v_s0 = 0.3 v_n < mu v_n): the contact sticks, and the
    contact point's slip speed follows the tangential spring, v_s(t) = v_s0 cos(w_t t),
    w_t = sqrt(k_t / m_t), 1/m_t = 1/m + r^2/I (r = h/2: lever of the tangential force).

    While stuck, |F_t| / F_n = (v_s0/v_n) (k_t w_n / (k_n w_t)) sin(w_t t) / sin(w_n t) stays
    below mu up to the slip reversal at w_t t = pi/2. The face's resistance to tilting
    (a flat contact) can only lower the plank's rotation, so w_t lies between
    sqrt(k_t / m) and sqrt(k_t / m_t); for the thin plank they differ by 0.4%.
    Undamped (alpha_n = alpha_t = 0), capped law; grain 0 is a second run at 0.5 v_n.
    """
    vn, mu = 0.1, 0.8
    vs0 = np.array([0.05, 0.03])

    def record(sim, snap, t):
        row = [t]
        for i in range(2):
            k = floor_contact(snap, i)
            if k is None:
                row += [np.nan, np.nan, np.nan]
                continue
            r = snap.contact_points[k] - snap.pos[i]
            slip = snap.vel[i, 0] - snap.vel[i, 2] * r[1]  # contact point's x speed
            row += [slip, snap.contact_ft[k], snap.contact_fn[k]]
        return row

    sim, snap, rec = oblique_impact("capped", 0.0, 0.0, vt=vs0, vn=vn, dt=2e-7,
                                    per_step=record)
    rec = np.array(rec)
    dt = 2e-7
    sc = sim.scenes[0]
    m, inertia = masses(sim)
    for i in range(2):
        t, slip, ft, fn = rec[:, 0], rec[:, 1 + 3 * i], rec[:, 2 + 3 * i], rec[:, 3 + 3 * i]
        m_t = 1.0 / (1.0 / m[i] + (THIN[1] / 2) ** 2 / inertia[i])
        t_rev_lo = 0.5 * math.pi * math.sqrt(m_t / sc.k_t)
        t_rev_hi = 0.5 * math.pi * math.sqrt(m[i] / sc.k_t)
        assert t_rev_hi / t_rev_lo - 1 < 5e-3
        in_contact = np.isfinite(slip)
        first = np.flatnonzero(in_contact)[0]
        rev = first + np.flatnonzero(slip[first:] < 0)[0]
        t_rev = t[rev]  # first step end with the slip reversed
        assert t_rev_lo - 2 * dt <= t_rev <= t_rev_hi + 2 * dt, (i, t_rev, t_rev_lo)
        # stuck (strictly inside the cone) from the onset to the reversal; grain 0
        # (v_s0 / v_n = 0.5) slips in its first step, where F_t / F_n = 2 v_s0 / v_n > mu
        stuck = slice(first + 1, rev)
        assert np.all(np.abs(ft[stuck]) < mu * fn[stuck])
        # and the slip speed is the cosine of the tangential oscillation
        phase = 0.5 * math.pi * t[stuck] / (0.5 * (t_rev_lo + t_rev_hi))
        np.testing.assert_allclose(slip[stuck], vs0[i] * np.cos(phase), rtol=0,
                                   atol=0.02 * vs0[i])
        # later, as F_n -> 0 at the end of the impact, the cone is reached: it slips
        late = np.arange(len(t)) > rev
        assert np.any(late & in_contact & (np.abs(ft) >= mu * fn * (1 - 1e-12)))


# -- incline ------------------------------------------------------------------------

def incline(sliding, angle, mu_wall, alpha_t=0.1, t_end=0.04, dt=2e-6, every=100):
    """Two wide flat blocks on a floor tilted by ``angle`` (gravity g sin a along +x).

    Returns (scene, masses, x0 (2,), samples over the second half: t (K,), x (K, 2),
    vx (K, 2), fn (K, 2), ft (K, 2), and the final snapshot).

    A flat face on the floor acts through one contact point (the overlap centroid): its
    rocking is stiff but hardly damped (the normal dashpot sees only the point's normal
    speed), so a sliding block keeps rocking by a few percent of F_n for tens of ms.
    Accelerations are therefore fitted to x(t) over many samples, not read off two.
    """
    sc = two_grain_scene(f"contact.mu_wall={mu_wall}", f"contact.alpha_t={alpha_t}",
                         sliding=sliding)
    blocks = [(20e-3, 4e-3), (16e-3, 3e-3)]
    sim = Simulation(sc, shapes=[np.stack([rectangle(*b) for b in blocks])])
    m, _ = masses(sim)
    sim.set_gravity(0, G * math.sin(angle), -G * math.cos(angle))
    y = np.array([b[1] / 2 for b in blocks]) - m * G * math.cos(angle) / sc.k_n
    pos0 = np.stack([[X0, X1], y], axis=1)
    sim.set_state(0, pos=pos0)
    t0 = sim.snapshot(0).time
    n = int(round(t_end / dt))
    sim.step(n // 2, dt)
    rows = []
    for _ in range((n - n // 2) // every):
        sim.step(every, dt)
        snap = sim.snapshot(0)
        ks = [floor_contact(snap, i) for i in range(2)]
        rows.append((snap.time - t0, snap.pos[:, 0], snap.vel[:, 0],
                     [snap.contact_fn[k] for k in ks], [snap.contact_ft[k] for k in ks]))
    samples = {name: np.array([r[j] for r in rows])
               for j, name in enumerate(("t", "x", "vx", "fn", "ft"))}
    return sc, m, pos0[:, 0], samples, snap


@pytest.mark.parametrize("sliding", ["paper", "capped"])
def test_block_sticks_below_the_friction_angle(sliding):
    """tan a = 0.73 mu: the blocks stay, held by F_t = m g sin a, F_n = m g cos a; they
    creep only by the elastic tangential displacement ~ m g sin a / k_t (nanometres)."""
    mu = 0.5
    a = math.atan(0.73 * mu)
    sc, m, x0, samples, snap = incline(sliding, a, mu, t_end=0.08, every=4000)
    for i in range(2):
        k = floor_contact(snap, i)
        assert snap.contact_fn[k] == pytest.approx(m[i] * G * math.cos(a), rel=1e-4)
        assert abs(snap.contact_ft[k]) == pytest.approx(m[i] * G * math.sin(a), rel=1e-4)
        assert abs(snap.contact_ft[k]) < 0.8 * mu * snap.contact_fn[k]
        creep = m[i] * G * math.sin(a) / sc.k_t
        assert 0.5 * creep < snap.pos[i, 0] - x0[i] < 2 * creep
        assert np.abs(snap.vel[i]).max() < 1e-7


@pytest.mark.parametrize("sliding, alpha_t", [("capped", 0.1), ("capped", 0.0),
                                              ("paper", 0.0)])
def test_block_slides_above_the_friction_angle_at_g_sin_minus_mu_cos(sliding, alpha_t):
    """tan a = 1.4 mu: acceleration g (sin a - mu cos a), whatever the block's size.

    The capped law keeps |F_t| = mu F_n including the dashpot, so alpha_t does not
    matter; the paper's law matches it only with alpha_t = 0 (see the next test)."""
    mu = 0.5
    a = math.atan(1.4 * mu)
    _, m, x0, smp, snap = incline(sliding, a, mu, alpha_t=alpha_t)
    acc = G * (math.sin(a) - mu * math.cos(a))
    for i in range(2):
        fitted = 2.0 * np.polyfit(smp["t"], smp["x"][:, i], 2)[0]
        assert fitted == pytest.approx(acc, rel=1e-5)
        # sliding: on the cone at every sample, carrying the weight on average
        np.testing.assert_allclose(np.abs(smp["ft"][:, i]), mu * smp["fn"][:, i], rtol=1e-9)
        assert smp["fn"][:, i].mean() == pytest.approx(m[i] * G * math.cos(a), rel=2e-3)
        assert abs(snap.vel[i, 1]) < 1e-5


def test_paper_sliding_law_reaches_the_dashpot_terminal_speed():
    """The paper's sliding force sign(F_e) mu F_n - gamma_t v_t adds the dashpot to the
    Coulomb force, so with alpha_t > 0 a block above the friction angle does not keep
    accelerating: m dv/dt = m g (sin a - mu cos a) - gamma_t v, gamma_t = alpha_t
    sqrt(m k_t), gives v(t) -> v_inf = m g (sin a - mu cos a) / gamma_t with the time
    constant m / gamma_t (under 1 ms here): far below the capped law's g (sin - mu cos) t."""
    mu, alpha_t = 0.5, 0.1
    a = math.atan(1.4 * mu)
    sc, m, x0, smp, snap = incline("paper", a, mu, alpha_t=alpha_t)
    acc = G * (math.sin(a) - mu * math.cos(a))
    for i in range(2):
        gamma_t = alpha_t * math.sqrt(m[i] * sc.k_t)
        tau = m[i] / gamma_t
        assert smp["t"][0] > 20 * tau
        v_inf = m[i] * acc / gamma_t
        assert smp["vx"][:, i].mean() == pytest.approx(v_inf, rel=1e-3)
        fitted = np.polyfit(smp["t"], smp["x"][:, i], 1)[0]  # steady: x linear in t
        assert fitted == pytest.approx(v_inf, rel=1e-3)
        assert smp["vx"][-1, i] < 0.05 * acc * smp["t"][-1]


# -- the symmetry plane ---------------------------------------------------------------

def slide_along_symmetry_plane(*overrides):
    """A block pressed onto the symmetry plane (x = 0) by a horizontal gravity while a
    vertical one pulls it down along the plane, from rest, 10 ms; a second block on the
    floor beside it under the same gravity. Returns (scene, masses, snapshot, g_x, g_y,
    y0, t)."""
    sc = two_grain_scene("contact.alpha_t=0.1", "contact.mu=0.5", "contact.mu_wall=1.2",
                         *overrides)
    # narrow against the plane (the shear's moment, 1 mm x F_t, stays well within what
    # the normal force can balance over the 8 mm face: the block does not tip), flat on
    # the floor
    sim = Simulation(sc, shapes=[np.stack([rectangle(2e-3, 8e-3), rectangle(8e-3, 4e-3)])])
    g_x, g_y = -0.5 * G, -0.5 * G
    sim.set_gravity(0, g_x, g_y)
    y0 = 0.05
    sim.set_state(0, pos=np.array([[1e-3, y0], [X1, 2e-3]]))
    n, dt = 5000, 2e-6
    for _ in range(4):
        sim.step(n // 4, dt)
    m, _ = masses(sim)
    return sc, m, sim.snapshot(0), g_x, g_y, y0, n * dt


def on_symmetry_plane(snap):
    k = np.flatnonzero(snap.contact_pairs[:, 1] == N + SYMMETRY)
    assert len(k) == 1 and snap.contact_pairs[k[0], 0] == 0
    return int(k[0])


def test_symmetry_plane_without_its_dashpot_carries_no_tangential_force():
    """With ``contact.symmetry_dashpot = false`` the block slides down the plane in free
    fall, y = y0 + g_y t^2 / 2, under the paper's sliding law with alpha_t > 0: the
    plane carries no tangential force at all. The block on the floor carries the same
    horizontal push with friction instead (mu_wall 1.2 > 0.5 / 0.5): it stays put, where
    sliding freely it would have gone 0.25 mm."""
    sc, m, snap, g_x, g_y, y0, t = slide_along_symmetry_plane(
        "contact.symmetry_dashpot=false")
    k = on_symmetry_plane(snap)
    assert snap.contact_ft[k] == 0.0
    assert snap.contact_fn[k] == pytest.approx(-m[0] * g_x, rel=1e-3)
    assert snap.pos[0, 1] == pytest.approx(y0 + 0.5 * g_y * t * t, rel=0, abs=1e-12)
    assert snap.vel[0, 1] == pytest.approx(g_y * t, rel=1e-12)
    assert abs(snap.pos[1, 0] - X1) < 1e-6


def test_symmetry_plane_keeps_the_law_s_dashpot_by_default():
    """The default reads the plane as the contact law with mu = 0: under the paper's
    sliding law its dashpot stays, F_t = -gamma_t v_t with gamma_t = alpha_t sqrt(m k_t),
    so the block reaches the terminal speed m g_y / gamma_t (time constant m / gamma_t,
    a fraction of a millisecond) instead of falling freely."""
    sc, m, snap, g_x, g_y, y0, t = slide_along_symmetry_plane()
    assert sc.contact.symmetry_dashpot
    k = on_symmetry_plane(snap)
    gamma_t = sc.contact.alpha_t * math.sqrt(m[0] * sc.k_t)
    assert t > 20 * m[0] / gamma_t
    v_inf = m[0] * g_y / gamma_t
    assert snap.vel[0, 1] == pytest.approx(v_inf, rel=1e-3)
    assert abs(snap.contact_ft[k]) == pytest.approx(m[0] * abs(g_y), rel=1e-3)
    assert abs(snap.angle[0]) < 1e-3 and abs(snap.vel[0, 2]) < 1e-3
