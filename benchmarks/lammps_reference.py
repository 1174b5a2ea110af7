"""LAMMPS's polygon style on the bench's settled bed, timed beside tigrain in the same hour.

    python -m benchmarks.lammps_reference --lmp PATH/TO/lmp [--rounds 6] [--steps 20000]
        [--lammps-steps N] [--lmp-env NAME=VALUE ...] [--out DIR] [--together]

tigrain's speed on ``settled-175`` is measured against LAMMPS's polygon style on the same
scene. This machine's speed moves by 2x from hour to hour, so a rate measured today is
compared here with LAMMPS measured in the same minutes, alternately, one process at a
time (or both at once on the two cores, ``--together``): the ratio of the two does not
depend on the hour (docs/performance.md, "Against LAMMPS, run together").

The scene given to LAMMPS (``pair_style body/rounded/polygon``, ``fix nve/body``,
``fix wall/body/polygon``) is the bench's cached ``settled-175`` bed of
``assets/scenes/partial.toml``: the same 175 hexagons (vertices, masses, moments of
inertia, positions and orientations of the settled state), the same container (floor at
y = 0, walls at x = 0 and x = width; LAMMPS's walls are frictionless planes, where
tigrain's side wall has friction), gravity, the same normal stiffness and dt = 1e-6 s.
What LAMMPS's style cannot take or has no counterpart for: the sleeper (left out: the bed
relaxes under gravity alone), tigrain's area-based overlap (LAMMPS's polygons are rounded
by a radius, here 5e-6 m: each outline is offset inwards by it so that the rounded
outline is tigrain's), Coulomb friction with a tangential spring (LAMMPS's style has a
tangential dashpot only, ``c_t``, so its bed has no static friction: released from the
sleeper it creeps, with some 0.01-0.1 J of kinetic energy over the timed run, where
tigrain's stays at rest). The normal dashpot is the bed's mean ``gamma_n``. It is a
yardstick of throughput on the same grains and neighbour lists (647 listed pairs in
both), not the same model.

LAMMPS with its BODY package, e.g. in a virtual environment of its own (the PyPI wheel,
a generic x86-64 build; it needs MPICH's ``libmpi.so.12``)::

    python3 -m venv ../lmp && ../lmp/bin/pip install lammps mpich
    python -m benchmarks.lammps_reference --lmp ../lmp/bin/lmp \
        --lmp-env LD_LIBRARY_PATH="$(realpath ../lmp/lib)"

Each round runs LAMMPS (``--lmp``, with ``--lmp-env`` added to its environment, e.g.
``LD_LIBRARY_PATH`` for its MPI library) for ``--lammps-steps`` steps (default a quarter
of ``--steps``: about as long as tigrain's part) after a 2,000-step warm-up, taking its
own "Loop time" line, then tigrain's ``settled-175`` (a segment timed as the bench's,
``tigrain.bench.timed_segment``) for
``--steps`` steps in this process, and prints both rates and their ratio; the order
alternates each round. Prints the median of the ratios. The machine's speed can change
within a round: short rounds and many of them.

With ``--together`` the two codes run at the same time instead, each pinned to its own
core (``taskset``), the cores swapped each round, as ``benchmarks/paired.py`` does for two
checkouts: tigrain in a worker process steps the bed in segments of ``--segment`` steps
(each timed as the bench's) while LAMMPS runs its ``--lammps-steps``; LAMMPS prints its
step count every ``--segment`` steps and flushes it, and the segments of tigrain that lie
wholly between LAMMPS's first and last line of the timed run (read with the same
monotonic clock) give tigrain's rate. Both then see the same other tenants and clock over
the same seconds; the window's length is printed beside LAMMPS's own "Loop time" as a
check of the alignment.
"""

import argparse
import os
import re
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]  # the worker runs this checkout's code
ROUNDING = 5e-6  # LAMMPS's rounding radius of the polygons, m (above the deepest overlap)


