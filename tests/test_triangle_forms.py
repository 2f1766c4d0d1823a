"""The indexed triangles (TR_INDEXED: the mesh's own index and vertex arrays on the device) against
the flat ones: every walk and intersection test reads the same corners, so hits and counters are
bit for bit the same, on random, clustered and hard-case scenes."""

import numpy as np
import pytest

from harness.grids.layouts import layout_of
from harness.grids.rank import build_rank
from harness.grids.resolution import grid_geometry
from harness.options import WALKS, TraceOptions
from harness.scenes import load_scene
from harness.trace import tracer
from harness.trace.tracer import GridTracer, flat_triangles, indexed_triangles
from tests.conftest import walk_pairs
from tests.test_trace import random_rays, random_soup, reference_grids
from tests.test_trace_variants import FIELDS, aimed_rays, clustered_soup

HARD = ("watertight_sphere", "teapot_stadium", "offset_1e6", "needles_slivers")  # shared vertices, far and thin


def scenes():
    """(mesh, rays) of a random soup, a clustered one and hard cases whose vertices are shared."""
    out = [(random_soup(2, 800), None), (clustered_soup(4, 800), None)]
    out += [(load_scene(name).mesh, None) for name in HARD]
    return [(m, aimed_rays(m, 7, 3001) if r is None else r) for m, r in out]


@pytest.fixture(scope="module")
def all_cases():
    return scenes()


@pytest.fixture(scope="module")
def cases(all_cases):
    """make test's: the random soup and a closed mesh with shared vertices; the slow tests take all."""
    return [all_cases[0], all_cases[2]]


def test_indexed_buffer_holds_the_mesh_arrays():
    """The layout kernels/trace_grid.h documents, and the same corners as the flat array."""
    mesh = load_scene("watertight_sphere").mesh
    buf = indexed_triangles(mesh).view(np.uint32)
    n, nv = mesh.n_triangles, mesh.n_vertices
    assert buf[0] == 1 + 3 * n and len(buf) == 1 + 3 * n + 3 * nv
    ids = buf[1 : 1 + 3 * n].reshape(-1, 3)
    verts = buf[buf[0] :].view(np.float32).reshape(-1, 3)
    corners = flat_triangles(mesh).reshape(-1, 3, 4)[:, :, :3]
    assert np.array_equal(verts[ids].view(np.uint32), corners.view(np.uint32))


@pytest.mark.parametrize("form", ["flat", "indexed"])
def test_upload_in_chunks_gives_the_whole_array(device, monkeypatch, form):
    """`triangle_buffer` copies a chunk at a time (7 triangles here, so the last chunk is short
    and the vertices span chunks of their own): the device holds exactly the one-shot array."""
    mesh = load_scene("watertight_sphere").mesh
    whole = (indexed_triangles if form == "indexed" else flat_triangles)(mesh).view(np.uint32)
    monkeypatch.setattr(tracer, "TRIANGLE_CHUNK", 7)
    buf = tracer.triangle_buffer(device, mesh, form)
    assert buf.size == whole.nbytes
    assert np.array_equal(device.read(buf, len(whole), np.uint32), whole)


def _compare(device, grid, mesh, rays, options):
    import dataclasses

    flat = GridTracer(device, mesh, grid, options).trace(rays)
    indexed = GridTracer(device, mesh, grid, dataclasses.replace(options, triangles="indexed")).trace(rays)
    bad = [f for f in FIELDS if not np.array_equal(getattr(flat, f), getattr(indexed, f))]
    assert not bad, (mesh.name, grid.layout, options, bad)


# the DDA packet and the boxed slice walk in make test (their programs are the slow part: two
# compiles a pair), every other walk x test pair, on every scene, in make test-all
PAIRS = [("mt", "packet"), ("watertight", "slices16+boxes")]


@pytest.mark.parametrize("intersect,walk", walk_pairs(PAIRS, WALKS))
def test_indexed_equals_flat_on_every_walk_and_test(device, request, intersect, walk):
    if intersect == "mt64" and not device.has_fp64:
        pytest.skip("no cl_khr_fp64")
    options = TraceOptions.walk(walk, intersect)
    for mesh, rays in request.getfixturevalue("cases" if (intersect, walk) in PAIRS else "all_cases"):
        grid = reference_grids(mesh)["compressed"]
        _compare(device, grid, mesh, rays, options)


@pytest.mark.slow
def test_indexed_equals_flat_with_skipping_on_the_rank_grid_and_two_level_grid(device, all_cases):
    for mesh, rays in all_cases[:3]:
        geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        rank = build_rank(geom, mesh.triangle_vertices())
        _compare(device, rank, mesh, rays, TraceOptions(skip=4))
        _compare(device, rank, mesh, rays, TraceOptions(traversal="slices", packet=8, skip=4, cull="boxes"))
        two = layout_of("two_level").reference(
            layout_of("two_level").geometry(mesh.vertices, mesh.n_triangles, 5.0), mesh.triangle_vertices(), "bbox", ""
        )
        _compare(device, two, mesh, rays, TraceOptions())
        _compare(device, two, mesh, rays, TraceOptions(traversal="slices", packet=8))


def test_indexed_shading_equals_flat(device):
    """The shading kernels read the corners through the same loader: identical frames."""
    from harness.trace.shading import Renderer

    scene = load_scene("watertight_sphere")
    grid = reference_grids(scene.mesh)["compressed"]

    def opts(form):
        return TraceOptions(triangles=form)

    frames = [
        Renderer(
            device, scene.mesh, grid, scene.camera, scene.light, ("shadows",), 32, options=TraceOptions(triangles=f)
        )
        .render()
        .rgba
        for f in ("flat", "indexed")
    ]
    assert np.array_equal(frames[0], frames[1])


@pytest.mark.slow
def test_random_rays_on_indexed_triangles(device):
    """Rays of every kind (NaN, zero direction, t ranges) on the indexed soup, the default walk."""
    mesh = random_soup(9, 500)
    _compare(device, reference_grids(mesh)["uncompressed"], mesh, random_rays(mesh, 3, 4000), TraceOptions())
