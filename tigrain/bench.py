"""The bench's measurements: engine speed in grain-steps per second, with the machine's noise.

``tigrain bench`` (``apps/bench.py``) prints and collects what these functions measure.
Each figure comes from fresh processes (:func:`run_case`: one Taichi runtime a process,
spawned): the median of ``repeats`` timed segments of ``steps`` steps of a settled bed
(:mod:`tigrain.protocol.beds`), with the min and max beside it, and with the machine's
state over them: the share of CPU time its hypervisor gave other guests
(``steal_percent``) and the load average at their start (``load_average``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import resource
import statistics
import time

from .errors import TigrainError
from .protocol.beds import settled_batch, settled_cache_path, settled_simulation, tiled_bed

__all__ = ["CASES", "SCALE_GRAINS", "timed_segment", "machine_noise", "measure",
           "measure_scale", "run_case", "deposit_once"]

#: The bench's cases (``speed-error`` is measured by ``apps/bench.py``).
CASES = ("settled-175", "loaded-175", "scale", "speed-error")
#: Grain counts of the scale case.
SCALE_GRAINS = (175, 700, 2800, 11200, 22400)


def timed_segment(sim, steps: int, dt: float) -> float:
    """Steps per second of one timed segment of ``steps`` steps of ``sim``; the openings
    buffer is emptied after it (inside the timing), so that segments never fill it."""
    t0 = time.perf_counter()
    sim.step(steps, dt=dt)
    sim.engine.event_count.fill(0)
    return steps / (time.perf_counter() - t0)


def _cpu_ticks(path: str = "/proc/stat") -> tuple[int, int] | None:
    """(steal, total) clock ticks of all CPUs so far (``/proc/stat``); None off Linux or
    where the file does not give the eight counters."""
    try:
        with open(path) as fh:
            fields = fh.readline().split()
        if len(fields) < 9 or fields[0] != "cpu":
            return None
        ticks = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
    except (OSError, ValueError):
        return None
    return ticks[7], sum(ticks)


def machine_noise(before: tuple[int, int] | None, load: float | None) -> dict:
    """The machine's state over a timed stretch that began at ``before``
    (:func:`_cpu_ticks`): the share of CPU time the hypervisor gave to other guests
    (``steal_percent``, all CPUs) and the 1-minute load average at its start; None where
    the system does not say. On a shared machine these tell a slow hour from slow code."""
    after = _cpu_ticks()
    steal = None
    if before is not None and after is not None and after[1] > before[1]:
        steal = 100.0 * (after[0] - before[0]) / (after[1] - before[1])
    return {"steal_percent": steal, "load_average": load}


def measure(case: str, scene_path: str, overrides: list[str], n_scenes: int, steps: int,
            repeats: int, dt: float) -> dict:
    """Time one case in this process; returns a record."""
    from . import runtime
    from .engine import Engine

    scene, sim = settled_simulation(scene_path, overrides, n_scenes)
    if case == "loaded-175":
        for s in range(n_scenes):
            sim.params[s, Engine.P_DF] = 1000.0
            sim.params[s, Engine.P_OMEGA] = 2.0 * 3.141592653589793 * 30.0
            sim.params[s, Engine.P_LOAD_ON] = 1.0
            sim.params[s, Engine.P_EVENTS_ON] = 1.0
    sim.step(max(steps // 10, 1), dt=dt)  # warm-up: compile, caches
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    ticks = _cpu_ticks()
    rates = [timed_segment(sim, steps, dt) for _ in range(repeats)]
    noise = machine_noise(ticks, load)
    return {
        "case": case, "n_grains": scene.grains.count, "n_scenes": n_scenes, "dt": dt,
        "integrator": scene.solver.integrator + (f"{scene.solver.gear_values}"
                                                 if scene.solver.integrator == "gear" else ""),
        "friction": scene.friction_on, "force_point": scene.contact.force_point,
        "precision": scene.solver.precision, "schedule": sim.layout.schedule,
        "steps_per_s": statistics.median(rates), "steps_per_s_min": min(rates),
        "steps_per_s_max": max(rates),
        "arch": runtime.arch_in_use(),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        **noise,
    }


def measure_scale(scene_path: str, overrides: list[str], n_grains: int, steps: int,
                  repeats: int, dt: float) -> dict:
    """Time one scene of ``n_grains`` grains tiled from the settled bed (the scale case)."""
    from . import runtime
    from .protocol.simulation import Simulation
    from .scene import load_scene

    # the bed deposited under gravity alone: removing a sleeper's load would release its
    # elastic energy and loosen the copies
    plain = [*overrides, "sleeper.enabled=false", "record.openings=false"]
    base = load_scene(scene_path, plain)
    copies, rest = divmod(n_grains, base.grains.count)
    if rest or copies < 1:
        raise TigrainError(f"--grains {n_grains}: must be a multiple of the bed's "
                           f"{base.grains.count} grains")
    path = settled_cache_path(base)
    if not path.exists():
        settled_batch([base])
    shapes, pos, ang, width = tiled_bed(path, copies)
    scene = load_scene(scene_path, [*plain, f"grains.count={n_grains}",
                                    f"container.width={width * copies!r}"])
    sim = Simulation(scene, shapes=[shapes])
    sim.set_state(0, pos=pos, angle=ang)
    n = max(50, steps * base.grains.count // n_grains)
    t0 = time.perf_counter()
    sim.step(n, dt=dt)  # compile and let the seams settle
    warm = time.perf_counter() - t0
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(n, dt=dt)
        rates.append(n / (time.perf_counter() - t0))
    snap = sim.snapshot(0)
    return {
        "case": f"scale-{n_grains}", "n_grains": n_grains, "n_scenes": 1, "dt": dt,
        "integrator": scene.solver.integrator, "friction": scene.friction_on,
        "force_point": scene.contact.force_point, "precision": scene.solver.precision,
        "schedule": sim.layout.schedule, "container_width": width * copies,
        "contacts": int(len(snap.contact_pairs)),
        "warm_up_s": warm,
        "steps_per_s": statistics.median(rates), "steps_per_s_min": min(rates),
        "steps_per_s_max": max(rates),
        "arch": runtime.arch_in_use(),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def _worker(args, threads, queue):
    os.dup2(2, 1)  # Taichi's banner goes to stdout: keep the parent's --json output clean
    os.environ["TIGRAIN_THREADS"] = str(threads)
    try:
        queue.put(measure_scale(*args[1:]) if args[0] == "scale" else measure(*args))
    except Exception as exc:  # reported by the parent
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def run_case(case: str, workers: int, mode: str, a, n_grains: int | None = None) -> dict:
    """Each figure comes from fresh processes: one Taichi runtime (threads) a process.
    ``n_grains`` is the grain count of the scale case."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    if case == "scale":
        jobs = [(("scale", a.scene, a.overrides, n_grains, a.steps, a.repeats, a.dt),
                 a.threads)]
    elif mode == "processes":
        jobs = [((case, a.scene, a.overrides, 1, a.steps, a.repeats, a.dt), 1)] * workers
    else:
        jobs = [((case, a.scene, a.overrides, workers, a.steps, a.repeats, a.dt), workers)]
    procs = [ctx.Process(target=_worker, args=(*job, queue)) for job in jobs]
    for p in procs:
        p.start()
    recs = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    for r in recs:
        if "error" in r:
            raise TigrainError(f"bench worker failed: {r['error']}")
    rec = dict(recs[0])
    per_scene = [r["steps_per_s"] for r in recs]
    scenes = [r["n_scenes"] for r in recs]
    rec.update(workers=workers, mode=mode, threads=sum(j[1] for j in jobs),
               steps_per_s=statistics.median(per_scene),
               scene_steps_per_s=sum(v * n for v, n in zip(per_scene, scenes)),
               peak_rss_mb=sum(r["peak_rss_mb"] for r in recs))
    rec["grain_steps_per_s"] = rec["scene_steps_per_s"] * rec["n_grains"]
    rec["grain_steps_per_s_min"] = sum(r["steps_per_s_min"] * r["n_scenes"]
                                       for r in recs) * rec["n_grains"]
    rec["grain_steps_per_s_max"] = sum(r["steps_per_s_max"] * r["n_scenes"]
                                       for r in recs) * rec["n_grains"]
    return rec


def deposit_once(scene_path: str, overrides: list[str]) -> None:
    """Make the scene's settled bed in a child process, if it is not kept yet (so that the
    workers that time it only read it)."""
    from .scene import load_scene

    if settled_cache_path(load_scene(scene_path, overrides)).exists():
        return
    ctx = mp.get_context("spawn")
    p = ctx.Process(target=_deposit, args=(scene_path, overrides))
    p.start()
    p.join()


def _deposit(scene_path: str, overrides: list[str]) -> None:
    os.dup2(2, 1)
    settled_simulation(scene_path, overrides, 1)
