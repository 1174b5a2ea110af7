"""Energy bookkeeping of a run: the balance the engine's energy channels must close.

With ``record.energy = true`` the engine samples, per scene (J):

* ``kinetic`` (grains, translation and rotation) and ``sleeper_kinetic``;
* ``potential``: the grains' gravitational energy ``-sum m g.x``;
* ``elastic``: the work stored in the contacts' normal springs since each contact formed
  plus ``1/2 k_t u_t^2`` of the tangential springs. The normal overlap ``u_n`` (overlap
  area / contact segment) is not a potential of the grains' positions, so the stored
  energy is integrated from the spring's power ``-k_n u_n v_n`` instead of read off
  ``1/2 k_n u_n^2`` (exact for two faces, half the truth for a vertex in a face);
* cumulative since the load started: ``work_load`` (the prescribed force on the
  sleeper), ``work_gravity_sleeper``, ``dissipated_viscous`` (the dashpots, including
  the normal spring's power while the force is clamped at zero, and the rocking
  moment) and ``dissipated_friction`` (Coulomb sliding, the spring force times the
  plastic slip, and the tangential spring energy an opening contact takes away) and
  ``contact_residual``: the work a contact's normal spring still holds when it opens.
  For a potential force that is ~0; the paper's force (``k_n u_n`` with ``u_n`` the
  overlap area over the contact segment, applied at the segment's middle) is not the
  gradient of one, so a long-lived contact of a turning grain ends with a residual of
  either sign: the law's own non-conservative work, not a numerical error.

The balance ``d(kinetic + sleeper_kinetic + potential + elastic) = d(work_load +
work_gravity_sleeper - dissipated_viscous - dissipated_friction - contact_residual)``
holds up to the integrator's error; :func:`balance_error` is the difference, from the
first sample.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: Sampled channels of the mechanical energy (J).
STORED = ("kinetic", "sleeper_kinetic", "potential", "elastic")
#: Cumulative exchanges with the outside (+) and losses (-), J.
EXCHANGED = (("work_load", 1.0), ("work_gravity_sleeper", 1.0),
             ("dissipated_viscous", -1.0), ("dissipated_friction", -1.0),
             ("contact_residual", -1.0))
#: Every channel the balance reads.
CHANNELS = STORED + tuple(k for k, _ in EXCHANGED)


def mechanical_energy(ch: Mapping[str, np.ndarray]) -> np.ndarray:
    """Kinetic, gravitational and elastic energy of grains and sleeper, J."""
    return sum(np.asarray(ch[k], dtype=float) for k in STORED)


def net_work(ch: Mapping[str, np.ndarray]) -> np.ndarray:
    """Work of the load and of gravity on the sleeper less what was dissipated, J."""
    return sum(sign * np.asarray(ch[k], dtype=float) for k, sign in EXCHANGED)


def balance_error(ch: Mapping[str, np.ndarray], reference: Mapping[str, float] | None = None
                  ) -> np.ndarray:
    """``(E(t) - E(t0)) - (W(t) - W(t0))`` per sample, J.

    ``t0`` is the ``reference`` sample (a mapping of the same channels, scalars) or, by
    default, the first sample of ``ch``. Positive: the system holds more energy than its
    exchanges explain (energy created), negative: energy lost unaccounted.
    """
    e = mechanical_energy(ch)
    w = net_work(ch)
    if reference is None:
        e0, w0 = e[0], w[0]
    else:
        e0 = float(mechanical_energy(reference))
        w0 = float(net_work(reference))
    return (e - e0) - (w - w0)


def energy_through(ch: Mapping[str, np.ndarray]) -> float:
    """Energy the load and gravity put through the system over ``ch``, J: the range of
    their work plus what was dissipated (the scale a balance error is judged against)."""
    work = np.asarray(ch["work_load"], dtype=float) + np.asarray(ch["work_gravity_sleeper"], dtype=float)
    dissipated = (np.asarray(ch["dissipated_viscous"], dtype=float)
                  + np.asarray(ch["dissipated_friction"], dtype=float))
    return float(np.ptp(work) + dissipated[-1] - dissipated[0])
