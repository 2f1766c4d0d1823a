"""The two-level grid's numpy build and its reference walk (harness.grids.two_level,
harness.trace.reference_walk).

On tests/test_grids.py's seeded scenes: the rank counts and descriptors follow from the bits and
the top lists; every sub-grid's resolution is the heuristic's for its top cell's count; a leaf
lists only triangles of its top cell, and with one-cell sub-grids exactly them; every point
sampled on a triangle lies in a leaf listing it; exact leaves are a subset of bbox leaves; memory
from counts equals the arrays. The walk over the two-level grid finds the same closest hits as the
one-level walk and Embree, on the scenes and the hard cases, and its counters count what it did.
"""

import itertools
from pathlib import Path

import numpy as np
import pytest

from harness.config import load_config
from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.cell_lists import build_reference_lists
from harness.grids.layouts import layout_of
from harness.grids.rank import block_prefix_counts
from harness.grids.resolution import grid_geometry
from harness.grids.stages import BuildState, DeviceMesh
from harness.grids.timing import timed_build
from harness.grids.two_level import (
    DEFAULT_RHO_LEAF,
    DEFAULT_RHO_TOP,
    LEAF_STAGES,
    MAX_SUB_RES,
    build_two_level,
    build_two_level_on_device,
    density_factors,
    pack_res,
    sub_resolutions,
    two_level_memory,
    two_level_memory_from_counts,
    unpack_res,
)
from harness.options import BUILT_LAYOUTS, OPT_IN_LAYOUTS, VARIANT_LAYOUTS, TraceOptions
from harness.scenes import HARD_CASES, load_scene
from harness.trace.oracle import EmbreeOracle
from harness.trace.rays import Rays
from harness.trace.reference_walk import segment_cells, walk_one_level, walk_two_level
from harness.trace.tracer import GridTracer
from tests.conftest import random_soup
from tests.test_grids import SCENES
from tests.test_trace import random_rays
from tests.test_trace import random_soup as independent_triangles

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
RANK_STAGES = (
    "compute_domain_bits",
    "count_block_bits",
    "scan_block_bits",
    "compute_offsets",
    "compute_prefix_sum",
    "insert_indices",
)
DENSITIES = ((0.5, 4.0), (0.125, 2.0))  # (rho_top, rho_leaf)
# hard cases made of near-zero-area triangles: the walks' float64 test finds hits on them that
# Embree's float32 test misses (5 % of the rays aimed at them), so only the walks are compared
DEGENERATE = ("needles_slivers", "zero_area")
# make test keeps the hard cases whose shape is this layout's own risk (flat top cells, grazing
# shared edges, coordinates far from the origin); the float64 Python walk and the device build on
# the others run under make test-all (each is seconds of pure Python or a cold compile).
KEY_CASES = ("flat_plane", "watertight_sphere", "offset_1e6")


def key_cases(names=HARD_CASES):
    return [n if n in KEY_CASES else pytest.param(n, marks=pytest.mark.slow) for n in names]


@pytest.fixture(scope="module")
def grids():
    out = {}
    for mesh in SCENES:
        for overlap in ("exact", "bbox"):
            for rho_top, rho_leaf in DENSITIES:
                out[mesh.name, overlap, rho_top] = build_two_level(
                    mesh.vertices, mesh.triangle_vertices(), overlap, rho_top, rho_leaf
                )
    return out


def _sample_points(tris: np.ndarray, seed: int = 7) -> np.ndarray:
    """(T, 10, 3): the vertices, an edge midpoint and six interior points of every triangle."""
    w = np.random.default_rng(seed).random((len(tris), 6, 3))
    w = np.concatenate(
        [np.eye(3)[None].repeat(len(tris), 0), [[[0.5, 0.5, 0]]] * len(tris), w / w.sum(2, keepdims=True)], axis=1
    ).astype(np.float32)
    return np.einsum("tkj,tjd->tkd", w, tris).astype(np.float32)


