"""Hard cases: the engine stays stable, keeps overlaps bounded and closes its energy balance.

Every case is a variant of ``assets/scenes/quick.toml`` (40 grains) with energy
bookkeeping on; the run-time variants share one compiled engine and run as one batch.
What is checked per case: the run finishes (a NaN, a grain leaving the container or an
overlap beyond ``solver.max_overlap`` would raise), the largest overlap stays under 1 % of
r_min (8 % where a 100 kg sleeper lands, 2 % for the dropped one), and the balance
error of ``tigrain.engine.energy`` stays under a stated fraction of the energy the load and
gravity put through the system (the range of their work plus what was dissipated). Measured (``python -m pytest -s
tests/test_hard_cases.py``): balance errors 0.001-0.04 % of that energy over the batch and
for the stiffest contacts, 0.25 % for the sleeper dropped 10 mm (the fastest impact of the
suite: 1.3 m/s on 0.1 kg grains), 1.5 % for mu = 2 (a bed that keeps creeping); overlaps
up to 3 % of r_min where the sleeper lands after a 20 Hz flight. (Before the normal work
left by opening contacts was booked as ``contact_residual``, the dropped sleeper's error
was 6.7 %: the residual is the contact law's, not the integrator's.)
"""

import numpy as np
import pytest

from tigrain.engine.energy import balance_error, energy_through
from tigrain.errors import SceneError
from tigrain.scene import G, critical_time_step, load_scene
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation

QUICK = "assets/scenes/quick.toml"
BASE = ("record.energy=true", "contact.friction=on", "load.cycles=3")

#: case -> overrides (run-time keys only: the batch shares one compilation)
CASES = {
    # the printed sine's largest amplitude on a 100 kg sleeper: pulled up by dF - F0 - m g
    # = 1.9 kN, it leaves the bed in every cycle after the first and lands again
    "60 Hz, dF 3 kN: lift-off and landing every cycle": (
        "load.frequency=60", "load.dF=3000", "sleeper.mass=100", "load.form=sine"),
    "20 Hz, dF 3 kN": ("load.frequency=20", "load.dF=3000", "sleeper.mass=100",
                       "load.form=sine"),
    # the default form's largest load of the paper's grid on the calibrated 6 kg sleeper:
    # it presses from F0 = 0.5 kN to 3.5 kN and never leaves the bed (docs/model.md: it
    # stays on while the acceleration amplitude is below g + F0 / m_s, 9.5 g)
    "haversine 40 Hz, dF 3 kN, 6 kg": ("load.frequency=40", "load.dF=3000", "load.F0=500",
                                       "sleeper.mass=6", "load.form=haversine"),
    # frictionless grains creep under the sleeper: the static phase ends on looser terms
    "no friction": ("contact.mu=0", "contact.mu_wall=0", "protocol.v_rms=0.05",
                    "protocol.v_max=0.5"),
    # with the paper's sliding law (the dashpot on top of mu F_n) the loaded bed at mu = 2
    # keeps creeping (fastest grain 2 cm/s after 2 s; the capped law comes to rest):
    # the static phase ends on looser terms
    "high friction (mu 2)": ("contact.mu=2", "contact.mu_wall=2", "protocol.v_rms=0.05",
                             "protocol.v_max=0.5"),
    "thin grains (r2 = 0.25 r1)": ("grains.r2_ratio=[0.25, 0.25]",),
    "elongated, random r2 in [0.25, 1]": ("grains.r2_ratio=[0.25, 1.0]", "seed=11"),
}
#: balance error allowed, fraction of the energy put through (measured: see the output)
TOLERANCE = 0.02


def check_case(name, scene, ch, max_overlap=0.01, tolerance=TOLERANCE):
    r_min = scene.grains.r_min
    err = balance_error(ch)
    scale = energy_through(ch)
    depth = float(ch["depth_max"].max())
    print(f"{name}: max overlap {depth / r_min:.3%} of r_min, energy through {scale:.3e} J, "
          f"max |balance error| {np.abs(err).max() / scale:.3%}")
    assert np.all(np.isfinite(err))
    assert depth < max_overlap * r_min, name
    assert np.abs(err).max() < tolerance * scale, name


@pytest.fixture(scope="module")
def batch():
    scenes = [load_scene(QUICK, [*BASE, *o]) for o in CASES.values()]
    obs = SampleLog(len(scenes))
    sim = Simulation(scenes, observer=obs)
    sim.setup()
    sim.load_cycles(3)
    return scenes, obs, sim


@pytest.mark.parametrize("k", range(len(CASES)), ids=list(CASES))
def test_hard_case_is_stable_and_balances(batch, k):
    scenes, obs, _ = batch
    name = list(CASES)[k]
    # a 100 kg sleeper landing after a flight: 1.5 % (60 Hz) and 5.4 % (20 Hz) measured
    check_case(name, scenes[k], obs.channels(k), max_overlap=0.08 if "3 kN" in name else 0.01)


def test_haversine_case_never_leaves_the_bed(batch):
    """The default form's hard case: the sleeper carries the bed's force at every sample."""
    scenes, obs, _ = batch
    k = list(CASES).index("haversine 40 Hz, dF 3 kN, 6 kg")
    sc, ch = scenes[k], obs.channels(k)
    support = sc.sleeper.mass * (ch["sleeper_a"] + G) + ch["force"]
    assert ch["force"].min() >= sc.load.F0 * (1 - 1e-12)
    assert support.min() > 0.05 * sc.load.F0, support.min()


