"""Hard inputs for every intersection x traversal variant: each case is traced with guard words
around every output buffer (no stray writes), checked for NaN, and compared with the float64
reference (mt64 + robust DDA) and with Embree."""

import numpy as np
import pytest

from harness.grids.build import build_grid
from harness.options import INTERSECTIONS, TraceOptions
from harness.scenes import load_scene
from harness.scenes.mesh import Mesh
from harness.trace.cracks import crack_rays, miss_shares
from harness.trace.oracle import EmbreeOracle
from harness.trace.rays import Rays, camera_rays
from harness.trace.tracer import GridTracer

# (intersection, walk) for every intersection test: the DDA walk (the 8-ray packet kernel, bit for bit
# the one-ray kernel), the robust DDA, the 8-ray slice walk with its bounds cull and the 16-ray one
# with boxed references
WALKS = {
    "dda": ("dda", 8, "bounds"),
    "robust": ("robust", 1, "bounds"),
    "slices": ("slices", 8, "bounds"),
    "slices16+boxes": ("slices", 16, "boxes"),
}
VARIANTS = [(i, w) for i in INTERSECTIONS for w in WALKS]


@pytest.fixture(scope="module")
def device(device):
    d = device
    if not d.has_fp64:
        pytest.skip("the float64 reference needs cl_khr_fp64")
    return d


def trace_all(device, mesh, rays, grid=None, overlap="exact"):
    """Hits per variant, each checked for stray writes and NaN."""
    grid = grid if grid is not None else build_grid(device, mesh, "compressed", overlap=overlap).grid
    out = {}
    for intersect, traversal in VARIANTS:
        walk, packet, cull = WALKS[traversal]
        tr = GridTracer(
            device, mesh, grid, TraceOptions(intersect=intersect, traversal=walk, packet=packet, cull=cull), guard=True
        )
        h = tr.trace(rays)
        assert tr.check_guards() == {}, (intersect, traversal)
        hit = h.prim >= 0
        assert not np.isnan(h.t).any() and not np.isnan(h.u).any() and not np.isnan(h.v).any()
        assert np.all(np.isinf(h.t[~hit])) and np.all(np.isfinite(h.t[hit]))
        assert np.all(h.prim[hit] < mesh.n_triangles)
        out[(intersect, traversal)] = h
    return out


def compare(hits, ref, diag, max_differ=1e-3, t_tol=1e-4):
    """Hit/miss agrees with ref, and so does the triangle unless it is a tie (t within `t_tol` of
    the diagonal: shared edges, coplanar triangles), on all but `max_differ` of the rays; where
    both hit, t agrees to `t_tol` of the diagonal."""
    n = max(ref.n, 1)
    with np.errstate(invalid="ignore"):  # inf - inf on rays both miss
        tie = (hits.prim >= 0) & (ref.prim >= 0) & (np.abs(hits.t.astype(np.float64) - ref.t) <= t_tol * diag)
    differ = ((hits.prim != ref.prim) & ~tie).sum() / n
    assert differ <= max_differ, differ
    both = (hits.prim >= 0) & (ref.prim >= 0)
    if both.any():
        assert np.abs(hits.t[both].astype(np.float64) - ref.t[both]).max() <= t_tol * diag


def check_case(device, mesh, rays, max_differ=1e-3, embree_differ=1e-3, overlap="exact"):
    hits = trace_all(device, mesh, rays, overlap=overlap)
    ref = hits[("mt64", "robust")]
    diag = float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))
    for _key, h in hits.items():
        compare(h, ref, diag, max_differ)
    compare(EmbreeOracle(mesh).trace(rays, 2), ref, diag, embree_differ)
    return hits


