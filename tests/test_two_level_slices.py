"""The slice walk over the two-level grid (kernels/slices_two_level.h): 8 and 16 coherent rays per
work-item walk the top grid's slices and, in each non-empty top cell, its sub-grid's slices.

Held to the two-level one-ray walk (walk_two_level.h) and the paper's compressed grid: the same
triangle on every ray of independent triangles (no ties) and t to 1e-5 relative; Embree's hits
on clustered triangles and coherent bundles, as the one-level slice walk's tests hold it; on the
hard cases and on small stand-ins with their cameras' rays the differences the one-level slice
walk's tests allow (shared-edge and coplanar ties at the same t); its fallback for incoherent
packets bit for bit the one-ray kernel; guard words intact. Each packet width is one program
(intersection mt, the bounds cull), compiled once for all the tests of this file.
"""

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.layouts import layout_of
from harness.grids.two_level import TOP_SKIP_LOG2, build_two_level, top_block_bits
from harness.options import TraceOptions
from harness.scenes import HARD_CASES, load_scene
from harness.trace.oracle import EmbreeOracle, agreement
from harness.trace.rays import Rays, camera_rays
from harness.trace.tracer import GridTracer
from tests.test_hard_cases import compare
from tests.test_trace import random_rays
from tests.test_trace import random_soup as independent_triangles
from tests.test_trace_variants import FIELDS, bundled_rays, clustered_soup, opposite_ray_pairs, same

PACKETS = (8, 16)
DEGENERATE = ("needles_slivers", "zero_area")  # as tests/test_two_level.py: only the walks compared there


def _diag(mesh) -> float:
    return float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))


def _slices(device, mesh, grid, packet, rays):
    """The slice walk's hits, with guard words around every output checked and NaN-free records."""
    tr = GridTracer(device, mesh, grid, TraceOptions(traversal="slices", packet=packet), guard=True)
    assert tr.options.packet == packet and tr.options.traversal == "slices"
    h = tr.trace(rays)
    assert tr.check_guards() == {}
    hit = h.prim >= 0
    assert not np.isnan(h.t).any() and not np.isnan(h.u).any() and not np.isnan(h.v).any()
    assert np.all(np.isinf(h.t[~hit])) and np.all(np.isfinite(h.t[hit])) and np.all(h.prim < mesh.n_triangles)
    return h


def _one_ray(device, mesh, grid, rays):
    return GridTracer(device, mesh, grid, TraceOptions("mt", "dda", packet=1)).trace(rays)


def _mixed_rays(mesh, seed):
    """Coherent bundles of 8 (tests/test_trace_variants.py) followed by rays of every kind."""
    a, b = bundled_rays(mesh, seed), random_rays(mesh, seed, 4003)
    return Rays.checked(
        np.vstack([a.origins, b.origins]),
        np.vstack([a.directions, b.directions]),
        np.concatenate([a.tmin, b.tmin]),
        np.concatenate([a.tmax, b.tmax]),
    )


@pytest.mark.parametrize("packet", PACKETS)
def test_independent_triangles_get_the_one_ray_walks_and_the_paper_grids_hits(device, packet):
    """No ties: the same triangle on every ray as the two-level one-ray walk and the compressed
    grid, t within 1e-5 relative (each walk tests from its own base point on the ray)."""
    for seed in (0, 1):
        mesh = independent_triangles(seed)
        rays = _mixed_rays(mesh, seed + 40)
        two = build_grid(device, mesh, "two_level").grid
        got = _slices(device, mesh, two, packet, rays)
        for what, ref in (
            ("two-level one-ray", _one_ray(device, mesh, two, rays)),
            ("compressed", _one_ray(device, mesh, build_grid(device, mesh, "compressed").grid, rays)),
        ):
            hit = ref.prim >= 0
            assert hit.mean() > 0.3 and np.array_equal(got.prim, ref.prim), (seed, what)
            np.testing.assert_allclose(got.t[hit], ref.t[hit], rtol=1e-5, err_msg=f"{seed} {what}")
        assert (got.tests[hit] >= 1).all() and (got.cells[hit] >= 2).all()  # a top cell and a leaf at least
        assert (got.cells[~np.isfinite(rays.directions).all(axis=1)] == 0).all()  # NaN rays look nothing up


