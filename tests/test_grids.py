"""The OpenCL grid builds against the numpy references, on seeded random scenes and hard inputs.

Checks the invariants of docs/ARCHITECTURE.md, section 2: D equals the numpy overlap reference bit for bit; the per-cell
triangle sets of the three layouts equal the reference; every point sampled on a triangle lies in
a cell listing it; no two non-empty cells share an H slot; H[NH] == NL == total references.
"""

import numpy as np
import pytest
import trimesh

from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.cell_lists import build_reference_lists
from harness.grids.compressed import build_compressed, fill_offsets, row_masks
from harness.grids.resolution import grid_geometry
from harness.options import LAYOUTS
from harness.scenes.mesh import Mesh
from tests.conftest import assert_sampled_points_listed, random_soup


def _sphere(seed: int) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=2 + seed % 2)
    v = s.vertices * (1 + 0.5 * seed)
    return Mesh.checked(f"sphere{seed}", v, s.faces)


def _needles(seed: int) -> Mesh:
    rng = np.random.default_rng(seed)
    a = rng.random((150, 3))
    b = a + rng.normal(size=(150, 3)) * 0.6  # long
    c = a + (b - a) * 0.5 + rng.normal(size=(150, 3)) * 1e-4  # thin
    return Mesh.checked(f"needles{seed}", np.stack([a, b, c], 1).reshape(-1, 3), np.arange(450).reshape(-1, 3))


def _on_cell_planes(seed: int) -> Mesh:
    """Axis-aligned triangles whose plane is exactly a float32 cell plane of their grid."""
    rng = np.random.default_rng(seed)
    corners = np.array([[0, 0, 0], [4, 4, 4]], np.float32)  # fixes the box
    n = 120
    geom = None
    tris = []
    for _ in range(n):
        axis = rng.integers(3)
        t = rng.random((3, 3)).astype(np.float32) * 4
        tris.append((axis, t))
    v = np.concatenate([corners, np.concatenate([t for _, t in tris])])
    geom = grid_geometry(v, n + 1)
    planes = geom.lo + np.arange(1, 4)[:, None] * geom.cell_size  # float32 cell planes
    out = [np.array([[0, 0, 0], [4, 4, 4], [0, 4, 0]], np.float32)]
    for axis, t in tris:
        t = t.copy()
        t[:, axis] = planes[rng.integers(3), axis]
        out.append(t)
    verts = np.concatenate(out)
    return Mesh.checked(f"planes{seed}", verts, np.arange(len(verts)).reshape(-1, 3))


SCENES = (
    [random_soup(s) for s in range(8)]
    + [random_soup(100 + s, n=400, size=0.02) for s in range(3)]
    + [_sphere(s) for s in range(4)]
    + [_needles(s) for s in range(3)]
    + [_on_cell_planes(s) for s in range(3)]
)


@pytest.fixture(scope="module")
def builds(device):
    out = {}
    for mesh in SCENES:
        geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        for overlap in ("exact", "bbox"):
            grids = {layout: build_grid(device, mesh, layout, overlap=overlap).grid for layout in LAYOUTS}
            out[mesh.name, overlap] = (mesh, geom, grids)
    return out


def test_at_least_twenty_scenes():
    assert len(SCENES) >= 20


@pytest.mark.parametrize("overlap", ["exact", "bbox"])
def test_domain_bits_and_offsets_equal_numpy_reference(builds, overlap):
    for mesh in SCENES:
        _, geom, grids = builds[mesh.name, overlap]
        expect = build_compressed(geom, mesh.triangle_vertices(), overlap)
        got = grids["compressed"]
        assert np.array_equal(got.D, expect.D), mesh.name
        assert np.array_equal(got.O, expect.O) and got.nh == expect.nh, mesh.name
        assert got.non_empty == expect.non_empty


@pytest.mark.parametrize("overlap", ["exact", "bbox"])
def test_cell_lists_equal_across_layouts_and_reference(builds, overlap):
    for mesh in SCENES:
        _, geom, grids = builds[mesh.name, overlap]
        expect = build_reference_lists(geom, mesh.triangle_vertices(), overlap)
        for layout, grid in grids.items():
            assert grid.cell_lists().equals(expect), (mesh.name, layout)


def test_exact_is_subset_of_bbox(builds):
    for mesh in SCENES:
        e = builds[mesh.name, "exact"][2]["compressed"].occupied_cells()
        b = builds[mesh.name, "bbox"][2]["compressed"].occupied_cells()
        assert np.isin(e, b).all()


@pytest.mark.parametrize("overlap", ["exact", "bbox"])
def test_sampled_points_lie_in_cells_listing_their_triangle(builds, overlap):
    for mesh in SCENES:
        _, geom, grids = builds[mesh.name, overlap]
        for layout, grid in grids.items():
            assert_sampled_points_listed(mesh, geom, grid.cell_lists(), f"{mesh.name} {layout}")


