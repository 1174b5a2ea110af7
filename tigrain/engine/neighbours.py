"""Neighbour search: a cell grid of the grains, each grain's list of candidates within its
skin, and the pair gaps that skip the pairs still apart since the build."""

import taichi as ti

from ..physics.geometry import edge_separation
from .layout import FAIL_NEIGHBOURS, FAIL_CELLS, PARAM

vec2 = ti.math.vec2


class Neighbours:
    """The cell grid and the neighbour lists: a part of the :class:`~tigrain.engine.engine.Engine`
    (its fields are ``tigrain.engine.fields``'s)."""

    @ti.func
    def grain_cell(self, s, i):
        """The cell grid's (column, row) of grain i's centroid (clamped to the grid)."""
        cell = self.param[s, PARAM.CELL]
        q = self.grain_q[s, i]
        cx = ti.min(ti.max(int(ti.floor(q[0] / cell)), 0), self.layout.cells_x - 1)
        cy = ti.min(ti.max(int(ti.floor(q[1] / cell)), 0), self.layout.cells_y - 1)
        return cx, cy

    @ti.func
    def bin_grain(self, s, i):
        """Put grain i in its cell (the cells were cleared) and keep its position.

        Grain schedule: the cell's slot is taken with an atomic add, so the order of a
        cell's items, hence of the neighbour lists, depends on the threads."""
        cx, cy = self.grain_cell(s, i)
        k = 0
        if ti.static(self.layout.schedule == "grain"):
            k = ti.atomic_add(self.cell_count[s, cx, cy], 1)
        else:
            k = self.cell_count[s, cx, cy]
        if k < self.layout.cell_capacity:
            self.cell_item[s, cx, cy, k] = i
            if ti.static(self.layout.schedule != "grain"):
                self.cell_count[s, cx, cy] = k + 1
        else:
            self.set_fail(s, FAIL_CELLS, i, k, 0.0)
        self.grain_ref[s, i] = self.grain_q[s, i]
        self.grain_move[s, i] = 0.0

    @ti.func
    def pair_gap(self, s, i, j, ci):
        """The gap of grains i and j that the contact loop may trust until the next build,
        m: their separation on the edge normals of both (a lower bound on their distance,
        separating-axis theorem), less a margin of 1e-9 of the two circumradii; < 0 when
        they touch or nearly do. The margin is far above the rounding of the projections
        and of the overlap's clipping: while the two grains' vertices have moved less than
        this in all (:meth:`moved`), the overlap would find no contact, so skipping the
        pair changes no result."""
        P = self.grain_polygon(s, i, ci)
        Q = self.grain_polygon(s, j, ci)
        gap = ti.max(edge_separation(P, Q), edge_separation(Q, P))
        return gap - 1e-9 * (self.grain_radius[s, i] + self.grain_radius[s, j])

    @ti.func
    def list_neighbours(self, s, i):
        """Grain i's neighbour list: grains j > i of the 3 x 3 cells around it within the
        two circumradii and the skin (each pair listed once, by its lower id), with each
        pair's gap (:meth:`pair_gap`; the rotations must be current)."""
        skin = self.param[s, PARAM.SKIN]
        q = self.grain_q[s, i]
        ci = vec2(q[0], q[1])
        cx, cy = self.grain_cell(s, i)
        n = 0
        for dx, dy in ti.static(ti.ndrange((-1, 2), (-1, 2))):
            x = cx + dx
            y = cy + dy
            if 0 <= x < self.layout.cells_x and 0 <= y < self.layout.cells_y:
                # (an overfull cell has failed the run; its count may pass the capacity)
                for m in range(ti.min(self.cell_count[s, x, y], self.layout.cell_capacity)):
                    j = self.cell_item[s, x, y, m]
                    if j > i:
                        qj = self.grain_q[s, j]
                        reach = self.grain_radius[s, i] + self.grain_radius[s, j] + skin
                        if (vec2(qj[0], qj[1]) - ci).norm_sqr() < reach * reach:
                            if n < self.layout.neighbours_per_grain:
                                self.nbr[s, i, n] = j
                                self.nbr_gap[s, i, n] = self.pair_gap(s, i, j, ci)
                                n += 1
                            else:
                                self.set_fail(s, FAIL_NEIGHBOURS, i, j, 0.0)
        self.nbr_count[s, i] = n

    @ti.func
    def build_neighbours(self, s):
        """Scene s's cell grid and neighbour lists, serially (the scene schedule)."""
        for cx, cy in ti.ndrange(self.layout.cells_x, self.layout.cells_y):
            self.cell_count[s, cx, cy] = 0
        for i in range(self.layout.n_grains):
            self.bin_grain(s, i)
        self.rebuild[s] = 0
        for i in range(self.layout.n_grains):
            self.list_neighbours(s, i)
        self.rebuilds[s] += 1