def assert_heuristic_resolutions(top, counts, rho_leaf, res) -> None:
    """Each axis: m = floor(S_i (rho n / V)^(1/3)) over the top cell's box, up to float32 rounding, at
    least 1; the scenes here have no flat axis."""
    size = top.cell_size.astype(np.float64)
    exact = size[None, :] * (rho_leaf * np.asarray(counts, np.float64)[:, None] / np.prod(size)) ** (1 / 3)
    assert np.all((res <= np.maximum(1, exact * (1 + 1e-5))) & ((res + 1) > exact * (1 - 1e-5)))


def test_rank_counts_and_descriptors_follow_from_the_lists(grids):
    for (name, overlap, _rho_top), g in grids.items():
        mesh = next(m for m in SCENES if m.name == name)
        top = build_reference_lists(g.geometry, mesh.triangle_vertices(), overlap)
        assert np.array_equal(g.top_cells(), top.cells), name
        assert np.array_equal(g.TR, block_prefix_counts(g.TD, g.block_words)), name
        assert np.array_equal(g.LR, block_prefix_counts(g.LD, g.block_words)), name
        res = unpack_res(g.TS[1::2])
        assert_heuristic_resolutions(g.geometry, np.diff(top.starts), g.rho_leaf, res)
        sizes = res.prod(axis=1)
        assert np.array_equal(g.TS[0::2], np.concatenate([[0], np.cumsum(sizes)[:-1]])), name
        assert g.LC[0] == 0 and g.LC[-1] == g.nl and np.all(np.diff(g.LC.astype(np.int64)) > 0), name
        assert g.LR[-1] == g.leaf_non_empty


def test_leaves_hold_only_their_top_cells_triangles(grids):
    for (name, overlap, _), g in grids.items():
        mesh = next(m for m in SCENES if m.name == name)
        top = build_reference_lists(g.geometry, mesh.triangle_vertices(), overlap)
        leaves = g.leaf_lists()
        subs = g.sub_grids()
        bases = np.array([base for _, base, _ in subs])
        owner = np.array([cell for cell, _, _ in subs])[np.searchsorted(bases, leaves.cells, side="right") - 1]
        leaf_pairs = np.repeat(owner, np.diff(leaves.starts)) * mesh.n_triangles + leaves.tris
        top_pairs = np.repeat(top.cells, np.diff(top.starts)) * mesh.n_triangles + top.tris
        assert np.isin(leaf_pairs, top_pairs).all(), (name, overlap)


def test_one_cell_sub_grids_hold_exactly_the_top_lists():
    for mesh in SCENES[:6]:
        g = build_two_level(mesh.vertices, mesh.triangle_vertices(), "exact", 0.5, 1e-9)
        assert np.all(unpack_res(g.TS[1::2]) == 1)
        top = build_reference_lists(g.geometry, mesh.triangle_vertices(), "exact")
        leaves = g.leaf_lists()
        assert np.array_equal(leaves.starts, top.starts) and np.array_equal(leaves.tris, top.tris), mesh.name


def test_sampled_points_lie_in_leaves_listing_their_triangle(grids):
    for (name, overlap, _), g in grids.items():
        mesh = next(m for m in SCENES if m.name == name)
        tris = mesh.triangle_vertices()
        pts = _sample_points(tris)
        leaf = g.leaf_index(pts.reshape(-1, 3)).reshape(len(tris), -1)
        assert (leaf >= 0).all(), name
        lists = g.leaf_lists()
        for t in range(len(tris)):
            for c in np.unique(leaf[t]):
                assert t in lists.of_cell(int(c)), (name, overlap, t, int(c))


def test_exact_leaves_are_a_subset_of_bbox_leaves(grids):
    compared = 0
    for mesh in SCENES:
        for rho_top, _ in DENSITIES:
            exact, bbox = grids[mesh.name, "exact", rho_top], grids[mesh.name, "bbox", rho_top]
            if not np.array_equal(exact.TS, bbox.TS):  # other top lists: other sub-grids, nothing to compare
                continue
            e, b = exact.leaf_lists(), bbox.leaf_lists()
            for i, c in enumerate(e.cells):
                assert np.isin(e.tris[e.starts[i] : e.starts[i + 1]], b.of_cell(int(c))).all(), mesh.name
            compared += 1
    assert compared >= len(SCENES) // 2