def test_compressed_invariants(builds):
    for (name, _overlap), (_mesh, geom, grids) in builds.items():
        g = grids["compressed"]
        cells = g.occupied_cells()
        slots = g.slots(cells)
        assert len(np.unique(slots)) == len(slots), name  # no two cells share a slot
        assert slots.max() + 1 == g.nh and g.nh <= g.capacity
        assert g.H[g.nh] == g.nl == g.cell_lists().tris.size
        assert np.all(np.diff(g.H.astype(np.int64)) >= 0)
        assert np.all(g.O[np.flatnonzero(row_masks(g.D, geom.res).sum(1) == 0)] == 0)


def test_first_fit_decreasing_is_valid_and_same_lists(device):
    mesh = random_soup(3)
    g_inc = build_grid(device, mesh, "compressed").grid
    g_dec = build_grid(device, mesh, "compressed", row_order="decreasing").grid
    geom = g_dec.geometry
    O, nh = fill_offsets(g_dec.D, geom.res, "decreasing")
    assert np.array_equal(g_dec.O, O) and g_dec.nh == nh
    assert g_dec.cell_lists().equals(g_inc.cell_lists())


def test_capacity_grows_when_first_fit_needs_more(device, monkeypatch):
    """Start FILLOFFSETS with one slot: it must grow and reach the same packing."""
    import harness.grids.compressed as b

    mesh = random_soup(5)
    normal = build_grid(device, mesh).grid
    monkeypatch.setattr(b, "_initial_capacity", lambda non_empty: 1)
    grown = build_grid(device, mesh)
    assert grown.launches["fill_offsets"] > 1
    assert np.array_equal(grown.grid.O, normal.O) and grown.grid.nh == normal.nh


