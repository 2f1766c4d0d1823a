"""Tracer variants beyond the paper's kernel, held to its hits: the 8-ray packet kernel against the
one-ray kernel, and empty-space skipping (TR_SKIP) against the plain walk, Embree and a numpy block map."""

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.rank import build_rank
from harness.grids.resolution import GridGeometry, grid_geometry
from harness.options import TraceOptions
from harness.scenes.mesh import Mesh
from harness.trace.oracle import EmbreeOracle, agreement
from harness.trace.rays import Rays
from harness.trace.shading import Renderer
from harness.trace.tracer import GridTracer
from tests.test_trace import random_rays, random_soup, reference_grids

FIELDS = ("t", "prim", "u", "v", "cells", "tests", "leaf_cells", "entries")


def clustered_soup(seed, n=2000, clusters=6):
    """Triangles in a few tight clusters: most cells and blocks of its grid are empty."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, (clusters, 3))
    c = centres[rng.integers(0, clusters, n)][:, None, :] + rng.normal(scale=0.08, size=(n, 1, 3))
    tri = c + rng.normal(scale=0.03, size=(n, 3, 3))
    return Mesh.checked(f"clusters{seed}", tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def aimed_rays(mesh, seed, n=40000):
    """random_rays (every kind of ray) plus as many aimed at random triangles from all around."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    o = (lo + hi) / 2 + rng.uniform(-1.5, 1.5, (n, 3)) * (hi - lo)
    target = mesh.triangle_vertices()[rng.integers(0, mesh.n_triangles, n)].mean(axis=1)
    r = random_rays(mesh, seed, n)
    return Rays.checked(
        np.vstack([r.origins, o]),
        np.vstack([r.directions, target - o]),
        np.concatenate([r.tmin, np.zeros(n, np.float32)]),
        np.concatenate([r.tmax, np.full(n, np.inf, np.float32)]),
    )


def same(a, b, fields=FIELDS):
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields)


@pytest.mark.parametrize(
    "intersect,skip,layouts,traversal",
    [
        ("mt", 0, "all", "dda"),
        pytest.param("mt", 4, "all", "dda", marks=pytest.mark.slow),
        ("watertight", 4, "compressed", "dda"),
        ("mt64", 0, "compressed", "dda"),
        ("watertight", 0, "compressed", "robust"),
        pytest.param("watertight", 0, "all", "dda", marks=pytest.mark.slow),
        pytest.param("mt64", 4, "all", "dda", marks=pytest.mark.slow),
        pytest.param("mt", 0, "all", "robust", marks=pytest.mark.slow),
        pytest.param("mt64", 0, "all", "robust", marks=pytest.mark.slow),
    ],
)
def test_packet_kernel_equals_one_ray_kernel(device, intersect, skip, layouts, traversal):
    """Bit for bit, counters included, on rays of every kind and a count that is not a multiple of 8,
    for every intersection test (kernels/trace_lanes.h) and the DDA and robust steps."""
    if intersect == "mt64" and not device.has_fp64:
        pytest.skip("no cl_khr_fp64")
    mesh = clustered_soup(3)
    rays = aimed_rays(mesh, 13, 10003)
    for layout, grid in reference_grids(mesh).items():
        if layouts != "all" and layout != layouts:
            continue
        one = GridTracer(device, mesh, grid, TraceOptions(intersect, traversal, 1, skip)).trace(rays)
        eight = GridTracer(device, mesh, grid, TraceOptions(intersect, traversal, 8, skip)).trace(rays)
        assert same(one, eight), grid.layout


