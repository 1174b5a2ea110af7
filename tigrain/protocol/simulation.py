"""The protocol of a run, for a batch of scenes sharing one Engine.

1. Generation: seeded shapes on a jittered lattice, no overlap (:mod:`tigrain.physics.packing`).
2. Deposition under gravity until equilibrium: the rms grain speed below
   ``protocol.v_rms`` and the fastest grain below ``protocol.v_max``, both held
   for ``protocol.hold`` seconds (checked every ``protocol.sample_interval``).
3. The sleeper is placed on the free surface (its bottom ``sleeper.drop_height`` above
   the highest grain under it) and carries ``F0`` until the same criterion holds, with
   the sleeper's speed also below ``protocol.v_max``.
4. ``N`` cycles of the load ``F(t)`` of ``load.form`` (the printed ``F0 + dF sin(2 pi f
   t)``, or the haversine ``F0 + dF (1 - cos(2 pi f t)) / 2`` that never drops below
   ``F0``, or the sine clipped at 0: docs/model.md); the time step is shortened (by less than
   one part in ``steps_per_sample``) so that one sample interval holds a whole number of
   steps and a cycle exactly ``record.samples_per_cycle`` samples.

The simulation hands numpy snapshots and measurements to an observer (the recorder,
tests); it never imports rerun. Before loading, phases run on the ``setup_time``
timeline (s since generation); the load runs on ``time`` (s since loading started).
"""

from __future__ import annotations

import math
import os
import time as wallclock
from dataclasses import dataclass, field

import numpy as np

from .. import runtime
from ..engine import AC, CH, FAILURES, LOAD_FORMS, N_PARAMS, Layout, cell_grid
from ..engine.engine import Engine
from ..errors import SceneError, SimulationError
from ..physics.packing import grain_set, lattice_positions
from ..scene import G, Scene, compile_key
from .checkpoint import jsonable, read_state, save_state
from .observers import Observer, Snapshot

__all__ = ["Simulation", "SceneState", "layout_for", "schedule_for", "engine_for",
           "outline_top"]


