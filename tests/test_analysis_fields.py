"""Maps of a bed (analysis.fields) against hand-made beds: the map grid's exact covered
fractions and per-cell counts, the openings map and the residual displacement."""

import numpy as np
import pytest

from analysis.fields import MapGrid, default_cell, openings_map, points_in_convex, residual_displacement


def square(x0, y0, side):
    return np.array([[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]])


def test_points_in_a_convex_polygon():
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    pts = np.array([[0.2, 0.2], [0.6, 0.6], [-0.1, 0.5], [0.5, 0.49]])
    np.testing.assert_array_equal(points_in_convex(tri, pts), [True, False, False, True])


def test_solid_fraction_of_squares_covering_known_fractions():
    """Cells of 1 cm; a square covering cell (0, 0) whole and half of cell (1, 0)."""
    grid = MapGrid(width=0.03, height=0.02, cell=0.01, samples_per_cell=10)
    assert (grid.nx, grid.ny) == (3, 2)
    grid.add([square(0.0, 0.0, 0.01), np.array([[0.01, 0.0], [0.02, 0.0], [0.02, 0.005],
                                                 [0.01, 0.005]])],
             centroids=np.array([[0.005, 0.005], [0.015, 0.0025]]), counts=np.array([3, 1]))
    grid.add([square(0.0, 0.0, 0.01)], centroids=np.array([[0.005, 0.005]]),
             counts=np.array([5]))
    phi = grid.solid_fraction()
    assert phi[0, 0] == pytest.approx(1.0)
    assert phi[0, 1] == pytest.approx(0.25)  # half covered in one frame of two
    assert phi[1].sum() == 0.0 and phi[0, 2] == 0.0
    z = grid.coordination()
    assert z[0, 0] == pytest.approx(4.0) and z[0, 1] == pytest.approx(1.0)
    assert np.isnan(z[1]).all()
    np.testing.assert_allclose(grid.extent, [0.0, 0.03, 0.0, 0.02])


def test_without_counts_the_coordination_is_unknown():
    grid = MapGrid(0.02, 0.01, 0.01, 4)
    grid.add([square(0.0, 0.0, 0.01)], centroids=np.array([[0.005, 0.005]]))
    assert np.isnan(grid.coordination()).all()
    assert grid.solid_fraction()[0, 0] == pytest.approx(1.0)


def test_default_cell_is_one_and_a_half_equivalent_diameters():
    assert default_cell(np.array([np.pi * 0.005 ** 2])) == pytest.approx(0.015)


class _Openings:
    """A recording's reader interface, as far as :func:`analysis.fields.openings_map` and
    :func:`analysis.fields.residual_displacement` read it."""

    def __init__(self, t, p, frequency=None):
        self._t, self._p = np.asarray(t, dtype=float), np.asarray(p, dtype=float)
        self.scene = {"load.frequency": frequency} if frequency else {}

    def openings(self):
        return self._t, self._p, np.zeros(len(self._t))

    def geometry(self):
        return {"container_width": 0.03}

    def grain_shapes(self):
        return np.array([square(-0.005, -0.005, 0.01)]), np.array([4])

    def grain_frames(self):
        t = np.array([-0.1, 0.0, 0.5])
        pos = np.array([[[0.01, 0.02]], [[0.01, 0.018]], [[0.012, 0.015]]])
        return t, pos, np.zeros((3, 1))


def test_openings_map_counts_the_loading_openings_per_cell_and_cycle():
    # cells of 1 cm (three across 3 cm); the opening before the load start is left out
    t = [-0.5, 0.0, 0.2, 0.4, 0.5]
    p = [[0.025, 0.001], [0.005, 0.005], [0.025, 0.001], [0.026, 0.015], [0.021, 0.002]]
    field, count = openings_map(_Openings(t, p, frequency=10.0), cell=0.01)
    assert count == 4 and field.unit == "openings per cell per cycle"
    np.testing.assert_allclose(field.extent, [0.0, 0.03, 0.0, 0.02])
    np.testing.assert_allclose(field.values * 5.0, [[1, 0, 2], [0, 0, 1]])  # 5 cycles
    field, count = openings_map(_Openings(t, p), cell=0.01)  # no frequency: counts
    assert field.unit == "openings per cell" and field.values.sum() == 4
    # default cell: 1.5 equivalent diameters of the 1 cm square grain, whole cells across
    field, _ = openings_map(_Openings(t, p))
    assert field.extent[1] / field.values.shape[1] == pytest.approx(0.03 / round(0.03 / default_cell([1e-4])))
    assert openings_map(_Openings([-0.5], [[0.01, 0.01]]), cell=0.01) == (None, 0)


def test_residual_displacement_from_the_load_start_to_the_last_frame():
    outlines, dy, (t0, t1) = residual_displacement(_Openings([], np.zeros((0, 2))))
    assert (t0, t1) == (0.0, 0.5)
    np.testing.assert_allclose(dy, [0.015 - 0.018])
    np.testing.assert_allclose(outlines[0], square(0.007, 0.01, 0.01))
