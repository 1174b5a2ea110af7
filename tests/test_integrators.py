"""Convergence orders of the integrators, on a smooth oscillator and on a contact.

1. The integrator funcs of ``tigrain.physics.integrators`` drive a damped (and an undamped)
   oscillator x'' = -w^2 x - 2 zeta w x' in a tiny serial Taichi kernel; the error at
   T = 1 s against the exact solution gives the global order (least-squares slope over
   dt = 8e-3, 4e-3, 2e-3, 1e-3 s; w = 10 rad/s; exact initial derivatives). Measured::

       zeta   verlet  gear4  gear5              gear6
       0.3    2.02    3.01   4.56 (4.74->4.39)  5.04
       0.0    2.00    3.96   5.07               5.91

   Gear with k stored values has order k for a velocity-independent force and k - 1
   with damping (gear5's local order still falls towards 4 over this range). Velocity
   Verlet is second order with and without damping: the dashpot sees the end-of-step
   velocity extrapolated with the old acceleration (with the half-step velocity it
   measured 1.03).

2. A head-on elastic collision of two grains (flat faces, force along the line of
   centres, no damping, no friction, no gravity) in the Engine: momentum is conserved
   to round-off by every scheme (equal and opposite forces). The kinetic energy after
   the collision has an error set by *where the contact starts and ends within a
   step*: the force switches on and off at step ends, a kink every scheme integrates
   at second order. Measured relative energy errors, dt = T_c / (N + delta) with T_c
   = pi sqrt(mu / k) the contact duration and the onset at mid-step::

       generic phase (delta = 0.4: the contact ends at 0.9 of a step)
       N        40        80        160       320      order
       verlet   5.5e-04   1.4e-04   3.6e-05   9.2e-06  1.98
       gear4    5.8e-04   1.5e-04   3.7e-05   9.2e-06  2.00
       gear5    5.8e-04   1.5e-04   3.7e-05   9.2e-06  2.00
       gear6    5.8e-04   1.5e-04   3.7e-05   9.2e-06  2.00

       symmetric phase (delta = 0: onset and end both at mid-step, their errors cancel)
       verlet   3.9e-07   2.4e-08   1.5e-09   1.1e-10  4.0
       gear4    4.2e-06   2.5e-07   1.5e-08   9.3e-10  4.0
       gear5    1.6e-07   2.5e-10   3.3e-10   1.5e-12  (near round-off from N = 80)
       gear6    1.5e-07   1.1e-08   7.6e-10   2.9e-11  3.9 (from N = 80)

   so a contact's energy error is O(dt^2) for every scheme unless the step grid is
   aligned with the contact, and the scheme's own order shows only then.
"""

import math

import numpy as np
import pytest
import taichi as ti

from conftest import rectangle, two_grain_scene
from tigrain import runtime
from tigrain.physics.integrators import gear_correct, gear_predict, verlet_correct, verlet_predict
from tigrain.protocol.simulation import Simulation

vec3 = ti.math.vec3


# -- 1. the integrator funcs on an oscillator ------------------------------------------

@ti.kernel
def oscillate(values: ti.template(), dt: ti.f64, n: ti.i32, w: ti.f64, z: ti.f64,
              x0: ti.f64, v0: ti.f64) -> ti.f64:
    """x(n dt) of x'' = -w^2 x - 2 z w x'; values = 0 is velocity Verlet, 4-6 Gear."""
    q = vec3(x0, 0.0, 0.0)
    v = vec3(v0, 0.0, 0.0)
    a = -w * w * q - 2.0 * z * w * v
    # exact higher derivatives, those a k-value scheme does not store stay zero
    d3 = vec3(0.0)
    d4 = vec3(0.0)
    d5 = vec3(0.0)
    if ti.static(values >= 4):
        d3 = -w * w * v - 2.0 * z * w * a
    if ti.static(values >= 5):
        d4 = -w * w * a - 2.0 * z * w * d3
    if ti.static(values >= 6):
        d5 = -w * w * d3 - 2.0 * z * w * d4
    ti.loop_config(serialize=True)
    for _ in range(n):
        if ti.static(values == 0):
            q, v_est = verlet_predict(q, v, a, dt)
            a_new = -w * w * q - 2.0 * z * w * v_est
            v = verlet_correct(v_est, a, a_new, dt)
            a = a_new
        else:
            qp, vp, ap, d3p, d4p, d5p = gear_predict(q, v, a, d3, d4, d5, dt)
            a_new = -w * w * qp - 2.0 * z * w * vp
            q, v, a, d3, d4, d5 = gear_correct(qp, vp, ap, d3p, d4p, d5p, a_new, dt, values)
    return q[0]


def exact(t, w, z, x0, v0):
    wd = w * math.sqrt(1 - z * z)
    return math.exp(-z * w * t) * (x0 * math.cos(wd * t) + (v0 + z * w * x0) / wd
                                   * math.sin(wd * t))


