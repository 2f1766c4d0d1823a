"""Large triangles through the overlap iterator's plane intervals (kernels/common.h): a range of 32
cells or more is walked only over the slabs, rows and x intervals its plane can reach. Every
layout's device build must still equal its numpy reference bit for bit, whatever the triangle's
orientation (spanning the box, on axis planes and cell planes, a normal almost along x or almost
perpendicular to it, slivers), at float32 offsets and scales, with the overlap cache's pool in use
or full; and stacked copies of one triangle must each keep exactly that triangle's cells."""

import numpy as np
import pytest

from harness.grids.build import build_grid
from harness.grids.layouts import layout_of
from harness.grids.overlap import triangle_cell_pairs, triangle_cell_ranges
from harness.grids.resolution import grid_geometry
from harness.options import ALL_LAYOUTS
from harness.scenes.mesh import Mesh

SPANNING = np.array([[0, 0, 0], [1, 0, 0.3], [0.2, 1, 1]])  # the triangle: across the box
ONE_LEVEL = [name for name in ALL_LAYOUTS if name != "two_level"]


def _mesh(name: str, tris) -> Mesh:
    tris = np.asarray(tris, np.float32)
    return Mesh.checked(name, tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3))


def _small(rng, n: int = 400) -> np.ndarray:
    """Small triangles in the unit cube, so that the grid has cells enough to make the others large."""
    return rng.random((n, 1, 3)) + rng.normal(scale=0.02, size=(n, 3, 3))


def _wide(rng) -> np.ndarray:
    """Three points in the unit square, wide apart: a triangle across most of it."""
    return rng.random((3, 2)) * 0.3 + np.array([[0, 0], [0.7, 0.1], [0.2, 0.7]])


def _axis_planes(rng, small: np.ndarray) -> np.ndarray:
    """Large triangles in planes x, y or z = const, half of them on a float32 cell plane of the grid
    (the scene's box is fixed by a triangle across it, so the grid is known before they are placed)."""
    box = np.array([[[-0.05] * 3, [1.05] * 3, [-0.05, 1.05, -0.05]]])
    planes = np.array([np.insert(_wide(rng), i % 3, rng.random(), axis=1) for i in range(30)])
    tris = np.concatenate([box, planes, small]).astype(np.float32)
    geom = grid_geometry(tris.reshape(-1, 3), len(tris))
    for i in range(1, 30, 2):
        axis = i % 3
        k = rng.integers(1, geom.res[axis])
        tris[1 + i, :, axis] = geom.lo[axis] + np.float32(k) * geom.cell_size[axis]
    return tris


def _near_x(rng) -> np.ndarray:
    """Normals along x (planes x = const), almost along it, perpendicular to it (n.x = 0: the yz
    projection is a segment, rows are wholly in or out) and almost perpendicular, tilts to 1e-2."""
    out = []
    for tilt in (0.0, 1e-7, 1e-5, 1e-3, 1e-2):
        for _ in range(4):
            yz = _wide(rng)
            out.append(np.stack([rng.random() + tilt * yz.sum(1), yz[:, 0], yz[:, 1]], 1))
            xs = _wide(rng)
            out.append(np.stack([xs[:, 0], xs[:, 1], 0.2 + 0.6 * xs[:, 1] + tilt * rng.random(3)], 1))
    return np.array(out)


def _spanning(rng) -> np.ndarray:
    """Random triangles with vertices anywhere in the box, slivers among them, and stacked copies."""
    big = rng.random((30, 3, 3))
    a, b = rng.random((10, 3)), rng.random((10, 3))
    slivers = np.stack([a, b, a + (b - a) * 0.4 + rng.normal(scale=1e-4, size=(10, 3))], 1)
    stacked = np.repeat(SPANNING[None], 8, 0)
    return np.concatenate([big, slivers, stacked])


def _scenes() -> list[Mesh]:
    rng = np.random.default_rng(26)
    out = []
    for name, make in (("spanning", _spanning), ("near_x", _near_x)):
        tris = np.concatenate([make(rng), _small(rng)])
        out.append(_mesh(name, tris))
        if name == "spanning":  # float32 far from the origin (cells of 64 ulps) and at a tiny scale
            out.append(_mesh("spanning_offset_1e6", tris * 1e3 + 1e6))
            out.append(_mesh("spanning_scaled_1e-6", tris * 1e-6))
    out.append(_mesh("axis_planes", _axis_planes(rng, _small(rng))))
    return out


SCENES = _scenes()


def test_the_scenes_take_the_plane_intervals():
    """Most large triangles' candidate ranges are far over the 32 cells where the intervals start."""
    for mesh in SCENES:
        geom = layout_of("compressed").geometry(mesh.vertices, mesh.n_triangles, 5.0)
        lo, hi = triangle_cell_ranges(geom, mesh.triangle_vertices())
        assert (np.prod(hi - lo + 1, axis=1) >= 64).sum() >= 20, mesh.name


@pytest.mark.parametrize("pool_words", [None, 5])
@pytest.mark.parametrize("mesh", SCENES, ids=lambda m: m.name)
def test_every_layout_equals_its_numpy_reference(device, monkeypatch, mesh, pool_words):
    """Bit for bit: the defining arrays (D, O, H; the cell ranges; the rank and two-level arrays)
    and the cell lists; with a 5-word pool every large triangle is tested again in every stage."""
    import harness.grids.stages as stages

    if pool_words:
        monkeypatch.setattr(stages, "MASK_POOL_MIN", pool_words)
        monkeypatch.setattr(stages, "MASK_POOL_MAX", pool_words)
    tris = mesh.triangle_vertices()
    for name in ALL_LAYOUTS:
        kind = layout_of(name)
        grid = build_grid(device, mesh, name).grid
        ref = kind.reference(grid.geometry, tris, "exact", "increasing")
        for got, expect in zip(kind.defining_arrays(grid), kind.defining_arrays(ref), strict=True):
            assert np.array_equal(got, expect), (mesh.name, name)
        assert grid.cell_lists().equals(ref.cell_lists()), (mesh.name, name)


def test_stacked_copies_keep_the_single_triangles_cells(device):
    """Copies of one triangle across the box: each copy lists exactly the cells the triangle alone
    overlaps (the numpy test on the same grid), so the references are copies x that count; the
    bbox test keeps the whole bounding box."""
    copies = 60
    mesh = _mesh("stacked", np.repeat(SPANNING[None], copies, 0))
    for name in ONE_LEVEL:
        geom = layout_of(name).geometry(mesh.vertices, mesh.n_triangles, 200.0)
        _, cells = triangle_cell_pairs(geom, mesh.triangle_vertices()[:1])
        assert 0 < len(cells) < geom.cells // 4  # the intervals have cells to skip
        grid = build_grid(device, mesh, name, rho=200.0).grid
        lists = grid.cell_lists()
        assert grid.nl == copies * len(cells), name
        assert np.array_equal(lists.cells, cells), name
        assert np.array_equal(np.diff(lists.starts), np.full(len(cells), copies)), name
        lo, hi = triangle_cell_ranges(geom, mesh.triangle_vertices()[:1])
        bbox = build_grid(device, mesh, name, rho=200.0, overlap="bbox").grid
        assert bbox.nl == copies * int(np.prod(hi - lo + 1)), name