def test_single_triangle_and_flat_scene(device):
    one = Mesh.checked("one", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    g = build_grid(device, one).grid
    assert g.geometry.res[2] == 1 and g.nl >= 1 and g.cell_lists().tris.tolist() == [0] * g.nl
    flat = random_soup(1)
    v = flat.vertices.copy()
    v[:, 1] = 0.25
    flat = Mesh.checked("flat", v, flat.faces)
    geom = grid_geometry(flat.vertices, flat.n_triangles)
    assert geom.res[1] == 1 and geom.res[0] > 1 and geom.res[2] > 1
    got = build_grid(device, flat).grid
    assert got.cell_lists().equals(build_reference_lists(geom, flat.triangle_vertices(), "exact"))


def test_zero_area_triangles_are_listed(device):
    pts = np.array([[0, 0, 0], [1, 1, 1], [0.3, 0.3, 0.3], [2, 0, 1]], np.float32)
    mesh = Mesh.checked("degenerate", pts, [[0, 1, 2], [2, 2, 2], [0, 3, 1]])  # a line and a point
    for layout in LAYOUTS:
        lists = build_grid(device, mesh, layout).grid.cell_lists()
        geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        assert 1 in lists.of_cell(int(geom.cell_index(geom.cell_coords(pts[2:3]))[0]))
        assert set(np.unique(lists.tris)) == {0, 1, 2}


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        ([[0, 0, 0], [1, np.nan, 0], [0, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
        ([[0, 0, 0], [1, np.inf, 0], [0, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "out of range"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, -1, 2]], "out of range"),
        ([[0, 0, 0]], np.zeros((0, 3), int), "no triangles"),
        ([[0, 0, 0], [1, 0, 0]], [[0, 1]], "shape"),
    ],
)
def test_bad_meshes_get_clear_errors(vertices, faces, message):
    with pytest.raises(GridbenchError, match=message):
        Mesh.checked("bad", vertices, faces)


def test_cell_count_overflow_is_rejected(device):
    mesh = random_soup(2, n=100)
    with pytest.raises(GridbenchError, match="uint32 cell index limit"):
        build_grid(device, mesh, rho=1e8)


def test_unknown_options_are_rejected(device):
    mesh = random_soup(2, n=10)
    with pytest.raises(GridbenchError, match="unknown overlap"):
        build_grid(device, mesh, overlap="sat")
    with pytest.raises(GridbenchError, match="unknown layout"):
        build_grid(device, mesh, layout="hashed")


def test_opencl_fill_offsets_equals_cpp_reference(builds):
    from harness.grids.cpu_reference import cpu_fill_offsets

    for (name, overlap), (_mesh, geom, grids) in builds.items():
        g = grids["compressed"]
        cpu = cpu_fill_offsets(g.D, geom.res)
        assert np.array_equal(cpu.O, g.O) and cpu.nh == g.nh, (name, overlap)


def test_memory_accounting_matches_allocations(builds):
    from harness.grids.memory import grid_bytes, layout_bytes

    for (_name, _overlap), (_mesh, geom, grids) in builds.items():
        for layout, grid in grids.items():
            assert grid_bytes(grid) == layout_bytes(layout, geom, grid.nl, getattr(grid, "nh", None))
        g = grids["compressed"]
        assert grid_bytes(g)["bits"] == 4 * ((geom.cells + 31) // 32)
        assert grid_bytes(grids["uncompressed"])["cells"] == 8 * geom.cells


def test_export_roundtrip(tmp_path, device):
    from harness.grids.layouts import export_npz

    g = build_grid(device, random_soup(4)).grid
    export_npz(g, tmp_path / "grid.npz")
    z = np.load(tmp_path / "grid.npz")
    assert z["D"].dtype == np.uint32 and z["L"].dtype == np.uint32
    assert tuple(z["res"]) == g.geometry.res and np.array_equal(z["H"], g.H)
    assert not list(tmp_path.glob("*.partial*"))


def test_repeated_builds_are_checked_for_determinism(device):
    from harness.grids.timing import timed_build

    tb = timed_build(device, random_soup(6), "compressed", repeats=2)
    stats = tb.stage_stats()
    assert set(stats) >= {
        "compute_domain_bits",
        "count_nonempty_cells",
        "fill_offsets",
        "compute_offsets",
        "compute_prefix_sum",
        "insert_indices",
        "total",
    }
    assert all(s["min"] <= s["median"] <= s["max"] for s in stats.values())


def test_numpy_first_fit_grows_its_occupancy_while_searching():
    """A grid whose first fit needs NH beyond the initial 2 * nonEmpty + Mx slots."""
    from harness.grids.cpu_reference import cpu_fill_offsets

    res = (194, 12, 1)
    bits = np.random.default_rng(0).random(194 * 12) < 0.3
    D = np.packbits(np.concatenate([bits, np.zeros(-len(bits) % 32, bool)]), bitorder="little").view(np.uint32)
    O, nh = fill_offsets(D, res)
    cpu = cpu_fill_offsets(D, res)
    assert nh == cpu.nh > 2 * int(bits.sum()) + res[0] + 1 and np.array_equal(O, cpu.O)


@pytest.mark.parametrize("pool_words", [None, 5])
def test_large_triangles_keep_their_cells_through_the_overlap_cache(device, monkeypatch, pool_words):
    """Triangles over 31 candidate cells keep their exact-test bits in the pool (kernels/common.h);
    with a 5-word pool most do not fit and are tested again. Either way: the reference's cells."""
    import harness.grids.stages as b

    rng = np.random.default_rng(7)
    big = rng.uniform(-1, 1, (60, 3, 3))  # large triangles across the box, among small ones
    small = rng.uniform(-1, 1, (3000, 1, 3)) + rng.normal(scale=0.02, size=(3000, 3, 3))
    tris = np.concatenate([big, small]).astype(np.float32)
    mesh = Mesh.checked("big", tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3))
    geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    lo = np.floor((tris.min(1) - geom.lo) * geom.inv_cell_size).clip(0, np.array(geom.res) - 1)
    hi = np.floor((tris.max(1) - geom.lo) * geom.inv_cell_size).clip(0, np.array(geom.res) - 1)
    assert (np.prod(hi - lo + 1, axis=1) > 64).sum() >= 50  # the pool path is taken
    if pool_words:
        monkeypatch.setattr(b, "MASK_POOL_MIN", pool_words)
        monkeypatch.setattr(b, "MASK_POOL_MAX", pool_words)
    expect = build_reference_lists(geom, mesh.triangle_vertices(), "exact")
    for layout in ("compressed", "rank", "compact"):
        assert build_grid(device, mesh, layout).grid.cell_lists().equals(expect), layout


def test_every_layout_answers_through_its_layout_object(device):
    """The registry's `Layout` of each layout: its numpy reference equals its OpenCL build, its
    memory from counts equals the allocated arrays, its list ranges cover L, and its export and
    tracer arrays are the stored ones."""
    from harness.grids.layouts import layout_of
    from harness.options import ALL_LAYOUTS

    mesh = random_soup(7)
    for name in ALL_LAYOUTS:
        kind = layout_of(name)
        geom = kind.geometry(mesh.vertices, mesh.n_triangles, 5.0)
        grid = build_grid(device, mesh, name).grid
        assert layout_of(grid) is kind and grid.layout == name and grid.geometry.res == geom.res
        assert (
            kind.reference(geom, mesh.triangle_vertices(), "exact", "increasing").cell_lists().equals(grid.cell_lists())
        )
        assert kind.memory_from_counts(geom, grid.nl, **kind.memory_counts(grid)) == kind.memory(grid), name
        begin, end = kind.list_ranges(grid)
        assert int((end.astype(np.int64) - begin).sum()) == grid.nl, name
        exported = kind.export_arrays(grid)
        assert exported["L"] is grid.L and all(a.dtype == np.uint32 for a in kind.device_arrays(grid)), name
        assert kind.trace_defines(grid)[f"LAYOUT_{name.upper()}"]
