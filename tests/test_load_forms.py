"""The three forms of the cyclic load (``load.form``, docs/model.md "The load").

* Each form's recorded force ``F(t)`` is its formula at the recorded time, in one batch
  whose scenes differ only in the form (it is a run-time key).
* ``haversine`` and ``clipped`` never pull the sleeper up; ``sine`` does once ``dF > F0``.
* Under each form the engine's whole step follows the numpy reference of
  ``tests/reference_dem.py``, which writes the load from docs/model.md on its own.
* ``sine`` keeps the bits of the code before the key existed (a stored run of that code).
* An unknown form is refused, naming the key and the allowed values.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

import test_reference_dem as refdem
from tigrain.errors import SceneError
from tigrain.scene import load_scene
from tigrain.protocol.simulation import Simulation

FORMS = ("sine", "haversine", "clipped")
DATA = Path(__file__).parent / "data"
F0, DF, FREQ = 20.0, 60.0, 250.0  # N, N, Hz: dF > F0 + m_s g, so the sine pulls


def formula(form: str, t: np.ndarray) -> np.ndarray:
    wt = 2.0 * math.pi * FREQ * t
    if form == "haversine":
        return F0 + DF * (1.0 - np.cos(wt)) / 2.0
    sine = F0 + DF * np.sin(wt)
    return np.maximum(sine, 0.0) if form == "clipped" else sine


@pytest.fixture(scope="module")
def forces():
    """Recorded ``(time, force)`` of each form over two load periods, sampled every 20
    steps, from one batch of three scenes: the same grains and sleeper, one form each."""
    scenes = [refdem.scene("verlet", "paper", extra=(
        f"load.form={form}", f"load.dF={DF}", f"load.frequency={FREQ}", f"name={form}"))
        for form in FORMS]
    sim = Simulation(scenes)
    start = refdem.start("verlet", "paper")[1]  # the reference test's start, one scene
    snap = start.snapshot(0)
    for s in range(len(FORMS)):
        sim.set_state(s, snap.pos, snap.angle, snap.vel[:, :2], snap.vel[:, 2])
        sim.set_sleeper(s, snap.sleeper_y, v=-0.3, load="cyclic")
    period_steps = round(1.0 / (FREQ * scenes[0].solver.dt))
    rows = [sim.step(20) for _ in range(2 * period_steps // 20)]
    return {form: (np.array([r[s]["time"] for r in rows]),
                   np.array([r[s]["force"] for r in rows]))
            for s, form in enumerate(FORMS)}


@pytest.mark.parametrize("form", FORMS)
def test_recorded_force_is_the_formula(forces, form):
    t, F = forces[form]
    assert t.size >= 150 and t[-1] > 1.9 / FREQ
    np.testing.assert_allclose(F, formula(form, t), rtol=0, atol=1e-12 * (F0 + DF))


def test_only_the_sine_pulls(forces):
    t, sine = forces["sine"]
    assert sine.min() < -0.9 * (DF - F0)  # the printed load pulls by up to dF - F0
    _, hav = forces["haversine"]
    assert hav.min() >= F0 and hav.max() > F0 + 0.99 * DF  # from F0 up to F0 + dF
    _, clipped = forces["clipped"]
    assert clipped.min() == 0.0 and np.all(clipped >= 0.0)
    pushing = sine > 0  # where the sine pushes, the clipped load is the sine
    np.testing.assert_array_equal(clipped[pushing], sine[pushing])
    assert np.count_nonzero(~pushing) > 10


@pytest.mark.parametrize("form", FORMS)
def test_engine_follows_the_reference_under_each_form(form):
    """3,000 steps (1.5 periods at 250 Hz) of the six grains under the sleeper and the
    cyclic load: the sine throws the 2 kg sleeper off, the others keep pressing."""
    sc, sim, ref = refdem.start("verlet", "paper", cyclic_form=form)
    for _ in range(6):
        sim.step(500, sc.solver.dt)
        for _ in range(500):
            ref.step()
        d_pos, d_angle, d_sleeper = refdem.departure(sim.snapshot(0), ref)
        assert d_pos < refdem.TOL_POS and d_sleeper < refdem.TOL_POS, (form, d_pos, d_sleeper)
        assert d_angle < refdem.TOL_ANGLE
    assert abs(ref.load(ref.time) - formula(form, np.array(ref.time))) < 1e-9


def test_unknown_form_is_refused():
    with pytest.raises(SceneError) as err:
        load_scene(None, ["load.form=square"])
    text = str(err.value)
    assert "load.form" in text and "'square'" in text
    for form in FORMS:
        assert repr(form) in text


def test_default_and_recorded_form():
    assert load_scene(None).load.form == "haversine"
    assert load_scene("assets/scenes/partial-sine.toml").load.form == "sine"


# -- the sine's bits before the key existed ------------------------------------------------

SINE_BITS = DATA / "sine_load_bits.npz"


def cpu_signature() -> str:
    """The processor model and instruction-set flags: the machine code Taichi's LLVM
    emits follows them, and with it the last bits of a run."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    model = next((ln.split(":", 1)[1].strip() for ln in text.splitlines()
                  if ln.startswith("model name")), "unknown")
    flags = next((ln.split(":", 1)[1].split() for ln in text.splitlines()
                  if ln.startswith("flags")), [])
    return f"{model} / flags {hashlib.sha1(' '.join(sorted(flags)).encode()).hexdigest()[:12]}"


def sine_run(with_form_key: bool) -> dict[str, np.ndarray]:
    """The six grains under the printed sine load for 4,000 steps. The stored file was
    written by the code before ``load.form`` existed, with ``with_form_key=False``
    (``python tests/test_load_forms.py write tests/data/sine_load_bits.npz`` in that
    checkout, with this file copied into its tests/)."""
    extra = ("load.form=sine",) if with_form_key else ()
    sc = refdem.scene("verlet", "paper", extra=(*extra, f"load.dF={DF}",
                                                 f"load.frequency={FREQ}"))
    sim = Simulation(sc)
    snap = refdem.start("verlet", "paper")[1].snapshot(0)
    sim.set_state(0, snap.pos, snap.angle, snap.vel[:, :2], snap.vel[:, 2])
    sim.set_sleeper(0, snap.sleeper_y, v=-0.3, load="cyclic")
    force = [sim.step(100)[0]["force"] for _ in range(40)]
    return {"grain_q": sim.engine.grain_q.to_numpy(), "grain_v": sim.engine.grain_v.to_numpy(),
            "sleeper_q": sim.engine.sleeper_q.to_numpy(), "force": np.array(force)}


def test_sine_keeps_the_bits_of_the_code_before_the_key():
    stored = np.load(SINE_BITS)
    written_on = str(stored["cpu"])
    if written_on != cpu_signature():
        pytest.skip(f"the stored bits were written on {written_on}; this machine is "
                    f"{cpu_signature()}: its machine code may round otherwise")
    now = sine_run(with_form_key=True)
    for k, v in now.items():
        assert np.array_equal(v, stored[k]), f"{k} differs from the stored run"


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 3 and sys.argv[1] == "write":
        from tigrain.scene import Load

        has_key = "form" in Load.__dataclass_fields__
        np.savez(sys.argv[2], cpu=np.array(cpu_signature()), **sine_run(has_key))
        print(f"wrote {sys.argv[2]} (load.form key present: {has_key})")