def observed_order(dts, errors):
    """Least-squares slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


ORDERS = {  # (values, zeta): (lower, upper) bounds on the measured order; 0 is Verlet
    (0, 0.3): (1.9, 2.1), (4, 0.3): (2.9, 3.1), (5, 0.3): (3.9, 4.8), (6, 0.3): (4.8, 5.2),
    (0, 0.0): (1.9, 2.1), (4, 0.0): (3.8, 4.1), (5, 0.0): (4.8, 5.3), (6, 0.0): (5.7, 6.2),
}


@pytest.mark.parametrize("values, zeta", sorted(ORDERS))
def test_integrator_order_on_an_oscillator(values, zeta):
    runtime.init(once=True)
    w, T, x0, v0 = 10.0, 1.0, 1.0, -2.0
    dts = np.array([8e-3, 4e-3, 2e-3, 1e-3])
    ref = exact(T, w, zeta, x0, v0)
    errors = [abs(oscillate(values, dt, int(round(T / dt)), w, zeta, x0, v0) - ref)
              for dt in dts]
    order = observed_order(dts, errors)
    print(f"values {values} zeta {zeta}: errors {errors} order {order:.2f}")
    lo, hi = ORDERS[values, zeta]
    assert lo <= order <= hi
    assert errors[-1] < 1e-3  # and accurate in absolute terms


# -- 2. a head-on elastic collision in the Engine ---------------------------------------

SCHEMES = {"verlet": ("verlet", 5), "gear4": ("gear", 4), "gear5": ("gear", 5),
           "gear6": ("gear", 6)}
N_STEPS = (40, 80, 160, 320)


def collide(scheme, deltas):
    """Energy and momentum errors after a head-on collision for dt = T_c / (N + delta).

    Grain 0 (8 x 4 mm) moves at v0 into grain 1 (8 x 6 mm, same height, at rest): the
    overlap's crossing points lie on grain 1's face, so the force is along x through
    both centroids. Returns {delta: (dE/E rows over N_STEPS, dp/p rows, final velocities)}
    and the masses.
    """
    integrator, values = SCHEMES[scheme]
    sc = two_grain_scene("contact.alpha_n=0", "contact.alpha_t=0", "contact.mu=0",
                         "contact.mu_wall=0", f"solver.gear_values={values}",
                         integrator=integrator)
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(8e-3, 6e-3)])])
    g = sim.states[0].grains
    m, inertia = g["mass"], g["inertia"]
    reduced = m[0] * m[1] / (m[0] + m[1])
    t_contact = math.pi * math.sqrt(reduced / sc.k_n)
    v0 = 0.1
    e0, p0 = 0.5 * m[0] * v0 * v0, m[0] * v0
    out = {}
    for delta in deltas:
        rows_e, rows_p, vels = [], [], []
        for n in N_STEPS:
            dt = t_contact / (n + delta)
            sim.set_gravity(0, 0.0, 0.0)
            gap = v0 * dt * 5.5  # the faces meet in the middle of step 6
            sim.set_state(0, pos=np.array([[0.03, 0.3], [0.03 + 8e-3 + gap, 0.3]]),
                          vel=np.array([[v0, 0.0], [0.0, 0.0]]))
            sim.step(n + 30, dt)
            snap = sim.snapshot(0)
            assert len(snap.contact_pairs) == 0  # over
            v = snap.vel
            e = 0.5 * (m * (v[:, 0] ** 2 + v[:, 1] ** 2)).sum() + 0.5 * (inertia * v[:, 2] ** 2).sum()
            rows_e.append(abs(e / e0 - 1))
            rows_p.append(np.hypot((m * v[:, 0]).sum() - p0, (m * v[:, 1]).sum()) / p0)
            vels.append(v.copy())
        out[delta] = (np.array(rows_e), np.array(rows_p), vels)
    return out, m


@pytest.fixture(scope="module", params=sorted(SCHEMES))
def collision(request):
    return request.param, *collide(request.param, deltas=(0.4, 0.0))


def test_collision_conserves_momentum_to_round_off(collision):
    scheme, runs, m = collision
    for delta, (_, dp, vels) in runs.items():
        assert dp.max() < 1e-13, (scheme, delta, dp)
        for v in vels:
            assert np.abs(v[:, 1:]).max() < 1e-12  # no lateral motion, no spin


def test_collision_ends_at_the_elastic_velocities(collision):
    """Equal and opposite impulses of an elastic collision: v0' = (m0 - m1)/(m0 + m1) v0,
    v1' = 2 m0 / (m0 + m1) v0."""
    scheme, runs, m = collision
    v0 = 0.1
    elastic = np.array([(m[0] - m[1]) / (m[0] + m[1]), 2 * m[0] / (m[0] + m[1])]) * v0
    dE, _, vels = runs[0.4]
    np.testing.assert_allclose(vels[-1][:, 0], elastic, rtol=0, atol=1e-5 * v0)
    # the velocity error is of the size the energy error says
    err = np.abs(vels[-1][:, 0] - elastic).max() / v0
    assert err < 10 * dE[-1]


def test_collision_energy_error_is_second_order_for_a_generic_contact_phase(collision):
    scheme, runs, _ = collision
    dE = runs[0.4][0]
    dts = 1.0 / (np.array(N_STEPS) + 0.4)
    order = observed_order(dts, dE)
    print(f"{scheme} generic phase: dE/E {dE} order {order:.2f}")
    assert 1.9 <= order <= 2.1
    assert dE[-1] < 2e-5


def test_collision_energy_error_at_the_scheme_order_when_the_phase_is_symmetric(collision):
    scheme, runs, _ = collision
    dE = runs[0.0][0]
    print(f"{scheme} symmetric phase: dE/E {dE}")
    assert np.all(dE < runs[0.4][0])  # far below the generic phase's error
    if scheme == "gear5":
        # already at 1e-7 for 40 steps a contact, then at round-off level
        assert dE[0] < 3e-7 and dE[1:].max() < 1e-9
        return
    dts = 1.0 / np.array(N_STEPS)
    first = 1 if scheme == "gear6" else 0  # gear6 enters its asymptotic range at N = 80
    order = observed_order(dts[first:], dE[first:])
    assert 3.7 <= order <= 4.4, (scheme, order, dE)