def test_memory_from_counts_equals_the_arrays(grids):
    for g in grids.values():
        got = two_level_memory(g)
        assert got == two_level_memory_from_counts(
            g.geometry, g.top_non_empty, g.leaf_cells, g.leaf_non_empty, g.nl, g.block_words
        )
        assert sum(got.values()) == sum(a.nbytes for a in (g.TD, g.TR, g.TS, g.LD, g.LR, g.LC, g.L))


def test_packed_resolutions_round_trip_and_sub_grids_are_capped():
    res = np.array([[1, 1, 1], [MAX_SUB_RES, 7, 1], [3, MAX_SUB_RES, MAX_SUB_RES]])
    assert np.array_equal(unpack_res(pack_res(res)), res)
    geom = grid_geometry(np.array([[0, 0, 0], [1, 1, 1]], np.float32), 1, 1.0)
    a, k = density_factors(geom, 4.0)
    assert k == 3 and np.array_equal(sub_resolutions([10**12, 1], a, k), [[MAX_SUB_RES] * 3, [1, 1, 1]])
    with pytest.raises(GridbenchError, match="rho_leaf"):
        density_factors(geom, 0.0)


def test_a_flat_scenes_sub_grids_are_flat():
    """A plane's top cells are only padding thick: one leaf cell across, the density over the plane."""
    plane = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    top = grid_geometry(plane, 100, 1.0)
    a, k = density_factors(top, 4.0)
    assert k == 2 and a[2] == 0
    res = sub_resolutions([100], a, k)[0]
    side = top.cell_size[0] * np.sqrt(4.0 * 100 / (top.cell_size[0] * top.cell_size[1]))
    assert res[2] == 1 and res[0] == int(np.floor(side)), res


def test_segment_cells_cover_the_segment_in_order():
    geom = grid_geometry(np.array([[0, 0, 0], [1, 1, 1]], np.float32), 1000, 1.0)
    o, d = np.array([-0.5, 0.13, 0.71]), np.array([1.0, 0.31, -0.42])
    cells = list(segment_cells(geom, o, d, 0.5, 1.4))
    assert cells[0][1] == 0.5 and cells[-1][2] == 1.4
    assert all(a[2] == b[1] for a, b in itertools.pairwise(cells))  # contiguous, never stepping back
    assert len({c for c, _, _ in cells}) == len(cells)
    mid = [(te + tx) / 2 for _, te, tx in cells]
    expect = geom.cell_index(geom.cell_coords(np.array([o + t * d for t in mid], np.float32)))
    assert [c for c, _, _ in cells] == expect.tolist()


