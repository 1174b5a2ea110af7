"""The set-up phases' local damping (``protocol.settle_damping``) against its closed form,
and its reach: compiled in only when a scene asks for it, on in deposition and static
load, off in the loading.

Closed form (Cundall's local damping on a linear oscillator, no dashpot): moving towards
the equilibrium the restoring force is (1 - alpha) k x, moving away (1 + alpha) k x, so
each half swing keeps sqrt((1 - alpha) / (1 + alpha)) of the amplitude and a whole cycle
(1 - alpha) / (1 + alpha).
"""

import math

import numpy as np
import pytest

from conftest import bed_scene, rectangle
from tigrain.engine import N_PARAMS, Engine
from tigrain.errors import SceneError
from tigrain.scene import G, load_scene
from tigrain.protocol.simulation import Simulation
from tigrain.protocol.checkpoint import read_state

# two grains, no sleeper, no dashpot, no friction: a flat face bouncing on the floor's spring
DAMPED = ("grains.count=2", "sleeper.enabled=false", "record.openings=false",
          "contact.friction=off", "contact.mu=0", "contact.mu_wall=0", "contact.alpha_n=0",
          "contact.alpha_t=0", "protocol.settle_damping=0.5")


def swing_peaks(alpha: float, cycles: int = 4, dt: float = 2e-7):
    """The successive extreme displacements from equilibrium of a rectangle (8 x 4 mm)
    and a heavier one (12 x 6 mm) resting on a face, released from half their static
    overlap below equilibrium at rest, with ``P_DAMP`` = ``alpha``."""
    sc = load_scene(None, list(DAMPED))
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(12e-3, 6e-3)])])
    m = sim.states[0].grains["mass"]
    sag = m * G / sc.k_n  # static overlap
    y_eq = np.array([2e-3, 3e-3]) - sag
    sim.set_state(0, pos=np.stack([[0.02, 0.05], y_eq - 0.5 * sag], axis=1))
    sim.params[0, Engine.P_DAMP] = alpha
    sim.push_params()
    period = 2 * math.pi * math.sqrt(m.max() / sc.k_n)
    n = int(cycles * period / dt / 4)  # samples of 4 steps
    ys = np.empty((n, 2))
    for k in range(n):
        sim.step(4, dt)
        ys[k] = sim.engine.read("grain_q", 0)[:, 1]
    peaks = []
    for i in range(2):
        d = ys[:, i] - y_eq[i]
        turn = np.flatnonzero(np.sign(np.diff(d[1:])) != np.sign(np.diff(d[:-1]))) + 1
        peaks.append(np.abs(d[turn]))
    return sag, peaks


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_local_damping_keeps_the_closed_form_share_of_each_swing(alpha):
    sag, peaks = swing_peaks(alpha)
    share = math.sqrt((1 - alpha) / (1 + alpha))
    for i in range(2):
        p = peaks[i]
        assert len(p) >= 4
        assert p[0] == pytest.approx(0.5 * sag[i] * share, rel=5e-3)  # the first swing out
        np.testing.assert_allclose(p[1:4] / p[:3], share, rtol=5e-3)


def deposit_watching_damping(sim):
    """Deposit ``sim``'s bed; returns the engine's ``P_DAMP`` at each advance of it."""
    seen = []
    real_advance = sim._advance

    def advance(n, steps):
        seen.append(sim.engine.param.to_numpy()[0, Engine.P_DAMP])
        return real_advance(n, steps)

    sim._advance = advance
    sim.deposit()
    return np.array(seen)


