"""The two schedules that drive the physics (``Layout.schedule``).

* *scene-serial* (``"scene"``): one launch advances every scene by a whole frame interval
  (thousands of steps); the top-level loop runs over scenes (one thread each) and
  everything inside is serial, so forces are accumulated in a fixed order without
  atomics and the result is deterministic and independent of the batch it runs in. Small
  scenes on a CPU need it: a launch costs more than a step.
* *grain-parallel* (``"grain"``): a launch a stage of a step (predict, neighbour cells,
  neighbour lists, contacts, correct, the scene's bodies), each a parallel loop over
  (scene, grain). Contact forces are scattered onto both bodies with atomic adds, so the
  order of a grain's force sum depends on the threads: results agree with the
  scene-serial schedule to round-off. For large scenes and GPUs.
"""

import numpy as np
import taichi as ti

from .layout import SS, N_STEP_STATS, SCENE_PAD, FAIL_OVERLAP, PARAM



class Schedules:
    """The scene-serial and grain-parallel schedules: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def advance_scene(self, s, n_samples, n_steps):
        """Advance scene s by ``n_samples`` samples of ``n_steps`` steps each."""
        dt = self.param[s, PARAM.DT]
        for k in range(n_samples):
            z = 0
            zb = 0
            zp = 0
            depth = 0.0
            for _ in range(n_steps):
                if self.fail[s, 0] == 0:
                    z, zb, zp, depth = self.one_step(s, dt)
                    self.accumulate_step(s, dt, z, zp)
            self.write_sample(s, k, z, zb, zp, depth)

    def advance(self, n_samples: int, steps_per_sample: np.ndarray) -> None:
        """Advance every scene by ``n_samples`` samples of ``steps_per_sample[s]`` steps
        (int32, one a scene; 0 leaves a scene as it is) with the layout's schedule."""
        if self.layout.schedule == "grain":
            self.advance_grains(n_samples, steps_per_sample)
        else:
            self.advance_scenes(n_samples, steps_per_sample)

    @ti.kernel
    def advance_scenes(self, n_samples: ti.i32,
                       steps_per_sample: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        """Scene-serial schedule: each scene advances ``n_samples`` sample intervals.

        One task a scene. The CPU backend runs a top-level loop of fewer than about 1024
        iterations on one thread, so the loop runs over
        ``SCENE_PAD`` iterations a scene in blocks of that size, the first of each
        doing the scene's work: a batch then spreads over the thread pool. One scene runs
        serially (a parallel launch costs 0.1-0.5 ms on the CPU, see Engine.read).
        """
        ti.loop_config(block_dim=SCENE_PAD, serialize=self.layout.n_scenes == 1)
        for t in range(self.layout.n_scenes * SCENE_PAD):
            if t % SCENE_PAD == 0:
                s = t // SCENE_PAD
                self.advance_scene(s, n_samples, steps_per_sample[s])

    # -- the grain-parallel schedule: a launch a stage ------------------------------------
    def advance_grains(self, n_samples: int, steps_per_sample: np.ndarray) -> None:
        """Grain-parallel schedule: seven launches a step, each a parallel loop over
        (scene, grain) or (scene, cell), then one a sample. A scene with fewer steps
        than the longest sits out the rest of the sample; a failed scene stops."""
        steps = np.asarray(steps_per_sample, dtype=np.int32)
        self.set_sample_steps(steps)
        top = int(steps.max()) if steps.size else 0
        for k in range(n_samples):
            self.clear_step_stats()
            for m in range(top):
                self.stage_predict(m)
                self.stage_clear_cells()
                self.stage_bin()
                self.stage_list()
                self.stage_contacts()
                self.stage_correct()
                self.stage_finish()
            self.stage_sample(k)

    @ti.kernel
    def set_sample_steps(self, steps: ti.types.ndarray(dtype=ti.i32, ndim=1)):
        for s in range(self.layout.n_scenes):
            self.sample_steps[s] = steps[s]

    @ti.kernel
    def clear_step_stats(self):
        for s, c in ti.ndrange(self.layout.n_scenes, N_STEP_STATS):
            self.step_stat[s, c] = 0.0

    @ti.kernel
    def stage_predict(self, m: ti.i32):
        """Which scenes take step m, then the predictor of their bodies."""
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            on = 0
            if self.fail[s, 0] == 0 and m < self.sample_steps[s]:
                on = 1
            if on == 1:
                dt = self.param[s, PARAM.DT]
                self.predict_grain(s, i, dt)
                if i == 0:
                    self.predict_sleeper(s, dt)
                    for c in ti.static(range(N_STEP_STATS)):
                        self.step_stat[s, c] = 0.0
            if i == 0:
                self.step_on[s] = on

    @ti.kernel
    def stage_clear_cells(self):
        for s, cx, cy in ti.ndrange(self.layout.n_scenes, self.layout.cells_x,
                                    self.layout.cells_y):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.cell_count[s, cx, cy] = 0

    @ti.kernel
    def stage_bin(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.bin_grain(s, i)

    @ti.kernel
    def stage_list(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1 and self.rebuild[s] != 0:
                self.list_neighbours(s, i)

    @ti.kernel
    def stage_contacts(self):
        """Every grain's owned contacts; the scene's sums of the step gathered with atomic
        adds (integer counts and maxima are exact; energy sums are order-dependent)."""
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1:
                if i == 0 and self.rebuild[s] != 0:  # the lists were rebuilt this step
                    self.rebuild[s] = 0
                    self.rebuilds[s] += 1
                dt = self.param[s, PARAM.DT]
                z, zb, zp, dmi, evi, efi, eri = self.grain_contacts(s, i, dt,
                                                                     self.time[s] + dt)
                ti.atomic_add(self.step_stat[s, SS["contacts"]], z)
                ti.atomic_add(self.step_stat[s, SS["boundary_contacts"]], zb)
                ti.atomic_add(self.step_stat[s, SS["permanent"]], zp)
                ti.atomic_max(self.step_stat[s, SS["depth_max"]], dmi)
                if ti.static(self.layout.energy):
                    ti.atomic_add(self.step_stat[s, SS["dissipated_viscous"]], evi)
                    ti.atomic_add(self.step_stat[s, SS["dissipated_friction"]], efi)
                    ti.atomic_add(self.step_stat[s, SS["contact_residual"]], eri)
                if dmi > self.param[s, PARAM.MAX_DEPTH]:
                    # a grain past the limit (the scene schedule names the deepest one)
                    self.set_fail_at(s, FAIL_OVERLAP, i, -1, dmi, self.steps[s] + 1)

    @ti.kernel
    def stage_correct(self):
        for s, i in ti.ndrange(self.layout.n_scenes, self.layout.n_grains):
            if self.step_on[s] == 1:
                self.correct_grain(s, i, self.param[s, PARAM.DT])

    @ti.kernel
    def stage_finish(self):
        for s in range(self.layout.n_scenes):
            if self.step_on[s] == 1:
                dt = self.param[s, PARAM.DT]
                self.finish_step(s, dt, self.time[s] + dt,
                                 self.step_stat[s, SS["dissipated_viscous"]],
                                 self.step_stat[s, SS["dissipated_friction"]],
                                 self.step_stat[s, SS["contact_residual"]])
                self.accumulate_step(s, dt, int(self.step_stat[s, SS["contacts"]]),
                                     int(self.step_stat[s, SS["permanent"]]))

    @ti.kernel
    def stage_sample(self, k: ti.i32):
        for s in range(self.layout.n_scenes):
            self.write_sample(s, k, int(self.step_stat[s, SS["contacts"]]),
                              int(self.step_stat[s, SS["boundary_contacts"]]),
                              int(self.step_stat[s, SS["permanent"]]),
                              self.step_stat[s, SS["depth_max"]])

    @ti.kernel
    def prepare(self):
        """Neighbour lists, rotations and accelerations consistent with the current state."""
        for s in range(self.layout.n_scenes):
            for i in range(self.layout.n_grains):
                self.rotate(s, i)
            self.build_neighbours(s)  # (the pair gaps need the rotations)

    @ti.kernel
    def elastic_energy(self, out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
        """Each scene's contact elastic energy (see :meth:`elastic`), J."""
        for s in range(self.layout.n_scenes):
            out[s] = self.elastic(s)

    @ti.kernel
    def copy_openings(self, s: ti.i32, n: ti.i32, t: ti.types.ndarray(dtype=ti.f64, ndim=1),
                      point: ti.types.ndarray(ndim=2),
                      pair: ti.types.ndarray(dtype=ti.i32, ndim=2)):
        """The first ``n`` openings of scene s into (n,), (n, 2) and (n, 2) arrays: a
        frame's few events, not the buffers' whole capacity (MB a frame); a serial loop
        on the CPU (see Engine.read)."""
        ti.loop_config(serialize=self.serial_reads)
        for k in range(n):
            t[k] = self.event_time[s, k]
            p = self.event_point[s, k]
            point[k, 0] = p[0]
            point[k, 1] = p[1]
            q = self.event_pair[s, k]
            pair[k, 0] = q[0]
            pair[k, 1] = q[1]

    @ti.kernel
    def first_failed_scene(self) -> ti.i32:
        """The lowest index of a scene that has failed, or -1 (one launch, no copy)."""
        first = -1
        ti.loop_config(serialize=True)
        for s in range(self.layout.n_scenes):
            if first < 0 and self.fail[s, 0] != 0:
                first = s
        return first