def inward_offset(poly: np.ndarray, r: float) -> np.ndarray:
    """The vertices of convex CCW polygon ``poly`` (V, 2) moved inwards so that its edges
    lie ``r`` inside the original ones (each vertex along its inward bisector by
    ``r / sin(half the interior angle)``)."""
    out = np.empty_like(poly)
    V = len(poly)
    for k in range(V):
        u1 = poly[k - 1] - poly[k]
        u2 = poly[(k + 1) % V] - poly[k]
        u1 /= np.linalg.norm(u1)
        u2 /= np.linalg.norm(u2)
        half = 0.5 * np.arccos(np.clip(u1 @ u2, -1.0, 1.0))
        bis = u1 + u2
        out[k] = poly[k] + bis / np.linalg.norm(bis) * (r / np.sin(half))
    return out


def export(sim, directory: Path, steps: int, thermo_every: int = 1000000) -> Path:
    """Write the LAMMPS data file and input of scene 0 of ``sim``; returns the input.
    The timed run prints (and flushes) its step every ``thermo_every`` steps."""
    from tigrain.engine import Engine

    e = sim.engine
    q = e.read("grain_q", 0)
    rot = e.read("grain_rot", 0)
    mass = e.read("grain_mass", 0)
    inertia = e.read("grain_inertia", 0)
    radius = e.read("grain_radius", 0)
    p = sim.params[0]
    width, height = p[Engine.P_WIDTH], p[Engine.P_HEIGHT]
    kn = p[Engine.P_KN]
    g = np.array([p[Engine.P_GX], p[Engine.P_GY]])  # the scene's gravity
    g_norm = float(np.linalg.norm(g))
    m_red = 0.5 * float(np.mean(mass))
    gamma_n = p[Engine.P_ALPHA_N] * np.sqrt(m_red * kn)
    gamma_t = p[Engine.P_ALPHA_T] * np.sqrt(m_red * p[Engine.P_KT])
    n = len(mass)
    V = rot.shape[1]
    pad = 2.0 * float(radius.max())
    lines = [f"tigrain settled-175 bed for LAMMPS (benchmarks/lammps_reference.py)",
             f"{n} atoms", f"{n} bodies", "1 atom types",
             f"{-pad:.17g} {width + pad:.17g} xlo xhi",
             f"{-pad:.17g} {height:.17g} ylo yhi", "-0.5 0.5 zlo zhi", "", "Atoms", ""]
    for i in range(n):
        lines.append(f"{i + 1} 1 1 {mass[i]:.17g} {q[i, 0]:.17g} {q[i, 1]:.17g} 0")
    lines += ["", "Bodies", ""]
    for i in range(n):
        poly = inward_offset(rot[i].astype(float), ROUNDING)
        lines.append(f"{i + 1} 1 {6 + 3 * V + 1}")
        lines.append(f"{V}")
        # space-frame inertia tensor: z the principal axis of the 2-D body
        lines.append(f"{0.5 * inertia[i]:.17g} {0.5 * inertia[i]:.17g} {inertia[i]:.17g} 0 0 0")
        lines += [f"{x:.17g} {y:.17g} 0" for x, y in poly]
        lines.append(f"{2.0 * ROUNDING:.17g}")
    (directory / "bed.data").write_text("\n".join(lines) + "\n")
    script = f"""# written by benchmarks/lammps_reference.py
units si
dimension 2
boundary f f p
atom_style body rounded/polygon {V} {V}
atom_modify map array
read_data bed.data
pair_style body/rounded/polygon {gamma_n:.17g} {gamma_t:.17g} {p[Engine.P_MU]:.17g} 1.0 {2.0 * ROUNDING:.17g}
pair_coeff * * {kn:.17g} 0.0
comm_modify vel yes
neighbor {p[Engine.P_SKIN]:.17g} bin
neigh_modify every 1 delay 0 check yes
timestep 1.0e-6
fix 1 all nve/body
fix 2 all enforce2d
fix 3 all gravity {g_norm:.17g} vector {g[0] / g_norm:.17g} {g[1] / g_norm:.17g} 0
fix 4 all wall/body/polygon {kn:.17g} {gamma_n:.17g} {gamma_t:.17g} xplane 0.0 {width:.17g}
fix 5 all wall/body/polygon {kn:.17g} {gamma_n:.17g} {gamma_t:.17g} yplane 0.0 NULL
thermo_style custom step ke
thermo 1000000
run 2000
thermo {thermo_every}
thermo_modify flush yes
run {steps}
"""
    path = directory / "in.bed"
    path.write_text(script)
    return path