def test_settle_damping_comes_on_after_its_delay_and_goes_off_with_the_phase():
    """A 60-grain bed: the damping is compiled in only when a scene asks for it; it comes
    on ``damping_after`` into the deposition and is off after it (host and engine); a
    deposition done before ``damping_after`` is the undamped one to the bit."""
    plain = Simulation(bed_scene())
    assert not plain.layout.settle_damping
    plain.deposit()
    q_plain = plain.engine.read("grain_q", 0)
    took = plain.states[0].deposition["time"]
    assert took < 1.0

    late = Simulation(bed_scene("protocol.settle_damping=0.7"))  # on after 1 s
    assert late.layout.settle_damping
    assert not deposit_watching_damping(late).any()
    np.testing.assert_array_equal(late.engine.read("grain_q", 0), q_plain)
    assert "damped_from" not in late.states[0].deposition

    soon = Simulation(bed_scene("protocol.settle_damping=0.7", "protocol.damping_after=0.02"))
    seen = deposit_watching_damping(soon)
    interval = soon.scenes[0].protocol.sample_interval
    first = int(np.argmax(seen > 0))  # advances before the delay are undamped, then all
    assert first in (round(0.02 / interval), round(0.02 / interval) + 1)  # (sums' round-off)
    assert (seen[:first] == 0.0).all() and (seen[first:] == 0.7).all()
    assert soon.states[0].deposition["damped_from"] == pytest.approx(first * interval)
    assert soon.params[0, Engine.P_DAMP] == 0.0
    assert soon.engine.param.to_numpy()[0, Engine.P_DAMP] == 0.0
    assert soon.states[0].deposition["v_rms"] < soon.scenes[0].protocol.v_rms


@pytest.mark.parametrize("value", [1.0, -0.1, 1.5])
def test_settle_damping_outside_zero_to_one_is_refused(value):
    with pytest.raises(SceneError, match=r"protocol\.settle_damping.*\[0, 1\)"):
        load_scene(None, [f"protocol.settle_damping={value}"])


def test_a_damping_that_would_never_act_is_refused():
    with pytest.raises(SceneError, match=r"protocol\.damping_after.*below protocol\.max_time"):
        load_scene(None, ["protocol.settle_damping=0.7", "protocol.damping_after=2.0"])
    load_scene(None, ["protocol.damping_after=2.0"])  # no damping: nothing to act


def test_a_checkpoint_written_before_the_damping_reads_with_it_off(tmp_path):
    """A checkpoint's parameter rows written with fewer parameters (25, before
    ``P_DAMP``) come back padded with zeros: the later parameters off (the damping, and
    ``P_LOAD_FORM`` at 0, the sine, which every load was before that key)."""
    sc = load_scene(None, list(DAMPED))
    sim = Simulation(sc, shapes=[np.stack([rectangle(8e-3, 4e-3), rectangle(12e-3, 6e-3)])])
    path = tmp_path / "state.npz"
    sim.params[0, Engine.P_DAMP] = 0.5
    sim.save_checkpoint(path)
    with np.load(path) as data:
        content = {k: data[k] for k in data.files}
    content["params"] = content["params"][:, :Engine.P_DAMP]
    np.savez(path, **content)
    _, _, params = read_state(path, 1)
    assert params.shape == (1, N_PARAMS)
    assert params[0, Engine.P_DAMP] == 0.0 and params[0, Engine.P_LOAD_FORM] == 0.0
    np.testing.assert_array_equal(params[0, :Engine.P_DAMP], sim.params[0, :Engine.P_DAMP])


def test_a_damped_set_up_is_in_the_recording(tmp_path):
    """``quick.toml`` with the damping on from 1 ms into each set-up phase: the recording's
    properties say when it came on, and the sweep's row reads it as damped."""
    from analysis.io import load_run
    from apps import cli
    from analysis.readings import setup_damped

    from pathlib import Path

    quick = Path(__file__).parents[1] / "assets" / "scenes" / "quick.toml"
    out = tmp_path / "damped.rrd"
    assert cli.main(["run", str(quick), "--cycles", "1", "-o", str(out),
                     "--set", "protocol.settle_damping=0.7",
                     "--set", "protocol.damping_after=0.001", "--no-progress"]) == 0
    props = load_run(out).properties
    for phase in ("deposition", "static"):
        assert 0.001 <= props[f"setup.{phase}_damped_from_s"] < 0.0016  # the first check past it
        assert props[f"setup.{phase}_time_s"] > props[f"setup.{phase}_damped_from_s"]
    assert setup_damped(props) is True
    assert setup_damped({}) is None