@pytest.mark.parametrize("packet", PACKETS)
def test_clustered_triangles_agree_with_embree_and_the_one_ray_walk(device, packet):
    """As test_slices_agree_with_embree_and_the_dda_walk holds the one-level slice walk: Embree's
    hits on all but 0.1 % of the rays (no hit/miss difference), the one-ray walk's triangle but for
    shared-edge ties, the one-level slice walk's hits."""
    for seed in (7, 8):
        mesh = clustered_soup(seed)
        rays = bundled_rays(mesh, seed + 23)
        ref = EmbreeOracle(mesh).trace(rays, threads=2)
        diag = _diag(mesh)
        two = build_grid(device, mesh, "two_level").grid
        got = _slices(device, mesh, two, packet, rays)
        assert (ref.prim >= 0).mean() > 0.3
        a = agreement(got, ref, diag)
        assert a["agree_share"] >= 0.999 and a["hit_miss_differ"] == 0 and a["max_dt_rel_diagonal"] <= 1e-4, a
        for what, other in (
            ("two-level one-ray", _one_ray(device, mesh, two, rays)),
            (
                "one-level slices",
                GridTracer(
                    device,
                    mesh,
                    build_grid(device, mesh, "compressed").grid,
                    TraceOptions(traversal="slices", packet=packet),
                ).trace(rays),
            ),
        ):
            assert (got.prim == other.prim).mean() >= 0.9999, (seed, what)
            both = (got.prim == other.prim) & (got.prim >= 0)
            np.testing.assert_allclose(got.t[both], other.t[both], rtol=0, atol=1e-5 * diag, err_msg=what)


@pytest.mark.parametrize("packet", PACKETS)
def test_incoherent_packets_fall_back_to_the_one_ray_kernel(device, packet):
    """Packets whose live rays move both ways along every axis are traced by tl_walk: bit for bit
    the two-level one-ray kernel (DDA step), counters included."""
    mesh = independent_triangles(2)
    rays = opposite_ray_pairs(mesh, 3000)
    two = build_grid(device, mesh, "two_level").grid
    got = _slices(device, mesh, two, packet, rays)
    ref = _one_ray(device, mesh, two, rays)
    assert (ref.prim >= 0).mean() > 0.3 and same(got, ref, FIELDS)


@pytest.mark.parametrize("packet", PACKETS)
def test_the_hard_cases(device, packet):
    """Coherent bundles, the case's camera rays and rays of every kind on each hard case: against
    the two-level one-ray walk, the one-level slice walk and Embree the differences
    tests/test_hard_cases.py allows (hit/miss and triangle agree but for ties within 1e-4 of the
    diagonal on all but 0.1 % of the rays); against Embree hit or miss on all but 0.5 % of the rays and
    at most 2 rays more than the one-level slice walk (Embree's t is not compared: far from the origin,
    offset_1e6, it is off by up to 0.9 where every walk of this project, float64 included, agrees).
    On the degenerate cases (near-zero
    area) the float32 test's answer moves with the base point a triangle is tested from: spurious
    hits on zero-area triangles (zero_area: 5 of 30307 rays where the one-level walks hit another
    triangle, each walk on other rays), t ill-conditioned (a needle hit at 1.55840 here and in the
    two-level one-ray walk, 1.55695 in the one-level slice walk, 1.55805 in float64); there only the
    two-level one-ray walk is compared, t to 1e-3 of the diagonal."""
    for name in HARD_CASES:
        scene = load_scene(name)
        mesh = scene.mesh
        cam, _ = camera_rays(scene.camera, 48, 48)
        mixed = _mixed_rays(mesh, 5)
        rays = Rays.checked(
            np.vstack([cam.origins, mixed.origins]),
            np.vstack([cam.directions, mixed.directions]),
            np.concatenate([cam.tmin, mixed.tmin]),
            np.concatenate([cam.tmax, mixed.tmax]),
        )
        diag = _diag(mesh)
        two = build_grid(device, mesh, "two_level").grid
        got = _slices(device, mesh, two, packet, rays)
        refs = {"two-level one-ray": (_one_ray(device, mesh, two, rays), 1e-3)}
        if name not in DEGENERATE:
            one_level = build_grid(device, mesh, "compressed").grid
            refs["one-level slices"] = (
                GridTracer(device, mesh, one_level, TraceOptions(traversal="slices", packet=packet)).trace(rays),
                1e-3,
            )
            embree = EmbreeOracle(mesh).trace(rays, 2)
            against = [int(((h.prim >= 0) != (embree.prim >= 0)).sum()) for h in (refs["one-level slices"][0], got)]
            assert against[1] <= 0.005 * rays.n and against[1] <= against[0] + 2, (name, against)
        for what, (ref, max_differ) in refs.items():
            try:
                compare(got, ref, diag, max_differ=max_differ, t_tol=1e-3 if name in DEGENERATE else 1e-4)
            except AssertionError as exc:
                raise AssertionError(f"{name} against {what}: {exc}") from None