def block_map(grid, block):
    """Numpy: per block of block^3 cells (x fastest), whether any of its cells holds a triangle."""
    mx, my, mz = grid.geometry.res
    occ = np.zeros(mx * my * mz, bool)
    occ[grid.cell_lists().cells] = True
    occ = occ.reshape(mz, my, mx)
    nb = [-(-m // block) for m in (mz, my, mx)]
    padded = np.zeros([n * block for n in nb], bool)
    padded[:mz, :my, :mx] = occ
    return padded.reshape(nb[0], block, nb[1], block, nb[2], block).any(axis=(1, 3, 5)).ravel()


@pytest.mark.parametrize(
    "block", [2, 4, pytest.param(8, marks=pytest.mark.slow), pytest.param(16, marks=pytest.mark.slow)]
)
def test_block_bits_match_numpy(device, block):
    mesh = clustered_soup(4)
    rank = build_rank(grid_geometry(mesh.vertices, mesh.n_triangles), mesh.triangle_vertices())
    for grid in [*reference_grids(mesh).values(), rank]:
        tr = GridTracer(device, mesh, grid, TraceOptions(skip=block))
        expect = block_map(grid, block)
        words = device.read(tr.mb, tr.block_bits_bytes // 4, np.uint32)
        bits = np.unpackbits(words.view(np.uint8), bitorder="little")[: expect.size].astype(bool)
        assert np.array_equal(bits, expect), grid.layout
        assert not np.any(np.unpackbits(words.view(np.uint8), bitorder="little")[expect.size :])
        assert 0 < expect.sum() < expect.size  # the soup leaves blocks empty: the test can fail


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("block,layouts", [(2, "all"), (8, "compressed")])  # every layout: one program each
def test_skipping_agrees_with_embree_and_the_plain_walk(device, seed, block, layouts):
    mesh = clustered_soup(seed)
    rays = aimed_rays(mesh, seed + 20)
    ref = EmbreeOracle(mesh).trace(rays, threads=2)
    diag = float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))
    grids = dict(reference_grids(mesh))
    grids["rank"] = build_rank(grid_geometry(mesh.vertices, mesh.n_triangles), mesh.triangle_vertices())
    grids = {k: g for k, g in grids.items() if layouts == "all" or k == layouts}
    hits = {k: GridTracer(device, mesh, g, TraceOptions(skip=block)).trace(rays) for k, g in grids.items()}
    plain = GridTracer(device, mesh, grids["compressed"]).trace(rays)
    first = hits["compressed"]
    for layout, h in hits.items():  # every layout gets the same block bits, so the same hits
        assert same(h, first), layout
    assert (ref.prim >= 0).mean() > 0.3
    a = agreement(first, ref, diag)
    assert a["agree_share"] >= 0.999 and a["hit_miss_differ"] == 0 and a["max_dt_rel_diagonal"] <= 1e-4, a
    assert (first.prim == plain.prim).mean() >= 0.9999
    assert np.array_equal(first.tests > 0, plain.tests > 0)
    assert first.cells.sum() < plain.cells.sum()  # cells in empty blocks are never looked up


def test_skipping_by_hand(device):
    """An 8 x 1 x 1 grid whose only triangle lies in cell 6 (x = 6.5): with blocks of 2 cells the +x ray
    jumps through blocks 0-2 and looks up cells 6 and 7 only when the hit does not end it; the -x
    ray from x = 9 looks up cells 7 and 6."""
    v = np.array([[6.5, -0.1, -0.1], [6.5, 1.1, 0.45], [6.5, 0.45, 1.1]], np.float32)
    mesh = Mesh.checked("one", v, [[0, 1, 2]])
    geom = GridGeometry(np.zeros(3, np.float32), np.array([8, 1, 1], np.float32), (8, 1, 1))
    grid = reference_grids(mesh, geom)["compressed"]
    rays = Rays.checked(
        [[-1, 0.3, 0.3], [9, 0.3, 0.3], [-1, 0.95, 0.95], [0.5, 0.3, 0.3]],
        [[1, 0, 0], [-1, 0, 0], [1, 0, 0], [1, 0, 0]],
    )
    plain = GridTracer(device, mesh, grid).trace(rays)
    skip = GridTracer(device, mesh, grid, TraceOptions(skip=2)).trace(rays)
    assert plain.prim.tolist() == skip.prim.tolist() == [0, 0, -1, 0]
    assert plain.cells.tolist() == [7, 2, 8, 7]
    assert skip.cells.tolist() == [1, 2, 2, 1]
    assert skip.tests.tolist() == plain.tests.tolist() == [1, 1, 1, 1]
    np.testing.assert_allclose(skip.t, [7.5, 2.5, np.inf, 6.0], rtol=1e-6)


def test_skipping_with_effects_and_a_standin(device):
    """Occlusion rays (shadows, AO) walk with skipping too; a stand-in frame keeps its hits."""
    from harness.scenes import load_scene, paper_triangles

    scene = load_scene("conference", scale=20000 / paper_triangles("conference"))
    grid = build_grid(device, scene.mesh, "compressed").grid
    fx = ("diffuse", "shadows", "ao:2")
    a = Renderer(device, scene.mesh, grid, scene.camera, scene.light, fx, 96).render()
    b = Renderer(device, scene.mesh, grid, scene.camera, scene.light, fx, 96, options=TraceOptions(skip=4)).render()
    assert (a.hits.prim == b.hits.prim).mean() >= 0.999 and a.rays == b.rays
    assert (a.rgba == b.rgba).all(axis=-1).mean() >= 0.99
    assert b.hits.cells.mean() < a.hits.cells.mean()


def test_skip_choices_are_checked():
    with pytest.raises(GridbenchError, match="unknown skip 3; choose one of 0, 2, 4, 8, 16"):
        TraceOptions(skip=3)
    with pytest.raises(GridbenchError, match="needs traversal dda or slices, not robust"):
        TraceOptions(traversal="robust", skip=4)
    assert TraceOptions(packet=8, skip=8).defines(False)["TR_SKIP"] == 3
    assert "TR_SKIP" not in TraceOptions(packet=8).defines(False)


@pytest.mark.parametrize("intersect", ["watertight", "mt64"])
def test_skipping_with_the_other_intersection_tests(device, intersect):
    """The one-ray walk (every intersection test but mt) skips empty blocks the same way."""
    if intersect == "mt64" and not device.has_fp64:
        pytest.skip("no cl_khr_fp64")
    mesh = clustered_soup(5)
    rays = aimed_rays(mesh, 25, 20000)
    grid = reference_grids(mesh)["compressed"]
    plain = GridTracer(device, mesh, grid, TraceOptions(intersect=intersect)).trace(rays)
    skip = GridTracer(device, mesh, grid, TraceOptions(intersect=intersect, skip=4)).trace(rays)
    assert (plain.prim >= 0).mean() > 0.3
    assert (skip.prim == plain.prim).mean() >= 0.9999 and skip.cells.sum() < plain.cells.sum()
    both = (skip.prim == plain.prim) & (skip.prim >= 0)
    # The walk reaches a cell's entry point by other roundings after a jump, and every test runs
    # from that point (trace.h): t moves by float32 noise, up to ~1e-4 of t on grazing hits.
    diag = float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))
    np.testing.assert_allclose(skip.t[both], plain.t[both], rtol=0, atol=1e-4 * diag)


