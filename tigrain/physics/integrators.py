"""Time integrators as pure ``ti.func`` s on one body's generalised coordinates.

A body's state is ``q = (x, y, angle)`` with its time derivatives; the same functions
advance grains (vec3) and the sleeper (its vertical coordinate as a vec3 with two zeros).

* ``gear``: Gear's predictor-corrector (Allen & Tildesley, *Computer Simulation of
  Liquids*, 1987, sec. 3.2) with 4, 5 or 6 stored values (q and its derivatives up to
  order values-1, kept unscaled here). One force evaluation a step at the predicted state;
  the corrector spreads the acceleration error over the derivatives. Its global error is
  of order values-1 when forces depend on velocity (damping), as measured in
  ``tests/test_integrators.py``.
* ``verlet``: velocity Verlet (kick-drift-kick); symplectic without damping. Velocity-
  dependent forces (the dashpots) see ``v(t) + dt a(t)``, the end-of-step velocity
  extrapolated with the old acceleration, and the second kick corrects it: second
  order with damping too (the half-step velocity would make it first order).
"""


import taichi as ti

#: Gear corrector coefficients for second-order equations, by number of stored values.
GEAR_COEFFICIENTS = {
    4: (1.0 / 6.0, 5.0 / 6.0, 1.0, 1.0 / 3.0, 0.0, 0.0),
    5: (19.0 / 120.0, 3.0 / 4.0, 1.0, 1.0 / 2.0, 1.0 / 12.0, 0.0),
    6: (3.0 / 20.0, 251.0 / 360.0, 1.0, 11.0 / 18.0, 1.0 / 6.0, 1.0 / 60.0),
}

INTEGRATORS = ("gear", "verlet")


@ti.func
def gear_predict(q, v, a, d3, d4, d5, dt):
    """Taylor predictor of all stored derivatives; unused higher ones stay zero."""
    h2 = dt * dt
    q_p = q + dt * v + h2 / 2.0 * a + h2 * dt / 6.0 * d3 + h2 * h2 / 24.0 * d4 \
        + h2 * h2 * dt / 120.0 * d5
    v_p = v + dt * a + h2 / 2.0 * d3 + h2 * dt / 6.0 * d4 + h2 * h2 / 24.0 * d5
    a_p = a + dt * d3 + h2 / 2.0 * d4 + h2 * dt / 6.0 * d5
    d3_p = d3 + dt * d4 + h2 / 2.0 * d5
    d4_p = d4 + dt * d5
    return q_p, v_p, a_p, d3_p, d4_p, d5


@ti.func
def gear_correct(q, v, a, d3, d4, d5, a_new, dt, values: ti.template()):
    """Corrector: ``r_k += c_k (dt^2/2)(a_new - a_p)`` in scaled form, written unscaled."""
    c = ti.static(GEAR_COEFFICIENTS[values])
    da = a_new - a
    q_c = q + c[0] * dt * dt / 2.0 * da
    v_c = v + c[1] * dt / 2.0 * da
    a_c = a + c[2] * da
    d3_c = d3 + c[3] * 3.0 / dt * da
    d4_c = d4
    d5_c = d5
    if ti.static(values >= 5):
        d4_c = d4 + c[4] * 12.0 / (dt * dt) * da
    if ti.static(values >= 6):
        d5_c = d5 + c[5] * 60.0 / (dt * dt * dt) * da
    return q_c, v_c, a_c, d3_c, d4_c, d5_c


@ti.func
def verlet_predict(q, v, a, dt):
    """Half kick and drift: returns (q(t+dt), v(t) + dt a(t)), the velocity the forces see."""
    v_half = v + 0.5 * dt * a
    return q + dt * v_half, v_half + 0.5 * dt * a


@ti.func
def verlet_correct(v_est, a_old, a_new, dt):
    """Second half kick: v(t+dt) = v_half + dt/2 a_new, written from the estimate."""
    return v_est + 0.5 * dt * (a_new - a_old)