def soup(seed=0, n=600):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (n, 1, 3))
    tri = c + rng.normal(scale=0.1, size=(n, 3, 3))
    return Mesh.checked("soup", tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def test_axis_parallel_rays_with_zero_and_negative_zero(device):
    mesh = soup()
    grid = build_grid(device, mesh, "compressed").grid
    rng = np.random.default_rng(1)
    lo, hi = mesh.bounds
    o, d = [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            for zero in (0.0, -0.0):
                m = 400
                oo = rng.uniform(lo, hi, (m, 3)).astype(np.float32)
                oo[:, axis] = lo[axis] - 1 if sign > 0 else hi[axis] + 1
                dd = np.full((m, 3), zero, np.float32)
                dd[:, axis] = sign
                o.append(oo)
                d.append(dd)
    rays = Rays.checked(np.vstack(o), np.vstack(d))
    assert np.signbit(rays.directions).any() and (rays.directions == 0).any()
    hits = check_case(device, mesh, rays, max_differ=0.0)
    assert (hits[("mt", "dda")].prim >= 0).mean() > 0.2
    del grid


def test_origins_on_cell_planes_box_faces_inside_grid_and_cell(device):
    mesh = soup(2)
    grid = build_grid(device, mesh, "compressed").grid
    g = grid.geometry
    rng = np.random.default_rng(3)
    m = 3000
    k = np.stack([rng.integers(0, r + 1, m) for r in g.res], axis=1)
    planes = (g.lo + k * g.cell_size).astype(np.float32)  # on cell planes (and box faces at k = 0, M)
    inside = rng.uniform(g.lo, g.hi, (m, 3)).astype(np.float32)
    o = inside.copy()
    a = rng.integers(0, 3, m)
    o[np.arange(m), a] = planes[np.arange(m), a]  # one coordinate exactly on a plane
    corners = planes.copy()  # all three on planes: cell corners, box corners
    faces = inside.copy()
    faces[:, 0] = np.where(rng.random(m) < 0.5, g.lo[0], g.hi[0])
    cell_centre = (g.lo + (np.floor(rng.uniform(0, 1, (m, 3)) * g.res) + 0.5) * g.cell_size).astype(np.float32)
    origins = np.vstack([o, corners, faces, inside, cell_centre])
    d = rng.normal(size=origins.shape).astype(np.float32)
    d[: m // 4] = np.round(d[: m // 4])  # some axis-parallel and diagonal directions
    d[np.all(d == 0, axis=1)] = [1, 0, 0]
    check_case(device, mesh, Rays.checked(origins, d))


def test_rays_grazing_the_box(device):
    mesh = soup(4)
    g = build_grid(device, mesh, "compressed").grid.geometry
    rng = np.random.default_rng(5)
    m = 2000
    o = rng.uniform(g.lo, g.hi, (m, 3)).astype(np.float32)
    face = rng.integers(0, 3, m)
    side = rng.random(m) < 0.5
    o[np.arange(m), face] = np.where(side, g.lo[face], g.hi[face])  # on a face of the box ...
    d = rng.normal(size=(m, 3)).astype(np.float32)
    d[np.arange(m), face] = 0.0  # ... travelling in its plane
    edge = np.vstack([np.where(rng.random((m, 3)) < 0.5, g.lo, g.hi)]).astype(np.float32)
    de = np.zeros((m, 3), np.float32)
    de[np.arange(m), face] = 1.0  # along the box's edges
    edge[np.arange(m), face] = g.lo[face] - 1
    check_case(device, mesh, Rays.checked(np.vstack([o, edge]), np.vstack([d, de])))


@pytest.mark.parametrize("name", ["watertight_sphere", "offset_1e6", "scaled_1e-6"])
def test_shared_edges_and_vertices_have_no_cracks_with_the_watertight_and_float64_tests(device, name):
    """On every walk, from near (2 box diagonals) and from 1e4 scene sizes away, where float32
    Moller-Trumbore lets some rays through (counted, not asserted: it is the paper's test)."""
    mesh = load_scene(name).mesh
    grid = build_grid(device, mesh, "compressed").grid
    for distance in (2.0, 1e4):
        rays, kinds = crack_rays(mesh, directions=1, seed=7, distance=distance)
        for intersect in ("watertight", "mt64"):
            for w, (walk, packet, cull) in WALKS.items():
                tr = GridTracer(
                    device,
                    mesh,
                    grid,
                    TraceOptions(intersect=intersect, traversal=walk, packet=packet, cull=cull),
                    guard=True,
                )
                h = tr.trace(rays)
                assert tr.check_guards() == {}
                assert miss_shares(h.prim, kinds) == {"all": 0.0, "vertex": 0.0, "edge": 0.0, "near": 0.0}, (
                    intersect,
                    w,
                    distance,
                )


@pytest.mark.parametrize(
    "name", ["needles_slivers", "zero_area", "flat_plane", "cell_plane_triangles", "single_triangle"]
)
def test_degenerate_sliver_flat_and_plane_aligned_triangles(device, name):
    scene = load_scene(name)
    mesh = scene.mesh
    rays, _ = camera_rays(scene.camera, 96, 96)
    rng = np.random.default_rng(9)
    lo, hi = mesh.bounds
    m = 4000
    ext = np.maximum(hi - lo, 1e-3)
    o = ((lo + hi) / 2 + rng.uniform(-1, 1, (m, 3)) * ext).astype(np.float32)
    d = rng.normal(size=(m, 3)).astype(np.float32)
    d[: m // 4, 1] = 0.0  # parallel to the flat plane
    both = Rays.checked(np.vstack([rays.origins, o]), np.vstack([rays.directions, d]))
    for overlap in ("exact", "bbox"):
        check_case(device, mesh, both, overlap=overlap)


@pytest.mark.parametrize("name", ["offset_1e6", "scaled_1e-6", "teapot_stadium"])
def test_offset_scaled_and_teapot_in_a_stadium(device, name):
    scene = load_scene(name)
    rays, _ = camera_rays(scene.camera, 128, 128)
    hits = check_case(device, scene.mesh, rays)
    assert (hits[("mt", "dda")].prim >= 0).mean() > 0.05


def test_nan_and_infinite_rays_miss(device):
    mesh = soup(6)
    o = np.zeros((8, 3), np.float32)
    d = np.ones((8, 3), np.float32)
    o[0, 0] = np.nan
    d[1, 1] = np.nan
    o[2, 2] = np.inf
    d[3, 0] = -np.inf
    d[4] = 0  # no direction at all
    tmin = np.zeros(8, np.float32)
    tmax = np.full(8, np.inf, np.float32)
    tmin[5] = np.nan
    tmax[6] = np.nan
    tmin[7], tmax[7] = np.inf, np.inf
    rays = Rays.checked(o, d, tmin, tmax)
    for h in trace_all(device, mesh, rays).values():
        assert h.prim.tolist() == [-1] * 8
    assert EmbreeOracle(mesh).trace(rays).prim.tolist() == [-1] * 8


def test_long_walk_across_a_large_grid(device):
    """Corner-to-corner rays through thai_statue at 1/20 scale (500 K triangles; the full 10 M
    builds too slowly for the default suite): hundreds of cells per ray, where the incremental
    DDA's error accumulates most."""
    scene = load_scene("thai_statue", scale=0.05)
    mesh = scene.mesh
    grid = build_grid(device, mesh, "compressed").grid
    g = grid.geometry
    rng = np.random.default_rng(11)
    m = 4000
    corner = np.where(rng.random((m, 3)) < 0.5, g.lo, g.hi)
    far = g.lo + g.hi - corner
    keep = rng.integers(0, 3, m)  # half the rays walk a face diagonal of the box, mostly empty cells
    half = np.arange(m) < m // 2
    far[half, keep[half]] = corner[half, keep[half]]
    o = (corner + rng.normal(scale=1e-3, size=(m, 3)) * (g.hi - g.lo)).astype(np.float32)
    d = (far - o + rng.normal(scale=0.02, size=(m, 3)) * (g.hi - g.lo)).astype(np.float32)
    rays = Rays.checked(o, d)
    hits = trace_all(device, mesh, rays, grid)
    ref = hits[("mt64", "robust")]
    diag = float(np.linalg.norm(g.hi.astype(np.float64) - g.lo))
    assert ref.cells.max() > max(g.res)
    for h in hits.values():
        compare(h, ref, diag)
    compare(EmbreeOracle(mesh).trace(rays, 2), ref, diag)
