"""Hits that do not depend on the run: equal t resolves to the smaller triangle id on every walk and
layout, so the order of a cell's references (INSERTINDICES's atomics: it changes from build to
build) never shows in the output. The mesh is a soup of exact duplicates under shuffled ids, so
every hit is a tie of two or three triangles at bit-equal t."""

import dataclasses

import numpy as np
import pytest

from harness.cl import Device
from harness.cli import main
from harness.options import TraceOptions
from harness.scenes.camera import Camera
from harness.scenes.mesh import Mesh
from harness.trace.rays import Rays, camera_rays
from harness.trace.tracer import GridTracer
from tests.test_trace import reference_grids

HIT_FIELDS = ("t", "prim", "u", "v")
# walk: (traversal, packet, cull) as `harness trace` takes them
WALKS = {
    "dda": ("dda", None, None),
    "robust": ("robust", None, None),
    "slices8": ("slices", 8, "bounds"),
    "slices16+boxes": ("slices", 16, "boxes"),
}
LAYOUTS = ("compressed", "uncompressed", "compact", "rank")


def tie_soup(seed=0, n=400):
    """(mesh, smallest id of each triangle's duplicate group): n triangles, each present 1-3 times."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (n, 1, 3))
    tri = c + rng.normal(scale=0.12, size=(n, 3, 3))
    copies = rng.integers(1, 4, n)
    group = np.repeat(np.arange(n), copies)
    perm = rng.permutation(len(group))  # ids of a group's copies are scattered
    group = group[perm]
    verts = tri[group].reshape(-1, 3)
    mesh = Mesh.checked("ties", verts, np.arange(len(verts)).reshape(-1, 3))
    first = np.full(n, len(group))
    np.minimum.at(first, group, np.arange(len(group)))
    return mesh, first[group]


def tie_rays(mesh, size=48):
    """A camera frame's rays in tile order (coherent packets for the slice walk) and scattered ones."""
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    cam = Camera(tuple(centre + np.array([0.3, 0.4, 3.2]) * (hi - lo).max()), tuple(centre))
    r, _ = camera_rays(cam, size, size)
    rng = np.random.default_rng(1)
    m = 2000
    o = centre + rng.uniform(-1.5, 1.5, (m, 3)) * (hi - lo)
    tgt = mesh.triangle_vertices()[rng.integers(0, mesh.n_triangles, m)].mean(axis=1)
    return Rays.checked(
        np.vstack([r.origins, o]).astype(np.float32), np.vstack([r.directions, tgt - o]).astype(np.float32)
    )


def shuffled_cells(grid, seed):
    """The compressed grid with each cell's references (L[H[s] : H[s + 1]]) in a random order."""
    L = np.array(grid.L, copy=True)
    rng = np.random.default_rng(seed)
    for b, e in zip(grid.H[:-1].astype(np.int64), grid.H[1:].astype(np.int64), strict=False):
        if e - b > 1:
            L[b:e] = L[b:e][rng.permutation(e - b)]
    return dataclasses.replace(grid, L=L)


@pytest.fixture(scope="module")
def device():
    return Device()


@pytest.fixture(scope="module")
def ties():
    mesh, first = tie_soup()
    return mesh, first, tie_rays(mesh)


def _check_smallest(h, first):
    hit = h.prim >= 0
    assert hit.mean() > 0.2
    np.testing.assert_array_equal(h.prim[hit], first[h.prim[hit]])


def test_ties_go_to_the_smallest_id_whatever_the_order_of_a_cell(device, ties):
    """Every walk: a hit is its duplicate group's smallest id, and the compressed grid with each cell's
    references shuffled gives the same hits bit for bit."""
    mesh, first, rays = ties
    grid = reference_grids(mesh)["compressed"]
    shuffled = shuffled_cells(grid, 3)
    assert not np.array_equal(shuffled.L, grid.L)
    for name, (walk, packet, cull) in WALKS.items():
        for intersect in ("mt", "watertight", "mt64") if name == "slices8" else ("mt",):
            options = TraceOptions(intersect, walk, packet, cull=cull or "bounds")
            a = GridTracer(device, mesh, grid, options).trace(rays)
            b = GridTracer(device, mesh, shuffled, options).trace(rays)
            _check_smallest(a, first)
            for f in HIT_FIELDS:
                assert np.array_equal(getattr(a, f), getattr(b, f)), (name, intersect, f)


def _cli_trace(tmp_path, mesh_path, rays_path, layout, walk, tag):
    traversal, packet, cull = WALKS[walk]
    out = tmp_path / f"{tag}-{layout}-{walk}.npz"
    argv = [
        "trace",
        "--scene",
        str(mesh_path),
        "--rays",
        str(rays_path),
        "--out",
        str(out),
        "--layout",
        layout,
        "--traversal",
        traversal,
    ]
    argv += ["--packet", str(packet)] if packet else []
    argv += ["--cull", cull] if cull else []
    assert main(argv) == 0
    with np.load(out) as z:
        return {f: z[f].copy() for f in HIT_FIELDS}


def _write_inputs(tmp_path, mesh, rays):
    import trimesh

    mesh_path = tmp_path / "ties.ply"
    trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(mesh_path)
    rays_path = tmp_path / "rays.npz"
    np.savez(rays_path, origins=rays.origins, directions=rays.directions)
    return mesh_path, rays_path


def _twice_equal(tmp_path, ties, layouts, walks):
    mesh, first, rays = ties
    mesh_path, rays_path = _write_inputs(tmp_path, mesh, rays)
    for walk in walks:
        per_layout = {}
        for layout in layouts:
            a = _cli_trace(tmp_path, mesh_path, rays_path, layout, walk, "a")
            b = _cli_trace(tmp_path, mesh_path, rays_path, layout, walk, "b")
            for f in HIT_FIELDS:
                assert np.array_equal(a[f], b[f]), (layout, walk, f)
            hit = a["prim"] >= 0
            np.testing.assert_array_equal(a["prim"][hit], first[a["prim"][hit]])
            per_layout[layout] = a
        ref = per_layout[layouts[0]]
        for layout, h in per_layout.items():
            for f in HIT_FIELDS:
                assert np.array_equal(h[f], ref[f]), (layout, walk, f)


def test_harness_trace_twice_gives_the_same_hits(tmp_path, ties):
    """`harness trace` run twice on the same mesh file and rays: the same hits bit for bit (the
    OpenCL build's reference order may differ), here on the compressed and rank layouts and the
    DDA and 8-ray slice walks; test_harness_trace_twice_on_every_layout_and_walk does them all."""
    _twice_equal(tmp_path, ties, ("compressed", "rank"), ("dda", "slices8"))


@pytest.mark.slow
def test_harness_trace_twice_on_every_layout_and_walk(tmp_path, ties):
    _twice_equal(tmp_path, ties, LAYOUTS, tuple(WALKS))