def outline_top(verts: np.ndarray, x_max: float) -> float:
    """Highest point of the outlines ``verts`` (N, V, 2) over ``x <= x_max``, m (-inf if
    none reaches there). An edge that crosses ``x = x_max`` counts up to the crossing: a
    grain straddling the sleeper's edge can reach higher there than any of its vertices
    under the sleeper (placing the sleeper on those vertices once started the static load
    with a 1.3 mm overlap at the sleeper's corner)."""
    a = verts
    b = np.roll(verts, -1, axis=1)
    ends = np.where(a[..., 0] <= x_max, a[..., 1], -np.inf)
    top = float(ends.max()) if ends.size else -np.inf
    cross = (a[..., 0] - x_max) * (b[..., 0] - x_max) < 0.0
    if cross.any():
        a, b = a[cross], b[cross]
        y = a[:, 1] + (x_max - a[:, 0]) / (b[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        top = max(top, float(y.max()))
    return top


@dataclass
class SceneState:
    """Host-side bookkeeping of one scene of the batch."""

    scene: Scene
    grains: dict
    phase: str = "generated"
    setup_time: float = 0.0
    y0: float = math.nan  # sleeper height when loading starts, m
    dt_load: float = math.nan
    steps_per_sample: int = 0
    cycles_done: int = 0
    equilibrium: dict = field(default_factory=dict)
    deposition: dict = field(default_factory=dict)
    static: dict = field(default_factory=dict)


def layout_for(scenes: list[Scene]) -> Layout:
    """The compile-time Layout of a batch; every scene must share the compile-time keys."""
    first = scenes[0]
    for s in scenes[1:]:
        if compile_key(s) != compile_key(first):
            diff = [a for a, b in zip(compile_key(first), compile_key(s)) if a != b]
            raise SceneError(f"{diff[0][0]}.{diff[0][1]}", diff[0][2],
                             "scenes of one batch must agree on compile-time keys")
    r_max = max(s.grains.r_max for s in scenes)
    skin = max(s.solver.skin for s in scenes) * r_max
    width = max(s.container.width for s in scenes)
    height = max(s.container.height for s in scenes)
    _, nx, ny = cell_grid(width, height, r_max, skin)
    rec = first.record
    return Layout(
        n_scenes=len(scenes), n_grains=first.grains.count, n_vertices=first.grains.vertices,
        contacts_per_grain=first.solver.contacts_per_grain,
        neighbours_per_grain=first.solver.neighbours_per_grain,
        cells_x=nx, cells_y=ny, cell_capacity=16,
        integrator=first.solver.integrator, gear_values=first.solver.gear_values,
        friction=first.friction_on, sliding=first.contact.sliding,
        force_point=first.contact.force_point,
        symmetry_dashpot=first.contact.symmetry_dashpot,
        sleeper=first.sleeper.enabled, energy=rec.energy, openings=rec.openings,
        openings_capacity=rec.openings_capacity,
        schedule=schedule_for(first.solver.schedule, first.solver.arch),
        settle_damping=first.protocol.settle_damping > 0,
        sample_capacity=max(max(s.record.samples_per_cycle // s.record.frames_per_cycle
                                for s in scenes), 1),
    )


def schedule_for(schedule: str, arch: str) -> str:
    """The schedule a ``solver.schedule`` setting resolves to: ``auto`` is the
    grain-parallel schedule on a GPU and the scene-serial one on a CPU, where it is the
    faster up to the largest scenes measured (docs/performance.md, "Two schedules")."""
    if schedule == "auto":
        return "grain" if arch == "cuda" else "scene"
    return schedule


_ENGINES: dict = {}


def engine_for(layout: Layout, arch: str, precision: str) -> Engine:
    """One Engine per layout and process (compiling is the expensive part).

    On the CPU the scene-serial schedule runs one thread a scene, so the thread pool is
    capped at the batch size (idle pool threads of two processes fight for the cores);
    the grain-parallel schedule takes every core.
    """
    threads = None
    if arch == "cpu" and not runtime.initialised() and layout.schedule == "scene":
        threads = min(layout.n_scenes, os.cpu_count() or 1)
    runtime.init(arch=arch, precision=precision, threads=threads, once=True)
    if layout not in _ENGINES:
        _ENGINES[layout] = Engine(layout)
    return _ENGINES[layout]


class Simulation:
    """Generation, deposition, static load and cyclic loading of a batch of scenes."""

    def __init__(self, scenes: list[Scene] | Scene, observer: Observer | None = None,
                 shapes: list[np.ndarray] | None = None):
        """``shapes`` optionally replaces the seeded shapes: one (N, V, 2) array of CCW
        vertices per scene (centred on their centroids here)."""
        self.scenes = [scenes] if isinstance(scenes, Scene) else list(scenes)
        if not self.scenes:
            raise ValueError("a Simulation needs at least one scene")
        self.observer = observer or Observer()
        self.layout = layout_for(self.scenes)
        first = self.scenes[0]
        self.engine = engine_for(self.layout, first.solver.arch, first.solver.precision)
        self.states = []
        for k, sc in enumerate(self.scenes):
            rng = np.random.default_rng(sc.seed)
            given = None if shapes is None else shapes[k]
            self.states.append(SceneState(sc, grain_set(sc, rng, given)))
        self.params = np.zeros((len(self.scenes), N_PARAMS))
        self.wall_time = {"compile_and_setup": 0.0}
        self._generate()

    # -- set-up ------------------------------------------------------------------------
    def _generate(self) -> None:
        L, e = self.layout, self.engine
        S, N, V = L.n_scenes, L.n_grains, L.n_vertices
        body = np.zeros((S, N, V, 2))
        mass = np.zeros((S, N))
        inertia = np.zeros((S, N))
        radius = np.zeros((S, N))
        q = np.zeros((S, N, 3))
        for s, st in enumerate(self.states):
            sc = st.scene
            g = st.grains
            body[s], mass[s], inertia[s], radius[s] = (g["vertices"], g["mass"],
                                                       g["inertia"], g["radius"])
            rng = np.random.default_rng([sc.seed, 1])
            q[s, :, :2] = lattice_positions(sc, g["radius"], rng)
            self.write_params(s, dt=sc.solver.dt, load_on=0, sleeper_on=0)
        e.grain_body.from_numpy(body)
        e.grain_mass.from_numpy(mass)
        e.grain_inertia.from_numpy(inertia)
        e.grain_radius.from_numpy(radius)
        e.grain_q.from_numpy(q)
        zeros = np.zeros((S, N, 3))
        for fld in (e.grain_v, e.grain_a):
            fld.from_numpy(zeros)
        if L.integrator == "gear":
            e.grain_d3.from_numpy(zeros)
            if L.gear_values >= 5:
                e.grain_d4.from_numpy(zeros)
            if L.gear_values >= 6:
                e.grain_d5.from_numpy(zeros)
        for fld in (e.sleeper_q, e.sleeper_v, e.sleeper_a, e.sleeper_d3, e.sleeper_d4,
                    e.sleeper_d5):
            fld.from_numpy(np.zeros((S, 3)))
        e.contact_count.from_numpy(np.zeros((S, N), dtype=np.int32))
        e.contact_other.fill(-1)
        e.time.from_numpy(np.zeros(S))
        e.steps.fill(0)
        e.fail.fill(0)
        e.fail_claim.fill(0)
        e.event_count.fill(0)
        e.energy_acc.fill(0.0)
        e.rebuild.fill(1)
        # the initial acceleration is gravity (no contact in a loose packing)
        a0 = np.zeros((S, N, 3))
        a0[..., 1] = -G
        e.grain_a.from_numpy(a0)
        self.push_params()
        e.prepare()
        e.reset_accumulators()
        for st in self.states:
            st.phase = "generated"

    def write_params(self, s: int, *, dt: float | None = None, load_on: int | None = None,
                      sleeper_on: int | None = None) -> None:
        """Scene s's row of run-time parameters from its scene; the phase flags (``dt``,
        the load, the sleeper) change only where given (the set-up damping is the set-up
        phases' own: :meth:`_settle`)."""
        sc = self.states[s].scene
        P = self.params[s]
        E = Engine
        if dt is not None:
            P[E.P_DT] = dt
        P[E.P_KN], P[E.P_KT] = sc.k_n, sc.k_t
        P[E.P_MU], P[E.P_MU_WALL] = sc.contact.mu, sc.contact.mu_wall
        P[E.P_ALPHA_N], P[E.P_ALPHA_T] = sc.contact.alpha_n, sc.contact.alpha_t
        P[E.P_GX], P[E.P_GY] = 0.0, -G
        P[E.P_WIDTH], P[E.P_HEIGHT] = sc.container.width, sc.container.height
        P[E.P_F0], P[E.P_DF] = sc.load.F0, sc.load.dF
        P[E.P_OMEGA] = 2.0 * math.pi * sc.load.frequency
        P[E.P_LOAD_FORM] = LOAD_FORMS[sc.load.form]
        if load_on is not None:
            P[E.P_LOAD_ON] = load_on
            P[E.P_EVENTS_ON] = load_on
        if sleeper_on is not None:
            P[E.P_SLEEPER_ON] = sleeper_on
        P[E.P_SLEEPER_MASS] = sc.sleeper.mass
        r_max = float(self.states[s].grains["radius"].max())
        P[E.P_SLEEPER_XL] = -2.0 * r_max  # beyond the symmetry plane: its corner never acts
        full = sc.sleeper.width_fraction >= 1.0
        P[E.P_SLEEPER_XR] = sc.container.width + 2.0 * r_max if full else sc.sleeper_width
        P[E.P_SLEEPER_H] = sc.sleeper.height
        P[E.P_SKIN] = sc.solver.skin * sc.grains.r_max
        P[E.P_CELL] = cell_grid(sc.container.width, sc.container.height,
                                float(self.layout_radius()), P[E.P_SKIN])[0]
        P[E.P_MAX_DEPTH] = sc.solver.max_overlap * sc.grains.r_min
        P[E.P_PERM_AGE] = sc.permanent_age_s

    def layout_radius(self) -> float:
        return max(float(st.grains["radius"].max()) for st in self.states)

    def push_params(self) -> None:
        self.engine.param.from_numpy(self.params)

    # -- scripting: explicit states, gravity, loads (tests, hard cases) --------------------
    def set_state(self, s: int, pos: np.ndarray, angle: np.ndarray | None = None,
                  vel: np.ndarray | None = None, omega: np.ndarray | None = None) -> None:
        """Put scene s's grains at ``pos`` (N, 2) with ``angle`` (N,), velocities (N, 2) and
        spins (N,); higher derivatives restart from gravity, contact history is cleared."""
        e = self.engine
        N = self.layout.n_grains
        q = e.grain_q.to_numpy()
        v = e.grain_v.to_numpy()
        q[s, :, :2] = pos
        q[s, :, 2] = 0.0 if angle is None else angle
        v[s] = 0.0
        if vel is not None:
            v[s, :, :2] = vel
        if omega is not None:
            v[s, :, 2] = omega
        e.grain_q.from_numpy(q)
        e.grain_v.from_numpy(v)
        a = e.grain_a.to_numpy()
        a[s] = 0.0
        a[s, :, 0] = self.params[s, Engine.P_GX]
        a[s, :, 1] = self.params[s, Engine.P_GY]
        e.grain_a.from_numpy(a)
        if self.layout.integrator == "gear":
            for fld, on in ((e.grain_d3, True), (e.grain_d4, self.layout.gear_values >= 5),
                            (e.grain_d5, self.layout.gear_values >= 6)):
                if on:
                    d = fld.to_numpy()
                    d[s] = 0.0
                    fld.from_numpy(d)
        cc = e.contact_count.to_numpy()
        cc[s] = 0
        e.contact_count.from_numpy(cc)
        co = e.contact_other.to_numpy()
        co[s] = -1
        e.contact_other.from_numpy(co)
        e.prepare()
        assert N == len(pos)

    def set_gravity(self, s: int, gx: float, gy: float) -> None:
        """Gravity vector of scene s, m/s2 (an incline is a tilted gravity)."""
        self.params[s, Engine.P_GX], self.params[s, Engine.P_GY] = gx, gy
        self.push_params()

    def set_sleeper(self, s: int, y: float, v: float = 0.0, load: str = "static") -> None:
        """Put the sleeper's bottom at ``y`` (m) moving at ``v`` (m/s); ``load`` is 'static'
        (F0), 'cyclic' (the load of ``load.form`` from the current time) or 'none' (gravity
        only)."""
        e = self.engine
        for fld, value in ((e.sleeper_q, y), (e.sleeper_v, v), (e.sleeper_a, -G)):
            arr = fld.to_numpy()
            arr[s] = (0.0, value, 0.0)
            fld.from_numpy(arr)
        for fld in (e.sleeper_d3, e.sleeper_d4, e.sleeper_d5):
            arr = fld.to_numpy()
            arr[s] = 0.0
            fld.from_numpy(arr)
        self.write_params(s, sleeper_on=1, load_on=1 if load == "cyclic" else 0)
        if load == "none":
            self.params[s, Engine.P_F0] = 0.0
        self.push_params()

    def step(self, n_steps: int, dt: float | None = None) -> list[dict]:
        """Advance every scene by ``n_steps`` steps (of ``dt``, default solver.dt) as one
        sample; returns each scene's sample channels at the end."""
        for s, st in enumerate(self.states):
            self.params[s, Engine.P_DT] = dt or st.scene.solver.dt
        self.push_params()
        steps = np.full(len(self.states), n_steps, dtype=np.int64)
        buf = self._advance(1, steps)
        return [{k: float(v[0]) for k, v in self._channels(buf, s).items()}
                for s in range(len(self.states))]

    def elastic_energy(self) -> np.ndarray:
        """Linear-spring elastic energy of every scene's contacts, J."""
        out = np.zeros(len(self.states))
        self.engine.elastic_energy(out)
        return out

    # -- checkpoints ------------------------------------------------------------------------
    HOST_FIELDS = ("phase", "setup_time", "y0", "dt_load", "steps_per_sample", "cycles_done",
                   "equilibrium", "deposition", "static")

    def save_checkpoint(self, path, extra: dict | None = None,
                        arrays: dict[str, np.ndarray] | None = None) -> None:
        """Write the whole state (engine fields, host bookkeeping, parameters) to ``path``
        (:func:`tigrain.protocol.checkpoint.save_state`; ``extra`` and ``arrays`` come back
        from :func:`~tigrain.protocol.checkpoint.read_extra`)."""
        fields, params, host = self.state()
        save_state(path, fields, params, host, repr(self.layout),
                   [st.scene.name for st in self.states], extra, arrays)

    def state(self) -> tuple[dict[str, np.ndarray], np.ndarray, list[dict]]:
        """The whole state: engine fields, parameters (a copy) and each scene's host
        bookkeeping (:attr:`HOST_FIELDS`, JSON-able); :meth:`restore_state` takes it back."""
        host = [{k: jsonable(getattr(st, k)) for k in self.HOST_FIELDS} for st in self.states]
        return self.engine.state_arrays(), self.params.copy(), host

    def restore_state(self, fields: dict[str, np.ndarray], params: np.ndarray,
                      host: list[dict], source: str = "the state") -> None:
        """Put back a :meth:`state` of this batch layout; ``source`` names it in errors."""
        try:  # the field shapes decide compatibility (the integrator may differ)
            self.engine.restore_arrays(fields)
        except (ValueError, KeyError) as exc:
            raise SimulationError(f"{source} does not fit this run: {exc} (this run has "
                                  f"{self.layout!r})") from None
        self.params = np.array(params)
        self.restore_host(host)
        self.push_params()

    def load_checkpoint(self, path) -> None:
        """Restore a state written by :meth:`save_checkpoint` for the same batch layout."""
        meta, fields, params = read_state(path, len(self.states))
        self.restore_state(fields, params, meta["host"],
                           f"checkpoint {path} (written for {meta['compile_key']})")

    def restore_host(self, host: list[dict]) -> None:
        """Put each scene's host bookkeeping (:attr:`HOST_FIELDS`) back from a checkpoint."""
        for st, h in zip(self.states, host):
            for k, v in h.items():
                setattr(st, k, v)

    def adopt_state(self, path) -> list[str]:
        """Continue the bed of a checkpoint written by a run with other settings (another
        integrator, precision, stiffness or time step): grain and sleeper states and the
        contacts with their history are taken over; what this layout holds and the
        checkpoint's does not (the Gear derivatives of a Verlet state, say) restarts from
        zero, and every parameter comes from this run's scenes. Returns the fields not
        taken over. The checkpoint must hold as many scenes and grains.

        The overlaps are taken over as they are, so with other contact stiffnesses they
        carry other forces: the bench's statically loaded bed taken over by contacts four times
        as stiff lifts its sleeper by 0.33 mm in 5 ms, where at its own stiffness it sinks
        by 0.02 mm (``benchmarks/stiffness_takeover.py``; ``benchmarks/ensemble.py
        --same-beds deposited`` re-settles a deposited bed instead)."""
        meta, arrays, params = read_state(path, len(self.states))
        sleeper_on = params[:, Engine.P_SLEEPER_ON]
        arrays.pop("param", None)
        if arrays["grain_q"].shape[1] != self.layout.n_grains:
            raise SimulationError(f"checkpoint {path} holds {arrays['grain_q'].shape[1]} "
                                  f"grains, this run has {self.layout.n_grains}")
        kept = self.engine.restore_arrays(arrays, partial=True)
        self.restore_host(meta["host"])
        for s in range(len(self.states)):
            self.write_params(s, sleeper_on=int(sleeper_on[s] > 0 and self.layout.sleeper))
        self.push_params()
        return kept

    # -- stepping ------------------------------------------------------------------------
    def _advance(self, n_samples: int, steps: np.ndarray) -> np.ndarray:
        """Advance every scene; returns the sample buffer (S, n_samples, channels)."""
        self.engine.advance(n_samples, steps.astype(np.int32))
        self._raise_failures()
        return self.engine.read("sample_buf")[:, :n_samples]

    def _raise_failures(self) -> None:
        s = self.engine.first_failed_scene()
        if s < 0:
            return
        code, grain, other = (int(v) for v in self.engine.fail.to_numpy()[s])
        step = int(self.engine.fail_step.to_numpy()[s])
        value = float(self.engine.fail_value.to_numpy()[s])
        what, cause = FAILURES[code]
        st = self.states[s]
        where = f"grain {grain}" if grain >= 0 else "the deepest contact"
        detail = f" (value {value:.3g})" if value else ""
        raise SimulationError(
            f"scene '{st.scene.name}' (batch index {s}, seed {st.scene.seed}) stopped at step "
            f"{step} during {st.phase}: {what} at {where}{detail}; likely cause: {cause}",
            scene_index=s)

    def _channels(self, buf: np.ndarray, s: int) -> dict[str, np.ndarray]:
        return {name: buf[s, :, k] for name, k in CH.items()}

    # -- phases --------------------------------------------------------------------------
    def _settle(self, phase: str, max_time_of, with_sleeper: bool) -> None:
        """Run scenes until the equilibrium criterion holds (or fail after max_time)."""
        e = self.engine
        S = len(self.states)
        steps = np.zeros(S, dtype=np.int64)
        for s, st in enumerate(self.states):
            st.phase = phase
            pr = st.scene.protocol
            steps[s] = max(1, round(pr.sample_interval / st.scene.solver.dt))
            self.write_params(s, dt=st.scene.solver.dt)
        self.push_params()
        try:
            self._settle_until_calm(phase, max_time_of, with_sleeper, steps)
        finally:  # the damping belongs to the set-up phases alone
            self.params[:, Engine.P_DAMP] = 0.0
            self.push_params()
        # events of the set-up phases are not openings of the loaded bed
        e.event_count.fill(0)

    def _settle_until_calm(self, phase: str, max_time_of, with_sleeper: bool,
                           steps: np.ndarray) -> None:
        S = len(self.states)
        held = np.zeros(S)
        longest = np.zeros(S)  # the longest time the criterion held, for the error
        elapsed = np.zeros(S)
        done = np.zeros(S, dtype=bool)
        frame_every = np.zeros(S)
        for s, st in enumerate(self.states):
            n_frames = max(st.scene.record.deposition_frames // 2, 1)
            frame_every[s] = max_time_of(st) / n_frames
        next_frame = np.zeros(S)
        t_start = np.array([st.setup_time for st in self.states])
        damped_from = [None] * S  # when the set-up damping came on (protocol.damping_after)
        while not done.all():
            for s, st in enumerate(self.states):
                pr = st.scene.protocol
                if (pr.settle_damping > 0 and damped_from[s] is None and not done[s]
                        and elapsed[s] >= pr.damping_after):
                    damped_from[s] = float(elapsed[s])
                    self.params[s, Engine.P_DAMP] = pr.settle_damping
                    self.push_params()
                    self.observer.on_phase(s, phase + " damped", {
                        "time": damped_from[s], "settle_damping": pr.settle_damping})
            active = np.where(done, 0, steps)
            buf = self._advance(1, active)
            for s, st in enumerate(self.states):
                if done[s]:
                    continue
                dt = st.scene.solver.dt
                elapsed[s] += steps[s] * dt
                st.setup_time = t_start[s] + elapsed[s]
                ch = self._channels(buf, s)
                n = st.scene.grains.count
                pr = st.scene.protocol
                ke, vmax = ch["kinetic"][-1], ch["v_max"][-1]
                v_rms = math.sqrt(2.0 * ke / st.grains["mass"].sum())
                v_sleeper = abs(ch["sleeper_v"][-1]) if with_sleeper else 0.0
                calm = v_rms < pr.v_rms and vmax < pr.v_max and v_sleeper < pr.v_max
                held[s] = held[s] + steps[s] * dt if calm else 0.0
                longest[s] = max(longest[s], held[s])
                samples = {k: v.copy() for k, v in ch.items()}
                samples["time"] = np.array([st.setup_time])
                self.observer.on_samples(s, "setup_time", samples)
                if st.setup_time >= next_frame[s]:
                    self.observer.on_frame(s, "setup_time", st.setup_time, self.snapshot(s))
                    next_frame[s] = st.setup_time + frame_every[s]
                if held[s] >= pr.hold:
                    done[s] = True
                    info = {"time": elapsed[s], "v_rms": v_rms, "v_max": vmax,
                            "steps": int(round(elapsed[s] / dt))}
                    if damped_from[s] is not None:
                        info["damped_from"] = damped_from[s]
                    if phase == "deposition":
                        st.deposition = info
                    else:
                        st.static = info
                    self.observer.on_frame(s, "setup_time", st.setup_time, self.snapshot(s))
                    self.observer.on_phase(s, phase + " done", info)
                elif elapsed[s] > max_time_of(st):
                    sleeper = (f"; sleeper {v_sleeper:.3g} m/s, limit {pr.v_max:.3g}"
                               if with_sleeper else "")
                    raise SimulationError(
                        f"scene '{st.scene.name}' (batch index {s}, seed {st.scene.seed}, dt "
                        f"{dt:.3g} s): {phase} did not reach equilibrium within "
                        f"{max_time_of(st):.3g} s of simulated time (at the end: rms grain "
                        f"speed {v_rms:.3g} m/s, limit {pr.v_rms:.3g}; fastest grain "
                        f"{vmax:.3g} m/s, limit {pr.v_max:.3g}{sleeper}; all below their "
                        f"limits for at most {1e3 * longest[s]:.3g} ms at a time, "
                        f"protocol.hold asks {1e3 * pr.hold:.3g} ms); raise protocol.max_time "
                        "or protocol.static_max_time, or relax protocol.v_rms / v_max; a "
                        "few grains oscillating in place for ever (the contact law's "
                        "self-excited cycle, docs/model.md) come to rest with "
                        "protocol.settle_damping (e.g. 0.7: on after protocol.damping_after "
                        "of a set-up phase)"
                        + (f" (it was {pr.settle_damping} from {damped_from[s]:.3g} s here)"
                           if damped_from[s] is not None else ""),
                        scene_index=s)
            done_frac = float(np.mean(done))
            self.observer.on_progress(done_frac, 1.0, {"phase": phase,
                                                       "setup_time": float(elapsed.max())})

    def deposit(self) -> None:
        """Phase 2: gravity deposition to the equilibrium criterion."""
        self._settle("deposition", lambda st: st.scene.protocol.max_time, with_sleeper=False)

    def place_sleeper(self) -> None:
        """Phase 3a: put the sleeper on the free surface (grains under it)."""
        if not self.layout.sleeper:
            return
        e = self.engine
        q = e.grain_q.to_numpy()
        rot = e.grain_rot.to_numpy()
        sq = e.sleeper_q.to_numpy()
        for s, st in enumerate(self.states):
            top = outline_top(q[s, :, None, :2] + rot[s], self.params[s, Engine.P_SLEEPER_XR])
            sq[s] = (0.0, max(top, 0.0) + st.scene.sleeper.drop_height, 0.0)
            self.write_params(s, sleeper_on=1)
        e.sleeper_q.from_numpy(sq)
        z = np.zeros_like(sq)
        for fld in (e.sleeper_v, e.sleeper_d3, e.sleeper_d4, e.sleeper_d5):
            fld.from_numpy(z)
        a = z.copy()
        a[:, 1] = -G
        e.sleeper_a.from_numpy(a)
        self.push_params()

    def static_load(self) -> None:
        """Phase 3b: the sleeper carries F0 until equilibrium."""
        if not self.layout.sleeper:
            return
        self._settle("static load", lambda st: st.scene.protocol.static_max_time,
                     with_sleeper=True)

    def setup(self) -> None:
        """Phases 1-3: deposit, place the sleeper, static load."""
        t0 = wallclock.perf_counter()
        self.deposit()
        for s, st in enumerate(self.states):
            st.equilibrium = self.bed_state(s)
            self.observer.on_phase(s, "bed", st.equilibrium)
        if self.layout.sleeper:
            self.place_sleeper()
            self.static_load()
        self.wall_time["setup"] = wallclock.perf_counter() - t0

    def load_cycles(self, cycles: int | None = None, *, checkpoint_every: int = 0,
                    on_checkpoint=None) -> None:
        """Phase 4: ``cycles`` load cycles (default ``load.cycles``) on every scene.

        On a state that already did load cycles (a :meth:`load_checkpoint` of a state
        written during loading, or an earlier call) it continues with the next cycle: the
        same steps as an uninterrupted run, so the same results to the bit. ``on_checkpoint(c)`` is called after every
        ``checkpoint_every``-th cycle ``c`` but the last (0: never).
        """
        e = self.engine
        S = len(self.states)
        steps = np.zeros(S, dtype=np.int64)
        n_frame = self.layout.sample_capacity
        done = {st.cycles_done for st in self.states if st.phase == "loading"}
        resuming = bool(done) and max(done) > 0
        if resuming and (len(done) > 1 or any(st.phase != "loading" for st in self.states)):
            raise SimulationError("the scenes of this batch are at different points of the "
                                  f"load (cycles done: {sorted(done)}); cannot continue")
        start = max(done) if resuming else 0
        for s, st in enumerate(self.states):
            rec = st.scene.record
            if rec.samples_per_cycle // rec.frames_per_cycle != n_frame:
                raise SceneError("record.frames_per_cycle", rec.frames_per_cycle,
                                 "samples per frame must agree across a batch")
            if resuming:  # dt, steps, y0 and the parameters come from the checkpoint
                steps[s] = st.steps_per_sample
                self.observer.on_phase(s, "loading resumed", {
                    "cycle": start, "time": float(e.time.to_numpy()[s])})
                continue
            T = st.scene.period
            spc = rec.samples_per_cycle
            st.steps_per_sample = max(1, math.ceil(T / (spc * st.scene.solver.dt)))
            st.dt_load = T / (spc * st.steps_per_sample)
            steps[s] = st.steps_per_sample
            st.y0 = float(e.sleeper_q.to_numpy()[s, 1])
            st.phase = "loading"
            self.write_params(s, dt=st.dt_load, load_on=1)
            self.observer.on_phase(s, "loading", {"dt": st.dt_load, "y0": st.y0,
                                                  "steps_per_sample": st.steps_per_sample})
        if not resuming:
            self.push_params()
            t = np.zeros(S)
            e.time.from_numpy(t)
            e.energy_acc.fill(0.0)
        e.event_count.fill(0)
        e.reset_accumulators()
        n_cycles = max(st.scene.load.cycles for st in self.states) if cycles is None \
            else cycles
        frames_per_cycle = self.states[0].scene.record.samples_per_cycle // n_frame
        if not resuming:
            for s in range(S):
                self.observer.on_frame(s, "time", 0.0, self.snapshot(s))
        t0 = wallclock.perf_counter()
        for c in range(start + 1, n_cycles + 1):
            for f in range(frames_per_cycle):
                buf = self._advance(n_frame, steps)
                self._emit_openings()
                for s, st in enumerate(self.states):
                    ch = self._channels(buf, s)
                    self.observer.on_samples(s, "time", self._derived(st, ch))
                    self.observer.on_frame(s, "time", float(ch["time"][-1]), self.snapshot(s))
            acc = e.read("acc")
            e.reset_accumulators()
            for s, st in enumerate(self.states):
                T = st.scene.period
                values = {
                    "settlement": np.array([st.y0 - acc[s, AC["int_y"]] / T]),
                    "permanent_contacts": np.array([acc[s, AC["int_permanent"]] / T]),
                    "contacts": np.array([acc[s, AC["int_contacts"]] / T]),
                    "peak_acceleration": np.array([acc[s, AC["peak_abs_a"]] / G]),
                    "peak_up_acceleration": np.array([acc[s, AC["peak_a"]] / G]),
                    "peak_down_acceleration": np.array([-acc[s, AC["min_a"]] / G]),
                    # amplitude of the load-frequency harmonic of a(t): (2/T)|int a e^{iwt}|
                    "acceleration_amplitude": np.array([2.0 / T * math.hypot(
                        acc[s, AC["int_a_sin"]], acc[s, AC["int_a_cos"]]) / G]),
                }
                st.cycles_done = c
                self.observer.on_cycles(s, np.array([c]), values)
            elapsed = wallclock.perf_counter() - t0
            self.observer.on_progress(c, n_cycles, {
                "phase": "loading", "time": float(c * self.states[0].scene.period),
                "steps_per_s": (c - start) * frames_per_cycle * n_frame * int(steps.max())
                / elapsed,
            })
            if on_checkpoint is not None and checkpoint_every > 0 \
                    and c % checkpoint_every == 0 and c < n_cycles:
                on_checkpoint(c)
        self.wall_time["loading"] = wallclock.perf_counter() - t0

    def _derived(self, st: SceneState, ch: dict) -> dict:
        out = dict(ch)
        out["settlement"] = st.y0 - ch["sleeper_y"]
        return out

    def _emit_openings(self) -> None:
        if not self.layout.openings:
            return
        e = self.engine
        counts = e.read("event_count")
        if not counts.any():
            return
        real = np.float64 if self.scenes[0].solver.precision == "f64" else np.float32
        for s, n in enumerate(np.minimum(counts, self.layout.openings_capacity)):
            if n:
                t = np.empty(n)
                p = np.empty((n, 2), dtype=real)
                pair = np.empty((n, 2), dtype=np.int32)
                e.copy_openings(s, int(n), t, p, pair)
                order = np.argsort(t, kind="stable")
                self.observer.on_openings(s, t[order], p[order], pair[order])
        e.zero("event_count")

    # -- observation ----------------------------------------------------------------------
    def snapshot(self, s: int) -> Snapshot:
        e = self.engine
        q = e.read("grain_q", s)
        v = e.read("grain_v", s)
        count = e.read("contact_count", s)
        K = self.layout.contacts_per_grain
        mask = np.arange(K)[None, :] < count[:, None]
        owner = np.broadcast_to(np.arange(len(count))[:, None], mask.shape)[mask]
        other = e.read("contact_other", s)[mask]
        ft = e.read("contact_ft", s)[mask]
        sleeper_y = float(e.read("sleeper_q", s)[1]) if (
            self.layout.sleeper and self.params[s, Engine.P_SLEEPER_ON]) else None
        return Snapshot(
            time=float(e.read("time", s)), pos=q[:, :2].copy(), angle=q[:, 2].copy(),
            vel=v, sleeper_y=sleeper_y,
            contact_pairs=np.stack([owner, other], axis=1).astype(np.int64),
            contact_points=e.read("contact_point", s)[mask],
            contact_fn=e.read("contact_fn", s)[mask], contact_ft=ft,
            contact_age=e.read("contact_age", s)[mask],
            contact_depth=e.read("contact_depth", s)[mask],
        )

    def outlines(self, s: int, snap: Snapshot | None = None) -> np.ndarray:
        """World vertices (N, V, 2) of scene s."""
        snap = snap or self.snapshot(s)
        body = self.states[s].grains["vertices"]
        c, sn = np.cos(snap.angle), np.sin(snap.angle)
        rot = np.stack([np.stack([c, -sn], -1), np.stack([sn, c], -1)], -2)  # (N, 2, 2)
        return np.einsum("nij,nvj->nvi", rot, body) + snap.pos[:, None, :]

    def bed_state(self, s: int) -> dict:
        """Equilibrium summary: bed height, solid fraction, coordination, max overlap."""
        snap = self.snapshot(s)
        st = self.states[s]
        sc = st.scene
        n = sc.grains.count
        verts = self.outlines(s, snap)
        height = float(verts[..., 1].max())
        # solid fraction of the band [0, h_core] that excludes the rough top layer
        area = st.grains["area"]
        core = height - 2.0 * sc.grains.r_max
        inside = snap.pos[:, 1] < core
        fraction = float(area[inside].sum() / (sc.container.width * core)) if core > 0 \
            else math.nan
        grain_pairs = snap.contact_pairs[:, 1] < n
        z_gg = int(grain_pairs.sum())
        coordination = 2.0 * z_gg / n
        depth = snap.contact_depth
        return {
            "bed_height": height,
            "solid_fraction": fraction,
            "coordination": coordination,
            "contacts": z_gg,
            "boundary_contacts": int((~grain_pairs).sum()),
            "max_overlap": float(depth.max()) if depth.size else 0.0,
            "mean_overlap": float(depth.mean()) if depth.size else 0.0,
        }


