"""The static load with and without the set-up phases' local damping, on the same
deposited beds, and the load cycles that follow.

    python -m benchmarks.settle_damping [--scene assets/scenes/partial.toml]
        [--seeds 1 35] [--dampings 0 0.7 0.7@0] [--cycles 25] [--set KEY=V ...]
        [--json OUT.json]

Each seed's bed is deposited once, without damping (the shipped protocol). From that
deposited bed the sleeper is placed and the static load carried once for each of
``--dampings``: ``ALPHA`` (``protocol.settle_damping``; 0: none) or ``ALPHA@AFTER`` (with
``protocol.damping_after`` = ``AFTER`` s, else the scene's); each static load that
reaches equilibrium is followed by ``--cycles`` load cycles (no damping: it belongs to
the set-up phases). One compiled layout (the damping compiled in) serves all; at 0 it
takes no branch, so the undamped variant is the shipped protocol's arithmetic.

Per seed and variant it prints the static load's outcome (simulated time to the
criterion and when the damping came on, or the speeds it ended with), the sleeper's sink
under the static load, the final settlement and the log-law ``B`` of the cycles, the
median peak acceleration and the wall time.

Its numbers: docs/model.md, 'The set-up damping (`protocol.settle_damping`,
`protocol.damping_after`)'.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from analysis.settlement import fit_log_law
from tigrain.errors import SimulationError
from tigrain.scene import load_scene
from tigrain.protocol.observers import SampleLog
from tigrain.protocol.simulation import Simulation


def use_damping(sim: Simulation, damping: str) -> None:
    """Give scene 0 of ``sim`` the set-up damping ``ALPHA`` or ``ALPHA@AFTER`` (run-time
    values)."""
    st = sim.states[0]
    alpha, _, after = damping.partition("@")
    values = {"settle_damping": float(alpha)}
    if after:
        values["damping_after"] = float(after)
    st.scene = st.scene.replace(protocol=dataclasses.replace(st.scene.protocol, **values))
    sim.scenes[0] = st.scene


def static_and_cycles(sim: Simulation, log: SampleLog, bed, damping: str,
                      cycles: int) -> dict:
    """From the deposited ``bed`` (a :meth:`Simulation.state`): sleeper, static load with
    ``damping``, then ``cycles`` load cycles if it reached equilibrium."""
    sim.restore_state(*bed, source="the deposited bed")
    use_damping(sim, damping)
    log.rows[0].clear()
    log.cycle_rows[0].clear()
    out: dict = {"damping": damping}
    t0 = time.perf_counter()
    sim.place_sleeper()
    y_placed = float(sim.engine.read("sleeper_q", 0)[1])
    try:
        sim.static_load()
    except SimulationError as exc:
        out.update(static="failed", error=str(exc), wall_s=time.perf_counter() - t0)
        return out
    st = sim.states[0]
    out.update(static="reached", static_time_s=st.static["time"],
               static_v_rms=st.static["v_rms"], static_v_max=st.static["v_max"],
               damped_from_s=st.static.get("damped_from"),
               static_sink_mm=1e3 * (y_placed - float(sim.engine.read("sleeper_q", 0)[1])))
    sim.load_cycles(cycles)
    h = log.cycles(0)["settlement"]
    fit = fit_log_law(np.arange(1, len(h) + 1), h)
    out.update(settlement_mm=1e3 * float(h[-1]), B_mm=1e3 * fit.B,
               a_peak_g=float(np.median(log.cycles(0)["peak_acceleration"])),
               wall_s=time.perf_counter() - t0)
    return out


def describe(seed: int, r: dict, cycles: int) -> str:
    head = f"seed {seed}, damping {r['damping']}: static load"
    if r["static"] == "failed":
        return f"{head} failed ({r['wall_s']:.0f} s): {r['error']}"
    damped = "" if r["damped_from_s"] is None else f", damped from {r['damped_from_s']:.3f} s"
    return (f"{head} reached in {r['static_time_s']:.3f} s{damped} (v_rms "
            f"{r['static_v_rms']:.2e} m/s, sink {r['static_sink_mm']:.3f} mm); {cycles} "
            f"cycles: settlement {r['settlement_mm']:.3f} mm, B {r['B_mm']:.3f} mm, peak "
            f"{r['a_peak_g']:.2f} g ({r['wall_s']:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="assets/scenes/partial.toml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 35])
    ap.add_argument("--dampings", nargs="+", default=["0", "0.7", "0.7@0"])
    ap.add_argument("--cycles", type=int, default=25)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    results = []
    for seed in a.seeds:
        # compiled with the damping (any value > 0 compiles it), deposited without it
        scene = load_scene(a.scene, [*a.overrides, f"seed={seed}", "record.openings=false",
                                     "protocol.settle_damping=0.5"])
        log = SampleLog(1)
        sim = Simulation(scene, observer=log)
        use_damping(sim, "0")
        t0 = time.perf_counter()
        sim.deposit()
        dep = dict(sim.states[0].deposition, wall_s=time.perf_counter() - t0)
        bed = sim.state()
        for damping in a.dampings:
            r = static_and_cycles(sim, log, bed, damping, a.cycles)
            r.update(seed=seed, deposition=dep)
            results.append(r)
            print(describe(seed, r, a.cycles), flush=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"scene": a.scene, "overrides": a.overrides,
                                      "cycles": a.cycles, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
