"""Speed against error of a scene's variants, from one deposited bed (``tigrain bench
--case speed-error``).

Every variant continues the same bed (deposited and statically loaded once at the
scene's defaults, cached like ``tigrain bench``) for the same load cycles in its own
process (one thread), so that wall times compare and f32 gets its own Taichi runtime.
Errors against a reference run (the first variant):

* settlement: RMS over the cycles of ``h(n) - h_ref(n)``, over the range of ``h_ref``;
* B: ``|B - B_ref| / |B_ref|`` of the log-law fits over all cycles;
* permanent contacts: RMS of ``z(n) - z_ref(n)`` over the mean of ``z_ref``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import resource
import time

import numpy as np

#: the reference of the studies: the smallest time step tried, f64, the scene's stiffness
REFERENCE = ("reference (verlet dt 2.5e-7)", ["solver.dt=2.5e-7"])
#: the shipped defaults (no override)
DEFAULTS = ("verlet dt 2e-6 (default)", [])


def _child(scene_path, base, overrides, cycles, bed, queue):
    os.dup2(2, 1)  # Taichi's banner off stdout
    os.environ["TIGRAIN_THREADS"] = "1"
    try:
        from tigrain.scene import load_scene
        from tigrain.protocol.observers import SampleLog
        from tigrain.protocol.simulation import Simulation

        scene = load_scene(scene_path, [*base, *overrides, f"load.cycles={cycles}"])
        obs = SampleLog(timeline=None)  # cycle values only
        sim = Simulation(scene, observer=obs)
        sim.adopt_state(bed)
        sim.step(0)  # compile outside the timing (no step taken)
        steps0 = int(sim.engine.steps.to_numpy()[0])
        t0 = time.perf_counter()
        sim.load_cycles(cycles)
        wall = time.perf_counter() - t0
        cyc = obs.cycles()
        queue.put({"h": cyc["settlement"].tolist(), "z": cyc["permanent_contacts"].tolist(),
                   "wall_s": wall, "dt": sim.states[0].dt_load,
                   "steps": int(sim.engine.steps.to_numpy()[0]) - steps0,
                   "n_grains": scene.grains.count,
                   "integrator": scene.solver.integrator,
                   "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0})
    except Exception as exc:  # reported by the parent
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def run_variant(scene_path, base, overrides, cycles, bed) -> dict:
    """One variant in a fresh process: cycle series, wall time, steps (or ``error``)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    p = ctx.Process(target=_child, args=(scene_path, base, overrides, cycles, str(bed), queue))
    p.start()
    out = queue.get()
    p.join()
    return out


def settled_bed(scene_path: str, base: list[str]):
    """The cached deposited, statically loaded bed of the scene (path)."""
    from tigrain.protocol.beds import settled_batch
    from tigrain.scene import load_scene

    _, bed = settled_batch([load_scene(scene_path, base)])
    return bed


def errors(run: dict, ref: dict) -> dict:
    """The three errors of ``run`` against ``ref`` (both from :func:`run_variant`)."""
    from analysis.settlement import fit_log_law

    h, z = np.array(run["h"]), np.array(run["z"])
    h_ref, z_ref = np.array(ref["h"]), np.array(ref["z"])
    n = np.arange(1, len(h_ref) + 1)
    B_ref = fit_log_law(n, h_ref).B
    return {
        "settlement_error": float(np.sqrt(np.mean((h - h_ref) ** 2)) / np.ptp(h_ref)),
        "B_error": float(abs(fit_log_law(n, h).B - B_ref) / abs(B_ref)),
        "permanent_error": float(np.sqrt(np.mean((z - z_ref) ** 2)) / np.mean(z_ref)),
    }