@pytest.mark.parametrize("packet", PACKETS)
@pytest.mark.parametrize("name, scale", [("lucy", 0.002), ("conference", 0.004)])
def test_small_stand_ins_with_their_cameras(device, packet, name, scale):
    """A stand-in's primary rays (tile order, so a packet is a 4 x 2 or 4 x 4 pixel block): the two-level
    one-ray walk's and the compressed grid's hits but for ties at the same t, and Embree's."""
    scene = load_scene(name, scale=scale)
    mesh = scene.mesh
    rays, _ = camera_rays(scene.camera, 96, 96)
    diag = _diag(mesh)
    two = build_grid(device, mesh, "two_level").grid
    got = _slices(device, mesh, two, packet, rays)
    assert (got.prim >= 0).mean() > 0.2
    # counters: leaves apart from top cells, the entries the packet read, the cull passing fewer tests
    assert (got.leaf_cells <= got.cells).all() and got.leaf_cells.sum() > 0 and got.top_cells.sum() > 0
    assert (got.entries >= got.tests).all() and got.entries.sum() > got.tests.sum()
    for what, ref in (
        ("two-level one-ray", _one_ray(device, mesh, two, rays)),
        ("compressed", _one_ray(device, mesh, build_grid(device, mesh, "compressed").grid, rays)),
        ("Embree", EmbreeOracle(mesh).trace(rays, 2)),
    ):
        try:
            compare(got, ref, diag, max_differ=1e-3, t_tol=1e-5)
        except AssertionError as exc:
            raise AssertionError(f"{name} against {what}: {exc}") from None
        assert (got.prim == ref.prim).mean() >= 0.99, what


def test_top_block_bits_mark_the_blocks_with_a_non_empty_top_cell():
    """The slice walk's top-grid block bits (harness.grids.two_level.top_block_bits) against a loop
    over the top cells; blocks of one cell are TD itself. Partial blocks at the far faces."""
    mesh = clustered_soup(7)  # 12 x 13 x 12 top cells, 251 non-empty
    grid = build_two_level(mesh.vertices, mesh.triangle_vertices(), "exact", rho_top=1.0)
    mx, my, mz = (int(m) for m in grid.geometry.res)
    assert min(mx, my, mz) > 2 and (mx % 2 or my % 2 or mz % 2)
    for log2 in (0, 1, 2):
        b = 1 << log2
        nx, ny, nz = -(-mx // b), -(-my // b), -(-mz // b)
        expect = np.zeros(-(-(nx * ny * nz) // 32) * 32, bool)
        for c in range(mx * my * mz):
            if grid.TD[c >> 5] >> (c & 31) & 1:
                x, y, z = c % mx, c // mx % my, c // (mx * my)
                expect[x // b + nx * (y // b + ny * (z // b))] = True
        got = top_block_bits(grid, log2)
        assert 0 < expect.sum() < nx * ny * nz
        assert got.dtype == np.uint32 and len(got) == len(expect) // 32
        assert np.array_equal(np.unpackbits(got.view(np.uint8), bitorder="little").astype(bool), expect), log2
        if log2 == 0:
            assert np.array_equal(got, grid.TD[: len(got)])
    tracer_bits = layout_of(grid).trace_block_bits(grid, TraceOptions(traversal="slices", packet=8))
    assert np.array_equal(tracer_bits, top_block_bits(grid, TOP_SKIP_LOG2))
    assert layout_of(grid).trace_block_bits(grid, TraceOptions(packet=1)) is None


def test_the_layout_refuses_what_its_slice_walk_lacks(device):
    mesh = independent_triangles(0, n=200)
    grid = build_grid(device, mesh, "two_level").grid
    for options, what in (
        (TraceOptions(traversal="slices", packet=8, skip=4), "skip 4"),
        (TraceOptions(traversal="slices", packet=16, cull="boxes"), "cull boxes"),
    ):
        with pytest.raises(GridbenchError, match=f"the slice walk, without skipping or effects: not {what}"):
            GridTracer(device, mesh, grid, options)
    with pytest.raises(GridbenchError, match="not EFFECT_SHADOWS"):
        GridTracer(device, mesh, grid, TraceOptions(traversal="slices", packet=8), defines={"EFFECT_SHADOWS": True})
    tr = GridTracer(device, mesh, grid, TraceOptions(traversal="slices"))  # the device's slice packet
    assert tr.options.packet == device.tuning.slice_packet