def test_lift_off_case_flies_and_lands(batch):
    """At 60 Hz and dF = 3 kN the sleeper must be in the air (zero support) in every cycle
    after the first (which starts by pushing down) and land again each time."""
    scenes, obs, _ = batch
    sc = scenes[0]
    ch = obs.channels(0)
    support = sc.sleeper.mass * (ch["sleeper_a"] + G) + ch["force"]
    free = np.abs(support) <= 1e-9 * np.abs(ch["force"]).max()
    cycle = np.minimum((ch["time"] * sc.load.frequency).astype(int), 2)
    landings = int(np.count_nonzero(free[:-1] & ~free[1:]))
    print(f"lift-off case: in the air {free.mean():.0%} of the samples, {landings} landings")
    for c in (1, 2):
        assert free[cycle == c].any() and (~free[cycle == c]).any(), c
    assert landings >= 2


def test_sleeper_dropped_from_a_height_lands_and_rests():
    """The sleeper let go 10 mm above the settled bed under F0 and gravity."""
    sc = load_scene(QUICK, [*BASE])
    obs = SampleLog(1)
    sim = Simulation(sc, observer=obs)
    sim.deposit()
    top = sim.bed_state(0)["bed_height"]
    sim.set_sleeper(0, top + 0.01, 0.0, load="static")
    rows = [sim.step(200)[0] for _ in range(250)]  # 0.1 s
    ch = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    v_land = np.sqrt(2 * (G + sc.load.F0 / sc.sleeper.mass) * 0.01)
    assert ch["sleeper_v"].min() < -0.8 * v_land  # it fell freely first
    assert abs(ch["sleeper_v"][-1]) < 0.05 * v_land  # and came to rest on the bed
    # a 1.3 m/s landing on 0.1 kg grains: the fastest impacts of the suite (see the note)
    check_case("sleeper dropped 10 mm", sc, ch, max_overlap=0.02, tolerance=0.01)


def test_stiffest_contacts_of_the_material():
    """c_n = c_t = 1 (k_n = E t): the time step at its limit from the stiffest pair; the
    40-grain bed deposited, loaded and cycled three times. Overlaps here are ~1e-11 m: the
    overlap geometry must resolve them (``test_geometry.test_tips_crossing_by_picometres``;
    before its shoelace sums were taken about the overlap itself, a vertex-on-vertex
    contact blew up within 0.07 s of deposition at 0.3 x the limit).

    The balance error depends on the bed the deposition makes (chaotic): 0.001 % of the
    energy put through on this bed (the sleeper sinks 0.16 mm). A rounding-level variant of
    the overlap function deposited a bed that barely moves under the load (0.3 um, 2.9e-4 J
    put through, stored elastic energy released into friction): 2.5 %, first order in dt
    (halving dt divided it by 2.2), so the scheme's error and not an instability; that
    bed would fail this bound."""
    probe = load_scene(QUICK, ["contact.c_n=1", "contact.c_t=1", "solver.dt=1e-9"])
    dt = 0.9 * probe.solver.dt_safety * critical_time_step(probe)
    with pytest.raises(SceneError) as too_big:
        load_scene(QUICK, ["contact.c_n=1", "contact.c_t=1", f"solver.dt={3 * dt!r}"])
    assert too_big.value.key == "solver.dt"
    sc = load_scene(QUICK, [*BASE, "contact.c_n=1", "contact.c_t=1", f"solver.dt={dt!r}"])
    obs = SampleLog(1)
    sim = Simulation(sc, observer=obs)
    sim.setup()
    bed = sim.bed_state(0)
    sim.load_cycles(3)
    print(f"stiff: k_n {sc.k_n:.3g} N/m, dt {dt:.3g} s, deposited in "
          f"{sim.states[0].deposition['time']:.3g} s, max overlap {bed['max_overlap']:.3g} m")
    assert bed["max_overlap"] < 1e-3 * sc.grains.r_min
    check_case("c_n = c_t = 1", sc, obs.channels(0), tolerance=0.005)


def test_grain_caught_at_the_sleeper_edge_tips_over_and_balances():
    """A thin grain (r2 = 0.6 r1) standing on its tip with its top vertex under the
    sleeper's corner, a round one under the middle: the cyclic load tips the caught grain
    over (vertex on vertex, then a vertex sliding off a corner) and the sleeper follows."""
    from tigrain.physics.shapes import centred, ellipse_hexagon

    sc = load_scene(QUICK, ["grains.count=2", *BASE])
    round_, tip = (centred(ellipse_hexagon(5e-3, r2, a))[0]
                   for r2, a in ((5e-3, 0.0), (3e-3, np.pi / 2)))
    log = SampleLog(1)
    sim = Simulation(sc, shapes=[np.stack([round_, tip])], observer=log)
    edge = sc.container.width * sc.sleeper.width_fraction
    sim.set_state(0, pos=np.array([[0.3 * edge, -round_[:, 1].min() + 1e-7],
                                   [edge, -tip[:, 1].min() + 1e-7]]))
    sim.set_sleeper(0, np.ptp(tip[:, 1]) + 1e-6, 0.0, load="static")
    for _ in range(100):
        sim.step(200)
    sim.load_cycles(3)
    ch = log.channels(0)
    angle = sim.snapshot(0).angle[1]
    settlement = ch["sleeper_y"][0] - ch["sleeper_y"][-1]
    print(f"caught grain: turned {angle:.3f} rad, sleeper settled {settlement * 1e6:.1f} um")
    assert abs(angle) > 0.02 and settlement > 5e-6
    check_case("grain at the sleeper edge", sc, ch, tolerance=0.005)