def bundled_rays(mesh, seed, packets=3000, spread=0.02):
    """Packets of 8 nearly parallel rays (as a camera's 4 x 2 pixel blocks are) from origins inside
    and outside the box, aimed at random triangles; some packets hold a zero, NaN or -0.0
    component, a t range, or a lane that points the other way (the packet is then not coherent)."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    ext = hi - lo
    o = (
        (lo + hi) / 2
        + rng.uniform(-1.2, 1.2, (packets, 1, 3)) * ext
        + rng.normal(scale=1e-3, size=(packets, 8, 3)) * ext
    )
    target = mesh.triangle_vertices()[rng.integers(0, mesh.n_triangles, packets)].mean(axis=1)[:, None, :]
    d = (target - o) / np.linalg.norm(target - o, axis=-1, keepdims=True) + rng.normal(
        scale=spread, size=(packets, 8, 3)
    )
    tmin = np.zeros((packets, 8), np.float32)
    tmax = np.full((packets, 8), np.inf, np.float32)
    q = packets // 10
    d[:q, :, 1:] = 0  # axis-parallel packets
    d[q : 2 * q, :, 0] = -0.0
    d[2 * q : 2 * q + 20, 3] = np.nan
    d[2 * q + 20 : 2 * q + 60, 5] *= -1  # one lane the other way
    tmax[3 * q : 4 * q] = rng.uniform(0, 2, (q, 8)) * np.linalg.norm(ext)
    tmin[4 * q : 5 * q] = rng.uniform(0, 1, (q, 8)) * np.linalg.norm(ext)
    return Rays.checked(o.reshape(-1, 3), d.reshape(-1, 3).astype(np.float32), tmin.ravel(), tmax.ravel())


def slices_grids(mesh):
    grids = dict(reference_grids(mesh))
    grids["rank"] = build_rank(grid_geometry(mesh.vertices, mesh.n_triangles), mesh.triangle_vertices())
    return grids


# Each layout is a program of its own (a cold compile), and the walk reads every layout through the
# same cell-range lookup: every layout on the render's boxes variant (skip 4, 8 rays), the compressed
# grid on the others (pairwise over skip x packet x cull); the rest under make test-all.
@pytest.mark.parametrize(
    "seed,block,packet,cull,layouts",
    [
        (0, 0, 8, "bounds", "compressed"),
        (0, 4, 8, "boxes", "all"),
        (0, 4, 16, "bounds", "compressed"),
        (1, 0, 16, "boxes", "compressed"),
        (2, 4, 8, "bins", "compressed"),
        pytest.param(1, 4, 8, "bounds", "all", marks=pytest.mark.slow),
        pytest.param(1, 0, 16, "bounds", "all", marks=pytest.mark.slow),
        pytest.param(0, 0, 8, "bounds", "all", marks=pytest.mark.slow),
    ],
)
def test_slices_agree_with_embree_and_the_dda_walk(device, seed, block, packet, cull, layouts):
    """The slice walk on coherent packets (and its fallback on the rest) finds Embree's hits, the
    same on every layout, and the DDA walk's triangles but for shared-edge ties; either cull."""
    mesh = clustered_soup(seed + 7)
    rays = bundled_rays(mesh, seed + 30)
    ref = EmbreeOracle(mesh).trace(rays, threads=2)
    diag = float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))
    options = TraceOptions(traversal="slices", packet=packet, skip=block, cull=cull)
    grids = {k: g for k, g in slices_grids(mesh).items() if layouts == "all" or k == layouts}
    hits = {k: GridTracer(device, mesh, g, options).trace(rays) for k, g in grids.items()}
    first = hits["compressed"]
    for layout, h in hits.items():  # ties resolve by triangle id, so the order of L does not matter
        assert same(h, first), layout
    # every live ray counts the entries its packet read, of which the cull passed the tested ones
    assert (
        (first.entries >= first.tests).all() and first.entries.sum() > first.tests.sum() and not first.leaf_cells.any()
    )
    assert (ref.prim >= 0).mean() > 0.3
    a = agreement(first, ref, diag)
    assert a["agree_share"] >= 0.999 and a["hit_miss_differ"] == 0 and a["max_dt_rel_diagonal"] <= 1e-4, a
    dda = GridTracer(device, mesh, slices_grids(mesh)["compressed"], TraceOptions(skip=block)).trace(rays)
    assert (first.prim == dda.prim).mean() >= 0.9999
    both = (first.prim == dda.prim) & (first.prim >= 0)
    np.testing.assert_allclose(first.t[both], dda.t[both], rtol=0, atol=1e-5 * diag)