def run_lammps(lmp: str, script: Path, env: dict) -> tuple[float, str]:
    """LAMMPS's steps per second of the timed run (its second "Loop time" line)."""
    out = subprocess.run([str(Path(lmp).resolve()), "-in", script.name, "-log", "none"],
                         cwd=script.parent, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"LAMMPS failed ({out.returncode}):\n{out.stdout[-2000:]}"
                         f"\n{out.stderr[-2000:]}")
    loops = re.findall(r"Loop time of (\S+) on \d+ procs for (\d+) steps with (\d+) atoms",
                       out.stdout)
    if len(loops) < 2:
        raise SystemExit(f"no timed loop in LAMMPS's output:\n{out.stdout[-2000:]}")
    seconds, steps, _ = loops[-1]
    return int(steps) / float(seconds), out.stdout


def tigrain_worker(segment: int) -> None:
    """``--together``'s tigrain side: the settled bed stepped in timed segments until a
    line arrives on stdin; one line a segment, ``SEG start end steps`` (monotonic clock)."""
    from tigrain.protocol.beds import settled_simulation
    from tigrain.bench import timed_segment

    _, sim = settled_simulation("assets/scenes/partial.toml", [], 1)
    sim.step(2000, dt=1e-6)  # warm-up
    print("READY", flush=True)
    while not select.select([sys.stdin], [], [], 0.0)[0]:
        t0 = time.monotonic()
        timed_segment(sim, segment, 1e-6)
        print(f"SEG {t0!r} {time.monotonic()!r} {segment}", flush=True)


