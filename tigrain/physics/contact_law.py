"""The paper's contact law (label ``eqa4``): linear spring-dashpot with Coulomb sliding.

Conventions: the normal ``n`` points from body P to body Q, ``t = perp(n)``; ``v_rel`` is
the velocity of Q's material point at the contact minus P's. ``v_n = v_rel . n`` is the
separation rate (> 0 opening), ``v_t = v_rel . t``. Forces returned act on Q (P gets the
opposite):

* normal ``F_n = k_n u_n - gamma_n v_n``, clamped at 0 (never attractive);
* tangential spring ``u_t`` accumulates ``v_t dt`` from the moment the contact formed
  (the per-contact history), elastic force ``F_t^e = -k_t u_t``;
* sticking: ``F_t = F_t^e - gamma_t v_t`` while ``|F_t| <= mu F_n``;
* sliding, ``sliding='paper'``: ``F_t = sign(F_t^e) mu F_n - gamma_t v_t`` (eqa4 as
  printed; the dashpot adds to the Coulomb force), the spring reset to ``|k_t u_t| = mu F_n``;
  the contact slides when the trial force ``|F_t^e - gamma_t v_t|`` exceeds ``mu F_n``.
  Under the sleeper a bed at mu = 2 keeps creeping with this law (and with the slip
  decided on ``|F_t^e|`` alone), where the capped law lets it come to rest
  (``tests/test_hard_cases.py``);
  ``sliding='capped'``: ``F_t = sign(F_t) mu F_n`` (the total force never exceeds the cone),
  the spring reset to carry it.

``gamma = alpha sqrt(m k)`` with ``m`` the pair's reduced mass (the grain's mass against a
boundary), computed by the caller.
"""


import taichi as ti

from .geometry import fmax


@ti.func
def normal_force(depth, v_n, k_n, gamma_n):
    """``max(0, k_n u_n - gamma_n v_n)``, N."""
    return fmax(0.0, k_n * depth - gamma_n * v_n)


@ti.func
def tangential_force(u_t, v_t, f_n, k_t, gamma_t, mu, dt, sliding: ti.template()):
    """Tangential force on Q and the updated spring ``u_t`` (m).

    Returns ``(f_t, u_t_new, slip, w_slip)``: ``slip`` is 1 when the contact slides, and
    ``w_slip`` the energy the sliding dissipates this step, J: the spring force after the
    return times the plastic displacement ``u_trial - u_t_new`` (the elastic-plastic
    reading; the dashpot's ``gamma_t v_t^2 dt`` is separate).
    """
    u_trial = u_t + v_t * dt
    u = u_trial
    f_e = -k_t * u
    f_t = f_e - gamma_t * v_t
    slip = 0
    w_slip = 0.0
    limit = mu * f_n
    if ti.abs(f_t) > limit:
        slip = 1
        sgn = 1.0 if f_e >= 0.0 else -1.0
        if ti.static(sliding == "paper"):
            f_t = sgn * limit - gamma_t * v_t
            u = -sgn * limit / k_t
        else:
            sgn_t = 1.0 if f_t >= 0.0 else -1.0
            f_t = sgn_t * limit
            u = -f_t / k_t
        w_slip = k_t * (u_trial - u) * u
    return f_t, u, slip, w_slip