def opposite_ray_pairs(mesh, n: int, seed: int = 3) -> Rays:
    """n pairs of rays from one point inside the mesh's box in opposite directions (so a packet of
    them never moves one way along any axis), an eighth parallel to x and an eighth with a zero x,
    some of those as -0.0."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    o = np.repeat(rng.uniform(lo, hi, (n, 3)), 2, axis=0)
    d = rng.normal(size=(n, 3))
    d[: n // 8, 1:] = -0.0
    d[n // 8 : n // 4, 0] = 0.0
    d = np.stack([d, -d], axis=1).reshape(-1, 3)
    return Rays.checked(o.astype(np.float32), d.astype(np.float32))


# one fallback per packet width in make test (the fallback is one branch of the slice kernel)
@pytest.mark.parametrize(
    "block,packet,cull",
    [
        pytest.param(0, 8, "bounds", marks=pytest.mark.slow),
        (4, 8, "bounds"),
        pytest.param(4, 16, "bounds", marks=pytest.mark.slow),
        (4, 16, "boxes"),
    ],
)
def test_slices_fallback_is_the_one_ray_walk(device, block, packet, cull):
    """Packets whose live rays move both ways along every axis are traced by tr_walk: bit for bit the
    one-ray kernel, counters included. The rays start inside the box (so all are live) in opposite
    pairs, some of them parallel to an axis or with -0.0 components."""
    mesh = random_soup(2)
    rays = opposite_ray_pairs(mesh, 4000)
    grid = reference_grids(mesh)["compressed"]
    one = GridTracer(device, mesh, grid, TraceOptions(packet=1, skip=block)).trace(rays)
    sl = GridTracer(device, mesh, grid, TraceOptions(traversal="slices", packet=packet, skip=block, cull=cull)).trace(
        rays
    )
    assert (one.prim >= 0).mean() > 0.1
    assert same(one, sl)


def test_slices_by_hand(device):
    """The 8 x 1 x 1 grid of test_skipping_by_hand, one triangle in cell 6 (x = 6.5). A +x packet of
    4 rays that hit it and 4 that pass beside it looks up one cell per slice: 7 for the hits (slices
    0-6), 8 for the misses; the triangle is tested once, in slice 6, against all 8 (in slice 7 its
    bounds miss the slice's box; its boxed reference is cell 6's only). With blocks of 2 cells the
    layers 0-5 are skipped: 1 and 2 cells. A -x packet from x = 9 looks up cells 7 and 6 for the
    hits, all 8 (or, skipping, 7 and 6) for the misses. Every cull counts alike."""
    v = np.array([[6.5, -0.1, -0.1], [6.5, 1.1, 0.45], [6.5, 0.45, 1.1]], np.float32)
    mesh = Mesh.checked("one", v, [[0, 1, 2]])
    geom = GridGeometry(np.zeros(3, np.float32), np.array([8, 1, 1], np.float32), (8, 1, 1))
    grid = reference_grids(mesh, geom)["compressed"]
    yz = [[0.3, 0.3], [0.2, 0.4], [0.4, 0.2], [0.3, 0.25], [0.95, 0.95], [0.9, 0.97], [0.97, 0.9], [0.99, 0.99]]
    o = np.array([[x, y, z] for x in (-1.0, 9.0) for y, z in yz], np.float32)
    d = np.array([[s, 0, 0] for s in (1.0, -1.0) for _ in yz], np.float32)
    rays = Rays.checked(o, d)
    hit = [0] * 4 + [-1] * 4
    for packet, cull in ((8, "bounds"), (8, "boxes"), (8, "bins"), (16, "bounds")):  # 16: both ways, one-ray walk
        plain = GridTracer(device, mesh, grid, TraceOptions(traversal="slices", packet=packet, cull=cull)).trace(rays)
        skip = GridTracer(device, mesh, grid, TraceOptions(traversal="slices", packet=packet, skip=2, cull=cull)).trace(
            rays
        )
        assert plain.prim.tolist() == skip.prim.tolist() == hit + hit
        np.testing.assert_allclose(plain.t, [7.5] * 4 + [np.inf] * 4 + [2.5] * 4 + [np.inf] * 4, rtol=1e-6)
        if packet == 8:
            assert plain.cells.tolist() == [7] * 4 + [8] * 4 + [2] * 4 + [8] * 4
            assert skip.cells.tolist() == [1] * 4 + [2] * 4 + [2] * 8
            assert plain.tests.tolist() == skip.tests.tolist() == [1] * 16
        else:
            one = GridTracer(device, mesh, grid, TraceOptions(packet=1)).trace(rays)
            assert same(plain, one) and plain.cells.tolist() == [7] * 4 + [8] * 4 + [2] * 4 + [8] * 4


def test_slices_on_a_standin_with_effects(device):
    """A camera's frame: the slice walk's primary hits are the DDA walk's; shadows and AO (the
    one-ray any-hit walk in the same program) shade the same image."""
    from harness.scenes import load_scene, paper_triangles

    scene = load_scene("conference", scale=20000 / paper_triangles("conference"))
    grid = build_grid(device, scene.mesh, "compressed").grid
    fx = ("diffuse", "shadows", "ao:2")
    a = Renderer(device, scene.mesh, grid, scene.camera, scene.light, fx, 96, options=TraceOptions(skip=4)).render()
    b = Renderer(
        device, scene.mesh, grid, scene.camera, scene.light, fx, 96, options=TraceOptions(traversal="slices", skip=4)
    ).render()
    assert (a.hits.prim >= 0).mean() > 0.5
    assert (a.hits.prim == b.hits.prim).mean() >= 0.999 and a.rays == b.rays
    assert (a.rgba == b.rgba).all(axis=-1).mean() >= 0.99


def test_slices_choices_are_checked():
    with pytest.raises(GridbenchError, match="packet 1: traversal slices takes 8 or 16 rays per work-item"):
        TraceOptions("watertight", "slices", 1)
    with pytest.raises(GridbenchError, match="packet 16: traversal robust takes 1 or 8 rays per work-item"):
        TraceOptions(traversal="robust", packet=16)
    assert TraceOptions(traversal="robust", packet=8).defines(False)["TR_PACKET"] == 8
    assert "TR_PACKET" not in TraceOptions(packet=1).defines(False)  # the one-ray kernel
    for intersect in ("watertight", "mt64"):  # every test has its lanes in both packet walks
        d = TraceOptions(intersect, "slices", 16).defines(True)
        assert d[f"INTERSECT_{intersect.upper()}"] and d["TR_PACKET"] == 16
        assert TraceOptions(intersect, packet=8).defines(True)["TR_PACKET"] == 8
    d = TraceOptions(traversal="slices", packet=16, skip=4).defines(False)
    assert d["TRAVERSAL_SLICES"] and d["TR_PACKET"] == 16 and d["TR_SKIP"] == 2 and "TR_REFBOX" not in d
    assert TraceOptions(traversal="slices", packet=8, cull="boxes").defines(False)["TR_REFBOX"]
    with pytest.raises(GridbenchError, match="cull 'boxes' is the slice walk's: use traversal slices, not 'dda'"):
        TraceOptions(cull="boxes")
    assert TraceOptions(traversal="slices", packet=8, cull="bins").defines(False)["TR_REFBINS"]
    with pytest.raises(GridbenchError, match="unknown cull 'tight'; choose one of bounds, boxes, bins"):
        TraceOptions(traversal="slices", packet=8, cull="tight")


def numpy_clipped_bins(geom, cell, ids, mesh, n: int):
    """(lower, upper) bins, of n per cell and axis, of triangles `ids`' bounds clipped to cells
    `cell` (flat indices), from the same float32 (p - lo) * inv as the kernels' tr_bins4."""
    mx, my, _ = geom.res
    c = np.stack([cell % mx, (cell // mx) % my, cell // (mx * my)], axis=1).astype(np.float32)
    tv = mesh.triangle_vertices()[ids.astype(np.int64)]
    inv = geom.inv_cell_size.astype(np.float32)

    def bins(p):
        return np.clip(((p.astype(np.float32) - geom.lo) * inv - c) * np.float32(n), 0, n - 1).astype(np.int64)

    return bins(tv.min(axis=1)), bins(tv.max(axis=1))


def numpy_ref_boxes(grid, mesh):
    """Per reference of a compact grid's L: its cell's bins (16 per axis) of the triangle's bounds
    clipped to the cell, as kernel ref_boxes's tr_bin4."""
    cell = np.searchsorted(grid.cells, np.arange(len(grid.L)), side="right") - 1
    return numpy_clipped_bins(grid.geometry, cell, grid.L, mesh, 16)


def numpy_ref_bins(geom, cell, ids, mesh):
    """The 16-bit masks of kernel ref_bins for references at cells `cell` (flat indices) with
    triangles `ids`: per axis the bins, of 5 per cell, that the triangle's bounds clipped to the
    cell cover (x bits 0-4, y 5-9, z 10-14)."""
    lo, hi = numpy_clipped_bins(geom, cell, ids, mesh, 5)
    masks = ((2 << hi) - 1) & ~((1 << lo) - 1)
    return masks[:, 0] | (masks[:, 1] << 5) | (masks[:, 2] << 10)


def rank_cells(grid):
    """The cell of each position of a rank grid's L (its lists in the order of the non-empty cells)."""
    full = np.flatnonzero(np.unpackbits(grid.D.view(np.uint8), bitorder="little"))
    return full[np.searchsorted(grid.C, np.arange(len(grid.L)), side="right") - 1]


def _bins_agree(got, want):
    """Masks equal but for a bin edge rounded the other way (PoCL may contract to fma), each axis's
    field one non-empty run of bins."""
    assert got.shape == want.shape and (got == want).mean() >= 0.999
    for a in range(3):
        f = (got >> (5 * a)) & 31
        assert (f != 0).all() and ((f + (f & -f)) & f == 0).all()


def test_ref_bins_match_numpy(device):
    """Kernel ref_bins: after the header word the mask of each reference of L, at its position (plain
    lists), or with run lists, after the plain list starts, in the sorted order the runs expand to,
    bit 15 set where a run word begins."""
    from harness.grids.runs import run_lists

    mesh = clustered_soup(5)
    rank = build_rank(grid_geometry(mesh.vertices, mesh.n_triangles), mesh.triangle_vertices())
    n, heads, cells = len(rank.L), len(rank.C), rank_cells(rank)
    want = numpy_ref_bins(rank.geometry, cells, rank.L, mesh)
    assert (want != 0x7FFF).mean() > 0.5  # clipped, not all whole cells
    tr = GridTracer(device, mesh, rank, TraceOptions(traversal="slices", skip=4, cull="bins"))  # the render's
    rb = device.read(tr.rb, 1 + (n + 1) // 2, np.uint32)
    assert rb[0] == 1 and tr.ref_boxes_bytes == 4 + 2 * n and tr.ref_boxes_seconds > 0
    _bins_agree(rb[1:].view(np.uint16)[:n].astype(np.int64), want)
    tr = GridTracer(device, mesh, rank, TraceOptions(traversal="slices", skip=4, cull="bins", lists="runs"))
    rb = device.read(tr.rb, 1 + heads + (n + 1) // 2, np.uint32)
    assert rb[0] == 1 + heads and np.array_equal(rb[1 : 1 + heads], rank.C)
    assert tr.ref_boxes_bytes == 4 * (1 + heads) + 2 * n
    runs = run_lists(rank.C, rank.L, 20)
    ids = np.concatenate(runs.lists())  # the sorted lists, as the runs expand
    got = rb[1 + heads :].view(np.uint16)[:n].astype(np.int64)
    _bins_agree(got & 0x7FFF, numpy_ref_bins(rank.geometry, cells, ids, mesh))
    length = (runs.words >> np.uint32(20)).astype(np.int64) + 1  # each word's ids
    starts = np.zeros(n, bool)
    starts[np.concatenate([[0], np.cumsum(length)[:-1]])] = True
    assert np.array_equal(got >> 15 == 1, starts) and starts.sum() == len(runs.words) < n


def test_ref_boxes_match_numpy(device):
    """Kernel ref_boxes: each entry is its reference's triangle and the bins of that triangle's bounds
    in its cell, as numpy computes them (but for a bin edge rounded the other way), on every layout."""
    mesh = clustered_soup(5)
    grids = reference_grids(mesh)
    lo, hi = numpy_ref_boxes(grids["compact"], mesh)
    assert (hi - lo).min() >= 0 and ((lo == 0) & (hi == 15)).all(axis=1).mean() < 0.5  # clipped, not all whole cells
    for layout, grid in slices_grids(mesh).items():
        tr = GridTracer(device, mesh, grid, TraceOptions(traversal="slices", skip=4, cull="boxes"))  # the render's
        rb = device.read(tr.rb, 2 * len(grid.L), np.uint32).reshape(-1, 2)
        assert tr.ref_boxes_bytes == 8 * len(grid.L) and tr.ref_boxes_seconds > 0
        if layout != "compact":  # other layouts order L within a cell alike, so compare as cell lists
            assert np.array_equal(np.sort(rb[:, 0]), np.sort(grids["compact"].L)), layout
            continue
        assert np.array_equal(rb[:, 0], grid.L)
        word = rb[:, 1]
        got_lo = np.stack([(word >> (8 * a)) & 15 for a in range(3)], axis=1)
        got_hi = np.stack([(word >> (8 * a + 4)) & 15 for a in range(3)], axis=1)
        assert ((word >> 24) == 0xF0).all()
        for got, want in ((got_lo, lo), (got_hi, hi)):
            assert np.abs(got.astype(np.int64) - want).max() <= 1
            assert (got == want).mean() >= 0.999