def together_round(lmp: str, script: Path, env: dict, lammps_core: int, tigrain_core: int,
                   segment: int) -> tuple[float, float, float, float, str]:
    """One round of ``--together``: returns LAMMPS's steps/s (its "Loop time"), tigrain's
    steps/s over its segments inside LAMMPS's timed window, the window's length, LAMMPS's
    loop time, and LAMMPS's output."""
    worker = subprocess.Popen(
        ["taskset", "-c", str(tigrain_core), sys.executable, "-m", "benchmarks.lammps_reference",
         "--tigrain-worker", "--segment", str(segment)],
        cwd=ROOT, env=dict(os.environ, TIGRAIN_THREADS="1", OMP_NUM_THREADS="1"),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    for line in worker.stdout:  # Taichi's banner first
        if line.strip() == "READY":
            break
    else:
        raise SystemExit(f"the tigrain worker did not start (exit {worker.wait()})")
    lmp_proc = subprocess.Popen(
        ["taskset", "-c", str(lammps_core), str(Path(lmp).resolve()), "-in", script.name,
         "-log", "none"], cwd=script.parent, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    out, stamps, timed = [], [], False
    for line in lmp_proc.stdout:  # the timed run's step lines, as they are flushed
        now = time.monotonic()
        out.append(line)
        if line.startswith("Loop time"):
            timed = True  # the warm-up's loop has ended: the next step lines are timed
        elif timed and re.fullmatch(r"\s*\d+\s+\S+\s*", line):
            stamps.append(now)
    lmp_proc.wait()
    tail, _ = worker.communicate("STOP\n")
    text = "".join(out)
    if lmp_proc.returncode != 0:
        raise SystemExit(f"LAMMPS failed ({lmp_proc.returncode}):\n{text[-2000:]}")
    loops = re.findall(r"Loop time of (\S+) on \d+ procs for (\d+) steps", text)
    if len(loops) < 2 or len(stamps) < 2:
        raise SystemExit(f"no timed loop in LAMMPS's output:\n{text[-2000:]}")
    loop_s, steps = float(loops[-1][0]), int(loops[-1][1])
    start, end = stamps[0], stamps[-1]
    return steps / loop_s, rate_inside(tail, start, end), end - start, loop_s, text


def rate_inside(worker_output: str, start: float, end: float) -> float:
    """Steps per second over the worker's ``SEG`` segments that lie wholly inside
    ``[start, end]`` (LAMMPS's timed window, the same monotonic clock)."""
    inside = [(float(b) - float(a), int(n)) for _, a, b, n in
              (line.split() for line in worker_output.splitlines() if line.startswith("SEG "))
              if float(a) >= start and float(b) <= end]
    if not inside:
        raise SystemExit("no tigrain segment lies inside LAMMPS's timed run: use more "
                         "--lammps-steps or a shorter --segment")
    return sum(n for _, n in inside) / sum(t for t, _ in inside)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lmp", help="the LAMMPS executable (with the BODY package)")
    ap.add_argument("--lmp-env", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=20000, help="tigrain's steps a round")
    ap.add_argument("--lammps-steps", type=int, help="LAMMPS's steps a round")
    ap.add_argument("--out", help="keep the LAMMPS files and logs here")
    ap.add_argument("--together", action="store_true",
                    help="run both at once, one on each core, swapped each round")
    ap.add_argument("--segment", type=int, default=1000,
                    help="--together: tigrain's steps a timed segment, LAMMPS's a line")
    ap.add_argument("--tigrain-worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.tigrain_worker:
        tigrain_worker(args.segment)
        return 0
    if not args.lmp:
        ap.error("the LAMMPS executable is needed: --lmp PATH")
    from tigrain.protocol.beds import settled_simulation
    from tigrain.bench import timed_segment

    env = dict(os.environ, OMP_NUM_THREADS="1")
    for item in args.lmp_env:
        name, _, value = item.partition("=")
        env[name] = value
    directory = Path(args.out or tempfile.mkdtemp(prefix="lammps-ref-"))
    directory.mkdir(parents=True, exist_ok=True)
    scene, sim = settled_simulation("assets/scenes/partial.toml", [], 1)
    n = scene.grains.count
    script = export(sim, directory, args.lammps_steps or max(args.steps // 4, 1),
                    args.segment if args.together else 1000000)
    ratios = []
    if args.together:
        del sim  # the worker processes step their own copies of the bed
        for r in range(args.rounds):
            lammps_core, tigrain_core = (0, 1) if r % 2 == 0 else (1, 0)
            lam, tig, window, loop_s, log = together_round(
                args.lmp, script, env, lammps_core, tigrain_core, args.segment)
            (directory / f"round{r + 1}.log").write_text(log)
            ratios.append(tig / lam)
            print(f"round {r + 1}: LAMMPS {lam:,.0f} steps/s (core {lammps_core}, "
                  f"{lam * n / 1e6:.2f} M grain-steps/s; loop {loop_s:.2f} s, window "
                  f"{window:.2f} s), tigrain {tig:,.0f} steps/s (core {tigrain_core}, "
                  f"{tig * n / 1e6:.2f} M), tigrain/LAMMPS {ratios[-1]:.2f}", flush=True)
        print(f"median tigrain/LAMMPS over {len(ratios)} rounds, run together: "
              f"{statistics.median(ratios):.2f} (min {min(ratios):.2f}, max "
              f"{max(ratios):.2f}); files in {directory}")
        return 0
    sim.step(2000, dt=1e-6)  # warm-up
    for r in range(args.rounds):
        rates = {}
        for side in (("lammps", "tigrain") if r % 2 == 0 else ("tigrain", "lammps")):
            if side == "lammps":
                rates[side], log = run_lammps(args.lmp, script, env)
                (directory / f"round{r + 1}.log").write_text(log)
            else:
                rates[side] = timed_segment(sim, args.steps, 1e-6)
        ratios.append(rates["tigrain"] / rates["lammps"])
        print(f"round {r + 1}: LAMMPS {rates['lammps']:,.0f} steps/s "
              f"({rates['lammps'] * n / 1e6:.2f} M grain-steps/s), tigrain "
              f"{rates['tigrain']:,.0f} steps/s ({rates['tigrain'] * n / 1e6:.2f} M), "
              f"tigrain/LAMMPS {ratios[-1]:.2f}", flush=True)
    print(f"median tigrain/LAMMPS over {len(ratios)} rounds: {statistics.median(ratios):.2f} "
          f"(min {min(ratios):.2f}, max {max(ratios):.2f}); files in {directory}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