def _rays_through(mesh, n: int, seed: int) -> Rays:
    """Rays from outside the box towards random points of random triangles, and a few random ones."""
    rng = np.random.default_rng(seed)
    tris = mesh.triangle_vertices().astype(np.float64)
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    centre, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) + 1e-3
    w = rng.random((n, 3))
    targets = np.einsum("nk,nkd->nd", w / w.sum(1, keepdims=True), tris[rng.integers(len(tris), size=n)])
    targets[: n // 8] = lo + rng.random((n // 8, 3)) * (hi - lo)
    u = rng.normal(size=(n, 3))
    origins = centre + radius * u / np.linalg.norm(u, axis=1, keepdims=True)
    return Rays.checked(origins, targets - origins)


def _assert_same_hits_as_embree(walk, mesh, rays, what: str, hit_miss_share: float = 0.01) -> None:
    """Same hit or miss but for `hit_miss_share` of the rays (the walk tests in float64, Embree in
    float32: a ray aimed at a point near an edge can differ, about 1 in 200 here); where both hit
    other ids (coplanar ties, shared edges), the same t. The exact check is the one-level walk's."""
    embree = EmbreeOracle(mesh).trace(rays)
    assert np.mean((walk.prim >= 0) != (embree.prim >= 0)) <= hit_miss_share, what
    differ = (walk.prim != embree.prim) & (walk.prim >= 0) & (embree.prim >= 0)
    diagonal = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    assert np.allclose(walk.t[differ], embree.t[differ], rtol=1e-5, atol=1e-6 * diagonal), what


@pytest.mark.parametrize("rho_top, rho_leaf", [DENSITIES[0], pytest.param(*DENSITIES[1], marks=pytest.mark.slow)])
def test_two_level_walk_finds_the_one_level_walks_and_embrees_hits(rho_top, rho_leaf):
    for mesh in SCENES[::4]:
        tris = mesh.triangle_vertices()
        rays = _rays_through(mesh, 200, seed=len(mesh.name))
        one_geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        one = walk_one_level(rays, tris, one_geom, build_reference_lists(one_geom, tris, "exact"))
        two = walk_two_level(rays, tris, build_two_level(mesh.vertices, tris, "exact", rho_top, rho_leaf))
        assert np.array_equal(one.prim, two.prim), mesh.name
        assert np.allclose(one.t[one.prim >= 0], two.t[two.prim >= 0], rtol=1e-12), mesh.name
        _assert_same_hits_as_embree(two, mesh, rays, mesh.name)


@pytest.mark.parametrize("name", key_cases())
def test_two_level_walk_on_the_hard_cases(name):
    mesh = load_scene(name).mesh
    tris = mesh.triangle_vertices()
    rays = _rays_through(mesh, 100, seed=3)
    one_geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    one = walk_one_level(rays, tris, one_geom, build_reference_lists(one_geom, tris, "exact"))
    two = walk_two_level(rays, tris, build_two_level(mesh.vertices, tris, "exact"))
    assert np.array_equal(one.prim, two.prim), name
    if name not in DEGENERATE:
        _assert_same_hits_as_embree(two, mesh, rays, name)


def test_counters_count_the_walk():
    mesh = SCENES[0]
    tris = mesh.triangle_vertices()
    rays = _rays_through(mesh, 100, seed=1)
    g = build_two_level(mesh.vertices, tris, "exact", 0.5, 4.0)
    r = walk_two_level(rays, tris, g)
    c = r.counters
    assert (c["distinct"] <= c["entries"]).all() and (c["top_cells"] >= 1).all()
    assert ((c["entries"] > 0) <= (c["leaf_cells"] > 0)).all()
    # one-cell sub-grids: a leaf per non-empty top cell visited, the lists of the one-level walk
    flat = build_two_level(mesh.vertices, tris, "exact", 0.5, 1e-9)
    f = walk_two_level(rays, tris, flat)
    one = walk_one_level(rays, tris, flat.geometry, build_reference_lists(flat.geometry, tris, "exact"))
    for k in ("top_cells", "entries", "distinct"):
        assert np.array_equal(f.counters[k], one.counters[k]), k
    assert np.array_equal(f.prim, one.prim)


@pytest.mark.slow  # the study itself, a side program
def test_the_density_study_prints_a_row_per_grid():
    from harness.trace.walk_study import study

    lines = list(study("watertight_sphere", 1.0, 8, [(0.5, 2.0), (0.125, 1.0)]))
    assert len(lines) == 2 + 1 + 2 and lines[2].startswith("one ") and lines[3].startswith("two 0.5/2")
    for row in lines[2:]:
        bytes_per_tri, *_, embree = (float(x) for x in row.split()[2:])
        assert bytes_per_tri > 4 and 0.9 <= embree <= 1.0, row


# The OpenCL build (harness.grids.two_level.build_two_level_on_device): the numpy build's arrays exactly.


def _device_build(device, mesh, overlap="exact", rho_top=DEFAULT_RHO_TOP, rho_leaf=DEFAULT_RHO_LEAF):
    state = BuildState(DeviceMesh(device, mesh), grid_geometry(mesh.vertices, mesh.n_triangles, rho_top), overlap)
    return build_two_level_on_device(state, rho_leaf), state


def _assert_device_equals_numpy(got, expect, what) -> None:
    for name in ("TD", "TR", "TS", "LD", "LR", "LC"):
        assert np.array_equal(getattr(got, name), getattr(expect, name)), (what, name)
    assert got.cell_lists().equals(expect.cell_lists()), what  # same triangles per leaf, any order


def test_device_build_equals_the_numpy_build(device, grids):
    for (name, overlap, rho_top), expect in grids.items():
        mesh = next(m for m in SCENES if m.name == name)
        rho_leaf = dict(DENSITIES)[rho_top]
        got, _ = _device_build(device, mesh, overlap, rho_top, rho_leaf)
        _assert_device_equals_numpy(got, expect, (name, overlap, rho_top))


@pytest.mark.parametrize("name", key_cases())
def test_device_build_on_the_hard_cases(device, name):
    mesh = load_scene(name).mesh
    got, _ = _device_build(device, mesh)
    _assert_device_equals_numpy(got, build_two_level(mesh.vertices, mesh.triangle_vertices()), name)


def test_device_build_of_flat_and_one_cell_sub_grids(device):
    flat = load_scene("flat_plane").mesh  # a flat axis: one cell on it in every sub-grid
    got, _ = _device_build(device, flat, rho_leaf=16.0)
    assert (unpack_res(got.TS[1::2]) == 1).all(axis=0).sum() == 1 and got.leaf_cells > got.top_non_empty
    _assert_device_equals_numpy(got, build_two_level(flat.vertices, flat.triangle_vertices(), rho_leaf=16.0), "flat")
    mesh = SCENES[0]
    got, _ = _device_build(device, mesh, rho_leaf=1e-9)
    assert np.all(unpack_res(got.TS[1::2]) == 1)
    _assert_device_equals_numpy(got, build_two_level(mesh.vertices, mesh.triangle_vertices(), "exact", 0.5, 1e-9), "1")


@pytest.mark.parametrize("pool_words", [1, 64])
def test_a_full_overlap_cache_changes_no_leaf(device, monkeypatch, pool_words):
    """Large triangles whose cache bits do not fit the pool are tested again, at both levels."""
    from harness.grids import stages as grid_build

    monkeypatch.setattr(grid_build, "MASK_POOL_MIN", pool_words)
    monkeypatch.setattr(grid_build, "MASK_POOL_MAX", pool_words)
    mesh = random_soup(3, n=60, size=0.6)
    got, _ = _device_build(device, mesh, rho_leaf=16.0)
    _assert_device_equals_numpy(got, build_two_level(mesh.vertices, mesh.triangle_vertices(), rho_leaf=16.0), "pool")


def test_too_many_leaf_cells_is_a_clear_error(device):
    with pytest.raises(GridbenchError, match="leaf cells exceed the uint32 leaf index; lower rho_leaf"):
        _device_build(device, SCENES[0], rho_leaf=1e9)


def test_build_grid_runs_the_named_stages_and_repeats_agree(device):
    mesh = SCENES[1]
    tb = timed_build(device, mesh, "two_level", 2)  # raises if the repeats differ
    assert list(tb.stage_runs[0]) == [*RANK_STAGES, *LEAF_STAGES]
    assert all(t > 0 for t in tb.stage_runs[0].values())
    g = tb.grid
    assert g.geometry.res == grid_geometry(mesh.vertices, mesh.n_triangles, DEFAULT_RHO_TOP).res
    kind = layout_of("two_level")
    assert kind.memory(g) == kind.memory_from_counts(g.geometry, g.nl, **kind.memory_counts(g)) == two_level_memory(g)
    begin, end = kind.list_ranges(g)
    assert int((end.astype(np.int64) - begin).sum()) == g.nl


def test_the_layout_is_a_variant_beside_the_paper_grids():
    """Opt-in: built and traced where render.layouts names it, as the variants and smoke configs
    do, beside the paper's layouts (whose tables keep the compressed grid); not by the reproduction,
    where it is not the fastest at its memory."""
    from harness.experiments.builds import built_layouts

    assert "two_level" in VARIANT_LAYOUTS and "two_level" in OPT_IN_LAYOUTS and "two_level" not in BUILT_LAYOUTS
    assert not layout_of("two_level").paper
    for name in ("variants", "smoke"):
        cfg = load_config(CONFIGS / f"{name}.toml")
        assert cfg.render.layouts[0] == "compressed" and "two_level" in cfg.render.layouts, name
        assert built_layouts(cfg) == (*BUILT_LAYOUTS, "two_level")
    for name in ("paper", "effects"):
        assert "two_level" not in built_layouts(load_config(CONFIGS / f"{name}.toml")), name


def test_build_command_prints_stages_memory_and_throughput(device, capsys):
    from harness.grids.commands import format_summary
    from harness.grids.summary import summarize_build

    mesh = SCENES[2]
    summary, _ = summarize_build(device, mesh, ("two_level", "compressed"), repeats=1, cpu_reference=False)
    text = format_summary(summary)
    assert "two_level build, ms" in text and "M triangles/s" in text and "leaf_insert_indices" in text
    assert "two_level: top grid" in text and "  two_level " in text
    assert summary["resolution"] == list(grid_geometry(mesh.vertices, mesh.n_triangles).res)  # the one-level grid's


# The OpenCL walk (kernels/walk_two_level.h): the paper's grid's hits under the same test.


def _trace_both(device, mesh, rays, intersect="mt"):
    paper = build_grid(device, mesh, "compressed").grid
    two = build_grid(device, mesh, "two_level").grid
    one_hits = GridTracer(device, mesh, paper, TraceOptions(intersect, packet=1)).trace(rays)
    return one_hits, GridTracer(device, mesh, two, TraceOptions(intersect)).trace(rays), two


@pytest.mark.parametrize("intersect", ["mt", pytest.param("watertight", marks=pytest.mark.slow)])  # opt-in layout
def test_tracer_finds_the_paper_grids_hits(device, intersect):
    """Independent triangles: no ties, so the same triangle on every ray; t up to the rounding of
    the leaf's entry point, from which a leaf's triangles are tested."""
    for seed in (0, 1):
        mesh = independent_triangles(seed)
        rays = random_rays(mesh, seed + 10, 5000)
        one, two, _ = _trace_both(device, mesh, rays, intersect)
        assert (one.prim >= 0).mean() > 0.1 and np.array_equal(one.prim, two.prim), seed
        hit = one.prim >= 0
        np.testing.assert_allclose(two.t[hit], one.t[hit], rtol=1e-5)
        assert np.array_equal(two.u[~hit], one.u[~hit]) and (two.tests[hit] >= 1).all()


@pytest.mark.parametrize("name", [n for n in HARD_CASES if n not in DEGENERATE])
def test_tracer_on_the_hard_cases(device, name):
    """Rays aimed at points of the triangles. Where the triangle differs from the paper's grid's it
    is a tie (coplanar or a shared edge) at the same t, as each grid tests from its own cell's
    entry point; at a few grazing shared edges (under 0.5 % of the rays) it is the neighbour a
    little further on, or a hit against a miss, and there Embree disagrees with the paper's grid as
    often as with this one."""
    mesh = load_scene(name).mesh
    rays = _rays_through(mesh, 2000, seed=5)
    embree = EmbreeOracle(mesh).trace(rays)
    for intersect in ("mt", "watertight"):
        one, two, _ = _trace_both(device, mesh, rays, intersect)
        hit_miss = int(((one.prim >= 0) != (two.prim >= 0)).sum())
        against_embree = [int(((h.prim >= 0) != (embree.prim >= 0)).sum()) for h in (one, two)]
        assert hit_miss <= 0.005 * rays.n and against_embree[1] <= against_embree[0] + 2, (name, intersect)
        hit = (one.prim >= 0) & (two.prim >= 0)
        near = np.isclose(two.t[hit], one.t[hit], rtol=1e-5, atol=0)
        assert near.mean() >= 0.995 and np.allclose(two.t[hit], one.t[hit], rtol=1e-3, atol=0), (name, intersect)
        assert (one.prim == two.prim).mean() >= 0.7, (name, intersect)


def test_tracer_counters_are_the_reference_walks(device):
    """Cells looked up (top cells and leaves) and triangles tested, as the float64 reference walk
    counts them, but for rays whose float32 walk crosses a cell boundary in the other order."""
    mesh = SCENES[0]
    rays = _rays_through(mesh, 300, seed=2)
    _, two, grid = _trace_both(device, mesh, rays)
    ref = walk_two_level(rays, mesh.triangle_vertices(), grid).counters
    assert np.mean(two.top_cells == ref["top_cells"]) >= 0.99 and np.mean(two.leaf_cells == ref["leaf_cells"]) >= 0.99
    assert np.mean(two.tests == ref["entries"]) >= 0.99 and two.tests.sum() > 0
    assert np.array_equal(two.entries, two.tests) and two.leaf_cells.sum() > 0


def test_tracer_refuses_what_its_kernel_lacks(device):
    mesh = SCENES[0]
    grid = build_grid(device, mesh, "two_level").grid
    for options, what in (  # the slice walk's, the packet's: tests/test_two_level_slices.py, test_two_level_packet.py
        (TraceOptions(skip=4), "skip 4"),
    ):
        with pytest.raises(GridbenchError, match=f"or the slice walk, without skipping or effects: not {what}"):
            GridTracer(device, mesh, grid, options)
    with pytest.raises(GridbenchError, match="not EFFECT_SHADOWS"):
        GridTracer(device, mesh, grid, defines={"EFFECT_SHADOWS": True})
    with pytest.raises(GridbenchError, match="two_level tracer's program has no kernel trace_occlusion"):
        GridTracer(device, mesh, grid, TraceOptions("mt", "robust")).kernel("trace_occlusion")


def test_frames_are_shaded_as_the_paper_grids(device, scene_cache):
    """The render experiment's frame (primary rays, diffuse shading) over the two-level grid: the
    pixels of every ray that hits the paper's grid's triangle are the paper's grid's pixels."""
    from harness.trace.shading import Renderer

    scene = load_scene("buddha", scale=0.001)
    frames = {
        layout: Renderer(
            device, scene.mesh, build_grid(device, scene.mesh, layout).grid, scene.camera, scene.light, width=48
        ).render()
        for layout in ("compressed", "two_level")
    }
    one, two = frames["compressed"], frames["two_level"]
    same = one.prim == two.prim
    assert same.mean() >= 0.99 and (one.prim >= 0).mean() > 0.2
    assert np.array_equal(one.rgba[same], two.rgba[same])


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, scale",
    [("fairy_forest", 0.01), ("conference", 0.004), ("buddha", 0.002), ("thai_statue", 0.002), ("lucy", 0.002)],
)
def test_device_build_on_small_stand_ins(device, name, scale):
    mesh = load_scene(name, scale=scale).mesh  # the smallest scales the game-like stand-ins allow
    got, _ = _device_build(device, mesh)
    _assert_device_equals_numpy(got, build_two_level(mesh.vertices, mesh.triangle_vertices()), name)


def test_walk_study_command_refuses_bad_pairs_and_scenes(capsys):
    from harness.cli import main

    assert main(["walk-study", "--pairs", "0.5:x"]) == 2
    assert "'0.5:x' is not rho_top:rho_leaf" in capsys.readouterr().err
    assert main(["walk-study", "--pairs", "0.5:-1"]) == 2
    assert main(["walk-study", "--scenes", "nope", "--pairs", "0.5:4"]) == 2
    assert "unknown stand-in 'nope'" in capsys.readouterr().err
