"""The map grid against hand-made beds: exact covered fractions and per-cell counts."""

import numpy as np
import pytest

from analysis.fields import MapGrid, default_cell, points_in_convex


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
