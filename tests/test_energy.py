"""Energy bookkeeping: each channel against a closed form, and the balance on a loaded bed.

The balance (``tigrain.engine.energy``) is ``d(E_kin + E_pot + E_el) = d(W_load + W_g,sleeper -
D_visc - D_fric)``. Measured with the default Verlet scheme (``python -m pytest -s
tests/test_energy.py`` prints them):

* a face-on-face impact without gravity or friction: the dashpot's dissipation is the
  kinetic energy lost to 0.14 %, and so is the largest balance error during the impact
  (the first step of a contact, which starts within the step, carries most of it);
* a face resting under gravity stores ``1/2 k_n u^2`` to 0.4 %;
* a spinning hexagon landing on a corner with friction: balance error 0.4 % of the
  energy dissipated;
* ``quick.toml``, 3 load cycles at dt = 2e-6 s: 0.86 % of the range of the load's work
  (0.16 % at 1e-6 s, 0.04 % at 4e-6 s, 0.66 % with Gear at 2e-6 s; each dt deposits
  another bed, and the error comes from a few fast impacts rather than from a smooth
  truncation error, so it does not fall steadily with dt).

The tolerances below are about twice these.
"""

import numpy as np
import pytest

from conftest import TWO_GRAINS, rectangle
from tigrain.engine.energy import balance_error
from tigrain.scene import G, load_scene
from tigrain.physics.shapes import centred, ellipse_hexagon
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation

ENERGY = (*TWO_GRAINS, "record.energy=true", "solver.integrator=verlet",
          "contact.sliding=paper")
X0, X1 = 0.02, 0.05


def steps(sim, n_samples, n_steps, dt=None):
    """Sample channels of ``n_samples`` samples of ``n_steps`` steps each, as arrays."""
    rows = [sim.step(n_steps, dt)[0] for _ in range(n_samples)]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_face_impact_dissipation_is_the_kinetic_energy_lost():
    sc = load_scene(None, [*ENERGY, "contact.alpha_n=0.3", "contact.alpha_t=0",
                           "contact.mu=0", "contact.mu_wall=0"])
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(12e-3, 3e-3)])])
    m = sim.states[0].grains["mass"]
    v0 = np.array([0.1, 0.3])
    sim.set_gravity(0, 0.0, 0.0)
    sim.set_state(0, pos=np.array([[X0, 2e-3 + 1e-6], [X1, 1.5e-3 + 1e-6]]),
                  vel=np.stack([[0.0, 0.0], -v0], axis=1))
    first = steps(sim, 1, 1)
    ch = steps(sim, 100, 20)
    assert ch["contacts"][-1] == 0 and ch["boundary_contacts"][-1] == 0
    v1 = sim.snapshot(0).vel[:, 1]
    assert np.all(v1 > 0)  # both bounced
    lost = 0.5 * (m * (v0 ** 2 - v1 ** 2)).sum()
    dissipated = ch["dissipated_viscous"][-1] - first["dissipated_viscous"][0]
    err = balance_error(ch, {k: v[0] for k, v in first.items()})
    print(f"face impact: dissipated {dissipated:.6e} J, kinetic energy lost {lost:.6e} J, "
          f"balance error {np.abs(err).max():.2e} J")
    assert dissipated == pytest.approx(lost, rel=3e-3)
    assert np.abs(err).max() < 3e-3 * lost
    assert ch["dissipated_friction"][-1] == 0.0
    assert ch["elastic"][-1] == pytest.approx(0.0, abs=1e-15)


def test_resting_face_stores_the_spring_energy():
    """Settled on a face under gravity: the stored work is 1/2 k_n u^2 with u = m g / k_n."""
    sc = load_scene(None, [*ENERGY, "contact.alpha_n=0.8", "contact.mu=0.5",
                           "contact.mu_wall=0.5"])
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(12e-3, 3e-3)])])
    m = sim.states[0].grains["mass"]
    sim.set_state(0, pos=np.array([[X0, 2e-3 + 2e-6], [X1, 1.5e-3 + 5e-6]]))
    ch = steps(sim, 50, 1000)
    assert ch["kinetic"][-1] < 1e-18
    expect = (0.5 * (m * G) ** 2 / sc.k_n).sum()
    print(f"resting faces: stored {ch['elastic'][-1]:.6e} J, 1/2 k u^2 = {expect:.6e} J")
    assert ch["elastic"][-1] == pytest.approx(expect, rel=1e-2)
    err = balance_error(ch)
    assert np.abs(err).max() < 1e-3 * ch["dissipated_viscous"][-1]


def test_spinning_corner_impact_with_friction_balances():
    sc = load_scene(None, [*ENERGY, "contact.alpha_n=0.8", "contact.mu=0.5",
                           "contact.mu_wall=0.5"])
    hexagon = centred(ellipse_hexagon(5e-3, 2e-3, 0.3))[0]
    sim = Simulation(sc, shapes=[np.stack([hexagon, hexagon])])
    sim.set_state(0, pos=np.array([[X0, 2.9e-3], [X1, 0.1]]),
                  vel=np.array([[0.05, -0.3], [0.0, 0.0]]), omega=np.array([8.0, 0.0]))
    ch = steps(sim, 300, 10)
    dissipated = ch["dissipated_viscous"][-1] + ch["dissipated_friction"][-1]
    err = balance_error(ch)
    print(f"corner impact: dissipated {dissipated:.4e} J (friction "
          f"{ch['dissipated_friction'][-1]:.3e}), balance error {np.abs(err).max():.2e} J "
          f"= {np.abs(err).max() / dissipated:.2%}")
    assert ch["dissipated_friction"][-1] > 0.05 * dissipated  # it slid
    assert np.abs(err).max() < 0.015 * dissipated


def test_loaded_bed_balance_closes():
    """quick.toml, 3 cycles: |balance error| under 1 % of the range of the load's work (0.13 %
    measured, with the normal work opening contacts leave booked as contact_residual)."""
    sc = load_scene("assets/scenes/quick.toml", ["load.cycles=3", "record.energy=true"])
    obs = SampleLog()
    sim = Simulation(sc, observer=obs)
    sim.setup()
    sim.load_cycles(3)
    ch = obs.channels()
    err = balance_error(ch)
    scale = np.ptp(ch["work_load"])
    dissipated = ch["dissipated_viscous"][-1] + ch["dissipated_friction"][-1]
    print(f"quick.toml: load work range {scale:.4e} J, dissipated {dissipated:.4e} J, "
          f"max |balance error| {np.abs(err).max():.3e} J = {np.abs(err).max() / scale:.2%}")
    assert dissipated > 0.1 * scale
    assert np.abs(err).max() < 0.01 * scale
