"""``tigrain bench``: engine speed in grain-steps per second, with the machine's noise.

Cases (``--case``, default all):

* ``settled-175``: the deposited 175-grain bed of ``assets/scenes/partial.toml`` under the
  sleeper at the static load F0 (full contact law, friction with history);
* ``loaded-175``: the same bed under ``F0 + dF sin(2 pi f t)`` with f = 30 Hz, dF = 1 kN;
* ``scale`` (records ``scale-N``): cost per step and memory against the grain count. The
  175-grain bed deposited under gravity (no sleeper) is tiled side by side ``N / 175``
  times (every other copy mirrored, so copies meet wall side to wall side and symmetry
  side to symmetry side) in a container as many times wider, and timed after a short
  warm-up; one scene, ``--grains`` sets the counts, ``--threads`` the threads it runs on
  (1: one core; the grain-parallel schedule, ``--set solver.schedule=grain``, spreads a
  scene over them).
* ``speed-error`` (record ``speed-error-defaults``): the shipped defaults' point of the
  speed-against-error study (``docs/performance.md``): ``--error-cycles`` load cycles of
  ``assets/scenes/quick.toml`` (40 grains, ``--set`` applies) from one deposited bed at the
  defaults and at the reference step (Verlet, 2.5e-7 s), each in its own one-thread
  process; speed of the defaults' run and its errors of settlement, ``B`` and permanent
  contacts against the reference (``apps/speed_error.py``).

Each case runs for one scene on one core and for two workers on two cores, both as two
worker processes (one thread each) and as two batched scenes in one engine (two threads);
``--workers`` and ``--mode`` choose others (``benchmarks/gpu.sh``: 1,024 batched scenes on
a GPU).
Every figure is the median of ``--repeats`` timed segments of ``--steps`` steps, with the
min and max beside it, and with the machine's state over them: the share of CPU time its
hypervisor gave other guests (``steal_percent``) and the load average at their start
(``load_average``). Each record names the code measured (``git_commit``,
``git_modified``). The settled bed is deposited once and cached as a checkpoint
(``$TIGRAIN_CACHE``, default ``~/.cache/tigrain``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import resource
import statistics
import sys
import time
from pathlib import Path

from tigrain.errors import TigrainError

HELP = "measure engine speed (grain-steps per second)"
ROOT = Path(__file__).resolve().parents[1]
CASES = ("settled-175", "loaded-175", "scale", "speed-error")
QUICK = ROOT / "assets" / "scenes" / "quick.toml"
SCALE_GRAINS = (175, 700, 2800, 11200, 22400)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list of records")
    p.add_argument("--case", action="append", choices=CASES, help="case(s) to run")
    p.add_argument("--steps", type=int, default=20000, help="steps per timed segment")
    p.add_argument("--repeats", type=int, default=5, help="timed segments per figure")
    p.add_argument("--dt", type=float, default=1.0e-6, help="time step, s")
    p.add_argument("--scene", default=str(ROOT / "assets" / "scenes" / "partial.toml"))
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="scene override (repeatable)")
    p.add_argument("--workers", type=int, action="append",
                   help="worker counts to measure (default 1 and 2)")
    p.add_argument("--grains", type=int, nargs="+", default=list(SCALE_GRAINS),
                   help="grain counts of the scale case (multiples of the bed's count)")
    p.add_argument("--mode", choices=("processes", "batched"), action="append",
                   help="for --workers above 1: worker processes, one scene each, or one "
                        "process of that many batched scenes (default both)")
    p.add_argument("--threads", type=int, default=1,
                   help="threads of the scale case's one process (default 1)")
    p.add_argument("--error-cycles", type=int, default=10,
                   help="load cycles of the speed-error case")


def cache_dir() -> Path:
    return Path(os.environ.get("TIGRAIN_CACHE", Path.home() / ".cache" / "tigrain"))


def settled_simulation(scene_path: str, overrides: list[str], n_scenes: int):
    """A Simulation of n_scenes copies of the bed after deposition and static load."""
    from tigrain.scene import load_scene

    scene = load_scene(scene_path, overrides)
    sims, _ = settled_batch([scene] * n_scenes)
    return scene, sims


def settled_batch(scenes):
    """A Simulation of ``scenes`` (one compiled layout; they may differ in run-time keys
    that the deposition and the static load do not use: the load's amplitude and
    frequency) each holding the first scene's bed after deposition and static load. The
    bed is deposited once and cached; returns (simulation, cache path)."""
    from tigrain.protocol.simulation import Simulation

    scene = scenes[0]
    n_scenes = len(scenes)
    sims = Simulation(list(scenes))
    path = settled_cache_path(scene)
    if not path.exists():
        print(f"bench: depositing the bed once (cached in {path.parent})",
              file=sys.stderr, flush=True)
        serial = scene_serial(scene)
        single = sims if n_scenes == 1 and serial == scene else Simulation([serial])
        single.setup()
        path.parent.mkdir(parents=True, exist_ok=True)
        single.save_checkpoint(path)
    if n_scenes == 1:
        sims.load_checkpoint(path)
    else:
        _replicate(sims, path)
    return sims, path


def scene_serial(scene, arch: str | None = None):
    """``scene`` on the scene-serial schedule (and on ``arch``, if given): the bench's
    beds are deposited on it (the grain schedule's launch a stage would take far longer
    for 175 grains), whatever schedule then times them."""
    import dataclasses

    solver = dataclasses.replace(scene.solver, schedule="scene",
                                 arch=arch or scene.solver.arch)
    return dataclasses.replace(scene, solver=solver)


def settled_cache_path(scene) -> Path:
    """Where the settled bed of ``scene`` is cached. The engine's state fields are part of
    the key: a cache written by another version is never restored. The schedule and the
    arch are not: a bed is deposited on the scene-serial schedule (:func:`scene_serial`),
    and a bed deposited on a CPU serves a GPU run (copy ``$TIGRAIN_CACHE`` over)."""
    from tigrain.engine import Engine
    from tigrain.scene import scene_to_toml

    key = scene_to_toml(scene_serial(scene, "cpu")) + repr((Engine.STATE_VERSION,
                                                            Engine.STATE_FIELDS))
    digest = hashlib.sha1(key.encode()).hexdigest()[:12]
    return cache_dir() / f"settled-{scene.name}-{digest}.npz"


def _replicate(sim, single_path: Path) -> None:
    """Fill every scene of a batch with the state of a one-scene checkpoint."""
    import numpy as np

    from tigrain.protocol.checkpoint import read_state

    meta, arrays, params = read_state(single_path, 1)
    S = len(sim.states)
    shapes = {k: getattr(sim.engine, k).shape for k in arrays}
    sim.engine.restore_arrays({k: np.repeat(v, S, axis=0) if shapes[k][0] == S else v
                               for k, v in arrays.items()})
    sim.params = np.repeat(params, S, axis=0)
    sim.restore_host(meta["host"] * S)
    sim.push_params()


def timed_segment(sim, steps: int, dt: float) -> float:
    """Steps per second of one timed segment of ``steps`` steps of ``sim``; the openings
    buffer is emptied after it (inside the timing), so that segments never fill it."""
    t0 = time.perf_counter()
    sim.step(steps, dt=dt)
    sim.engine.event_count.fill(0)
    return steps / (time.perf_counter() - t0)


def _cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) clock ticks of all CPUs so far (``/proc/stat``), None off Linux."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu":
        return None
    ticks = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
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


def _noise_text(rec: dict) -> str:
    steal, load = rec.get("steal_percent"), rec.get("load_average")
    parts = ([f"steal {steal:.1f} %"] if steal is not None else []) + (
        [f"load {load:.2f}"] if load is not None else [])
    return f" ({', '.join(parts)})" if parts else ""


def measure(case: str, scene_path: str, overrides: list[str], n_scenes: int, steps: int,
            repeats: int, dt: float) -> dict:
    """Time one case in this process; returns a record."""
    from tigrain import runtime
    from tigrain.engine import Engine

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


def tiled_bed(path: Path, copies: int):
    """Body-frame vertices (N, V, 2), positions (N, 2) and angles (N,) of ``copies``
    side-by-side copies of the one-scene bed cached at ``path``; odd copies mirrored."""
    import numpy as np

    with np.load(path) as data:
        q = data["field_grain_q"][0]
        body = data["field_grain_body"][0]
        width = float(data["params"][0, _param_index("P_WIDTH")])
    mirrored = body[:, ::-1].copy()
    mirrored[..., 0] *= -1.0  # reflected in x, order reversed: still counter-clockwise
    shapes, pos, ang = [], [], []
    for c in range(copies):
        if c % 2 == 0:
            shapes.append(body)
            pos.append(np.stack([c * width + q[:, 0], q[:, 1]], axis=1))
            ang.append(q[:, 2])
        else:
            shapes.append(mirrored)
            pos.append(np.stack([(c + 1) * width - q[:, 0], q[:, 1]], axis=1))
            ang.append(-q[:, 2])
    return np.concatenate(shapes), np.concatenate(pos), np.concatenate(ang), width


def _param_index(name: str) -> int:
    from tigrain.engine import Engine

    return getattr(Engine, name)


def measure_scale(scene_path: str, overrides: list[str], n_grains: int, steps: int,
                  repeats: int, dt: float) -> dict:
    """Time one scene of ``n_grains`` grains tiled from the settled bed (the scale case)."""
    from tigrain import runtime
    from tigrain.scene import load_scene
    from tigrain.protocol.simulation import Simulation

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


def main(args: argparse.Namespace) -> int:
    from apps.cli import UserError

    if args.steps < 1 or args.repeats < 1 or args.threads < 1:
        raise UserError("--steps, --repeats and --threads must be >= 1")
    if args.error_cycles < 3:
        raise UserError("--error-cycles must be >= 3 (the log law's fit needs 3 cycles)")
    with _stdout_to_stderr():  # Taichi's banner: keep --json output clean
        import taichi  # noqa: F401
    cases = args.case or list(CASES)
    workers = args.workers or [1, 2]
    # make sure the settled bed exists before workers race to create it
    records = []
    for case in cases:
        if case == "speed-error":
            rec = measure_speed_error(args.overrides, args.error_cycles)
            records.append(rec)
            if not args.json:
                print(f"{rec['case']}: {rec['grain_steps_per_s'] / 1e6:.2f} M grain-steps/s "
                      f"at dt {rec['dt']:.3g} s ({rec['reference_wall_s'] / rec['wall_s']:.1f}x "
                      f"the reference's speed); errors over {rec['cycles']} cycles: settlement "
                      f"{rec['settlement_error']:.3f}, B {rec['B_error']:.3f}, permanent "
                      f"contacts {rec['permanent_error']:.3f}", flush=True)
            continue
        if case == "scale":
            for n in args.grains:
                rec = run_case(case, 1, "single", args, n_grains=n)
                records.append(rec)
                if not args.json:
                    print(f"{rec['case']:12s} {rec['grain_steps_per_s'] / 1e6:6.2f} M "
                          f"grain-steps/s (min {rec['grain_steps_per_s_min'] / 1e6:.2f}, max "
                          f"{rec['grain_steps_per_s_max'] / 1e6:.2f}); "
                          f"{1e3 / rec['steps_per_s']:.3f} ms a step, {rec['contacts']} "
                          f"contacts, rss {rec['peak_rss_mb']:.0f} MB", flush=True)
            continue
        for w in workers:
            modes = ["single"] if w == 1 else (args.mode or ["processes", "batched"])
            for mode in modes:
                settled_simulation_cache_only(args)
                rec = run_case(case, w, mode, args)
                records.append(rec)
                if not args.json:
                    print(f"{rec['case']:12s} workers={w} {rec['mode']:9s} "
                          f"{rec['grain_steps_per_s'] / 1e6:6.2f} M grain-steps/s "
                          f"(min {rec['grain_steps_per_s_min'] / 1e6:.2f}, max "
                          f"{rec['grain_steps_per_s_max'] / 1e6:.2f}); "
                          f"{rec['steps_per_s']:,.0f} steps/s a scene, "
                          f"rss {rec['peak_rss_mb']:.0f} MB{_noise_text(rec)}", flush=True)
    from tigrain.io.provenance import source_commit

    commit, modified = source_commit()  # the code measured, with each record
    for rec in records:
        rec.update(git_commit=commit, git_modified=modified)
    if args.json:
        print(json.dumps(records, indent=1))
    return 0


def measure_speed_error(overrides: list[str], cycles: int) -> dict:
    """The defaults' speed and errors against the reference on ``quick.toml``."""
    from apps.speed_error import DEFAULTS, REFERENCE, errors, run_variant, settled_bed

    base = [*overrides, "record.openings=false"]
    with _stdout_to_stderr():
        bed = settled_bed(str(QUICK), base)
    runs = {}
    for name, extra in (REFERENCE, DEFAULTS):
        runs[name] = run_variant(str(QUICK), base, extra, cycles, bed)
        if "error" in runs[name]:
            raise TigrainError(f"bench speed-error: {name} failed: {runs[name]['error']}")
    ref, run = runs[REFERENCE[0]], runs[DEFAULTS[0]]
    return {
        "case": "speed-error-defaults", "scene": QUICK.name, "n_grains": run["n_grains"],
        "n_scenes": 1, "workers": 1, "mode": "single", "dt": run["dt"],
        "integrator": run["integrator"], "cycles": cycles,
        "steps_per_s": run["steps"] / run["wall_s"],
        "grain_steps_per_s": run["steps"] / run["wall_s"] * run["n_grains"],
        "peak_rss_mb": run["peak_rss_mb"], "wall_s": run["wall_s"],
        "reference": REFERENCE[0], "reference_dt": ref["dt"],
        "reference_wall_s": ref["wall_s"], **errors(run, ref),
    }


def _stdout_to_stderr():
    import contextlib

    return contextlib.redirect_stdout(sys.stderr)


def settled_simulation_cache_only(args) -> None:
    """Create the one-scene checkpoint in a child process (so workers only read it)."""
    from tigrain.scene import load_scene

    if settled_cache_path(load_scene(args.scene, args.overrides)).exists():
        return
    ctx = mp.get_context("spawn")
    p = ctx.Process(target=_deposit, args=(args.scene, args.overrides))
    p.start()
    p.join()


def _deposit(scene_path: str, overrides: list[str]) -> None:
    os.dup2(2, 1)
    settled_simulation(scene_path, overrides, 1)
