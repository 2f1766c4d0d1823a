"""The two-level grid's DDA packet (kernels/packet_two_level.h): 8 rays per work-item in float8 lanes,
each lane the two-level one-ray walk (kernels/walk_two_level.h, tl_trace_one) operation for
operation.

Held to that walk bit for bit, hits and all four counters (cells, tests, leaf cells, entries), on
random and clustered triangles with rays of every kind, coherent bundles and incoherent opposite
pairs, on the hard cases and on a small stand-in's camera rays; every ray count here is not a
multiple of 8, so the last packet has idle lanes, and guard words around the outputs stay intact.
Two walks, each a pair of programs compiled once for the whole file (`WALKS`: dda and robust with
mt, programs the other two-level tests compile too, but for robust's one-ray walk); make test-all
adds mt64 and watertight.
"""

import numpy as np
import pytest

from harness.cl import TUNINGS
from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.layouts import layout_of
from harness.options import TraceOptions
from harness.scenes import HARD_CASES, load_scene
from harness.trace.rays import Rays, camera_rays
from harness.trace.tracer import GridTracer
from tests.test_trace import random_soup as independent_triangles
from tests.test_trace_variants import FIELDS, aimed_rays, bundled_rays, clustered_soup, opposite_ray_pairs

# (intersection, traversal): the paper's walk and the robust one (the top grid's crossings recomputed);
# make test-all adds the float64 and watertight tests on the random and clustered triangles (their t
# and shear on lanes are the one-level packet's, tests/test_trace_variants.py)
WALKS = (("mt", "dda"), ("mt", "robust"))
MORE_WALKS = tuple(pytest.param(w, marks=pytest.mark.slow) for w in (("mt64", "robust"), ("watertight", "dda")))


def _joined(*parts: Rays) -> Rays:
    return Rays.checked(
        np.vstack([r.origins for r in parts]),
        np.vstack([r.directions for r in parts]),
        np.concatenate([r.tmin for r in parts]),
        np.concatenate([r.tmax for r in parts]),
    )


@pytest.fixture(scope="module")
def walks(device):
    """trace(mesh, grid, rays, walk) -> (one-ray hits, packet hits), the packet with guard words
    checked; both tracers share the grid's device buffers."""

    def trace(mesh, grid, rays, walk):
        if walk[0] == "mt64" and not device.has_fp64:
            pytest.skip("no cl_khr_fp64")
        buffers: dict = {}
        one = GridTracer(device, mesh, grid, TraceOptions(*walk, packet=1), shared=buffers)
        eight = GridTracer(device, mesh, grid, TraceOptions(*walk, packet=8), shared=buffers, guard=True)
        assert (one.options.packet, eight.options.packet) == (1, 8) and eight.defines["TR_PACKET"] == 8
        got = eight.trace(rays)
        assert eight.check_guards() == {}
        return one.trace(rays), got

    return trace


def _assert_same(one, eight, what):
    differ = {f: int((getattr(one, f) != getattr(eight, f)).sum()) for f in FIELDS}
    assert not any(differ.values()), (what, differ)


@pytest.mark.parametrize("walk", WALKS + MORE_WALKS)
def test_random_and_clustered_triangles(device, walks, walk):
    """Rays of every kind (inside and outside the box, axis-parallel, 0 and -0.0 components, t
    ranges, NaN) and coherent bundles of 8 on independent and on clustered triangles."""
    for mesh in (independent_triangles(0), clustered_soup(7)):
        rays = _joined(aimed_rays(mesh, 11, 3001), bundled_rays(mesh, 12, packets=1000))
        assert rays.n % 8 != 0
        grid = build_grid(device, mesh, "two_level").grid
        one, eight = walks(mesh, grid, rays, walk)
        assert (one.prim >= 0).mean() > 0.3 and one.leaf_cells.sum() > 0 and one.tests.sum() > 0
        assert (one.top_cells > 0).mean() > 0.5 and (one.leaf_cells <= one.cells).all()
        _assert_same(one, eight, (mesh.name, walk))


@pytest.mark.parametrize("walk", WALKS)
def test_incoherent_rays(device, walks, walk):
    """Opposite pairs from points inside the box (a packet's lanes walk apart in every direction),
    an eighth parallel to x and an eighth with a zero x, some -0.0."""
    mesh = independent_triangles(2)
    rays = opposite_ray_pairs(mesh, 3001)
    grid = build_grid(device, mesh, "two_level").grid
    one, eight = walks(mesh, grid, rays, walk)
    assert (one.prim >= 0).mean() > 0.3
    _assert_same(one, eight, walk)


@pytest.mark.parametrize("walk", WALKS)
def test_the_hard_cases(device, walks, walk):
    """Each hard case's camera rays, coherent bundles and rays of every kind."""
    for name in HARD_CASES:
        scene = load_scene(name)
        mesh = scene.mesh
        cam, _ = camera_rays(scene.camera, 40, 40)
        rays = _joined(cam, aimed_rays(mesh, 5, 1001), bundled_rays(mesh, 6, packets=300))
        grid = build_grid(device, mesh, "two_level").grid
        one, eight = walks(mesh, grid, rays, walk)
        assert (one.prim >= 0).any(), name
        _assert_same(one, eight, (name, walk))


def test_a_small_stand_in_with_its_camera(device, walks):
    """Lucy's primary rays (tile order, so a packet is a 4 x 2 pixel block), 100 x 99 of them."""
    scene = load_scene("lucy", scale=0.002)
    rays, _ = camera_rays(scene.camera, 100, 99)
    assert rays.n % 8 != 0
    grid = build_grid(device, scene.mesh, "two_level").grid
    one, eight = walks(scene.mesh, grid, rays, WALKS[0])
    assert (one.prim >= 0).mean() > 0.2 and one.leaf_cells.mean() > 1
    _assert_same(one, eight, "lucy")


def test_the_device_default_and_what_the_layout_refuses(device):
    """A DDA walk without a packet named gets the device's, as on the one-level grids (8 lanes on
    PoCL); the packet, like the one-ray walk, has no skipping, boxed cull (which no DDA walk takes)
    or effects."""
    mesh = independent_triangles(0, n=200)
    grid = build_grid(device, mesh, "two_level").grid
    for traversal in ("dda", "robust"):  # what GridTracer resolves, without compiling the program
        options = layout_of(grid).trace_options(TraceOptions("mt", traversal), {}).on_device(device)
        assert options.packet == device.tuning.dda_packet, traversal
    assert TUNINGS["pocl-cpu"].dda_packet == 8
    with pytest.raises(GridbenchError, match="without skipping or effects: not skip 4"):
        GridTracer(device, mesh, grid, TraceOptions(packet=8, skip=4))
    with pytest.raises(GridbenchError, match="cull 'boxes' is the slice walk's"):
        TraceOptions(packet=8, cull="boxes")
    with pytest.raises(GridbenchError, match="without skipping or effects: not EFFECT_SHADOWS"):
        GridTracer(device, mesh, grid, TraceOptions(packet=8), defines={"EFFECT_SHADOWS": True})
