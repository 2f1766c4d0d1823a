"""Run lists (harness.grids.runs, trace option lists="runs"): the device stages equal the numpy
reference bit for bit, and every walk and test reads the same ids from them as from the plain
lists, so hits and counters are the same, on random, clustered and hard-case scenes, on the
compressed and rank grids."""

import dataclasses

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.grids.layouts import layout_of
from harness.grids.rank import build_rank
from harness.grids.resolution import grid_geometry
from harness.grids.runs import id_bits, run_lists, run_lists_on_device
from harness.options import WALKS, TraceOptions
from harness.scenes import load_scene
from harness.scenes.mesh import Mesh
from harness.trace.tracer import GridTracer
from tests.conftest import walk_pairs
from tests.test_trace import random_soup, reference_grids
from tests.test_trace_variants import FIELDS, aimed_rays, clustered_soup

HARD = ("watertight_sphere", "teapot_stadium", "needles_slivers", "cell_plane_triangles")


def ordered_soup(seed, n=800):
    """A random soup renumbered along x, so that neighbouring triangles have neighbouring ids and
    the lists hold runs longer than one (a scan's mesh order)."""
    m = random_soup(seed, n)
    tris = m.triangle_vertices()
    tris = tris[np.argsort(tris.mean(axis=1)[:, 0], kind="stable")]
    return Mesh.checked(f"ordered{seed}", tris.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def stacked(n=20000):
    """One small triangle n times over (a cell with n references, issue 26's case) and a strip of
    small ones along the diagonal of the unit cube."""
    tri = np.array([[0.0, 0.0, 0.0], [0.002, 0.0, 0.0], [0.0, 0.002, 0.0]])
    strip = tri[None] + np.linspace(0.0, 1.0, 40)[:, None, None]
    t = np.concatenate([np.repeat(tri[None], n, axis=0), strip])
    return Mesh.checked("stacked", t.reshape(-1, 3), np.arange(3 * len(t)).reshape(-1, 3))


def scenes():
    out = [random_soup(2, 800), clustered_soup(4, 800), ordered_soup(5)]
    return out + [load_scene(name).mesh for name in HARD]


@pytest.fixture(scope="module")
def all_cases():
    return [(m, aimed_rays(m, 7, 2001)) for m in scenes()]


@pytest.fixture(scope="module")
def cases(all_cases):
    """make test's: a random soup and a hard case; the slow tests take every scene."""
    return [all_cases[0], all_cases[3]]


_GRIDS: dict = {}


def grids(mesh):
    """The mesh's numpy compressed and rank grids, built once per module (every test reads them)."""
    if mesh.name not in _GRIDS:
        geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        _GRIDS[mesh.name] = {
            "compressed": reference_grids(mesh, geom)["compressed"],
            "rank": build_rank(geom, mesh.triangle_vertices()),
        }
    return _GRIDS[mesh.name]


def starts_of(grid):
    layout = layout_of(grid)
    return layout.device_arrays(grid)[layout.list_starts_arg]


def test_reference_runs_hold_each_list_sorted():
    rng = np.random.default_rng(3)
    counts = rng.integers(0, 12, 300)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    L = np.concatenate([rng.permutation(rng.integers(0, 60) + np.arange(c)) for c in counts]).astype(np.uint32)
    L[::7] = rng.integers(0, 100, len(L[::7]))  # break some runs, repeat some ids
    runs = run_lists(starts, L, id_bits(200))
    assert runs.starts[-1] == len(runs.words) < len(L)
    for i, got in enumerate(runs.lists()):
        assert np.array_equal(got, np.sort(L[starts[i] : starts[i + 1]]))
    # a word holds at most 2^(32 - bits) ids: 10 consecutive ids in 2-id words at 31 bits
    split = run_lists(np.array([0, 10], np.uint32), np.arange(10, dtype=np.uint32)[::-1].copy(), 31)
    assert np.array_equal(split.words, (np.arange(0, 10, 2) | (1 << 31)).astype(np.uint32))
    assert np.array_equal(split.lists()[0], np.arange(10))


def test_id_bits():
    assert [id_bits(n) for n in (1, 2, 3, 1024, 2**20, 2**20 + 1, 2**24 + 1)] == [20, 20, 20, 20, 20, 21, 25]
    with pytest.raises(GridbenchError, match="run lists"):
        id_bits(2**31 + 1)


def _device_runs(device, starts, L, bits):
    dev_starts, dev_L = device.buffer(np.asarray(starts, np.uint32)), device.buffer(np.asarray(L, np.uint32))
    made = run_lists_on_device(device, dev_starts, len(starts) - 1, dev_L, bits)
    assert set(made.seconds) == {"sort_lists", "count_runs", "scan_runs", "write_runs"}
    assert np.array_equal(device.read(dev_L, len(L)), L)  # the plain lists stay as they were
    return device.read(made.starts, len(starts)), device.read(made.words, made.nwords)


def test_device_runs_equal_the_reference(device):
    # long lists: the ordered soup's runs, the stacked case's one cell of 20,000 references
    for mesh in [*(m for m in scenes()[::2] if m.name != "teapot_stadium"), stacked()]:
        bits = id_bits(mesh.n_triangles)
        for grid in grids(mesh).values():
            starts = starts_of(grid)
            L = grid.L.copy()
            np.random.default_rng(1).shuffle(L)  # another order inside and across the lists
            for lists in (grid.L, L):
                ref = run_lists(starts, lists, bits) if lists is grid.L else None
                got = _device_runs(device, starts, lists, bits)
                if ref is not None:
                    assert np.array_equal(got[0], ref.starts) and np.array_equal(got[1], ref.words), mesh.name
    # splits: runs of up to 4 ids at 30 id bits, on a cell of the stacked case's size and a long run
    L = np.concatenate([np.full(5000, 7), np.arange(9000)[::-1], np.arange(3, 40)]).astype(np.uint32)
    starts = np.array([0, 5000, 14000, len(L)], np.uint32)
    ref = run_lists(starts, L, 30)
    got = _device_runs(device, starts, L, 30)
    assert np.array_equal(got[0], ref.starts) and np.array_equal(got[1], ref.words)
    assert ref.starts[2] - ref.starts[1] == 9000 // 4


def _compare(device, grid, mesh, rays, options):
    plain = GridTracer(device, mesh, grid, options).trace(rays)
    runs = GridTracer(device, mesh, grid, dataclasses.replace(options, lists="runs")).trace(rays)
    bad = [f for f in FIELDS if not np.array_equal(getattr(plain, f), getattr(runs, f))]
    assert not bad, (mesh.name, grid.layout, options, bad)


RUN_WALKS = [w for w in WALKS if not w.endswith("+boxes")]  # the boxes cull reads plain lists only
PAIRS = [("mt", "packet"), ("mt", "slices16")]  # make test's; every other pair in make test-all


@pytest.mark.parametrize("intersect,walk", walk_pairs(PAIRS, RUN_WALKS))
def test_runs_equal_plain_lists_on_every_walk_and_test(device, request, intersect, walk):
    if intersect == "mt64" and not device.has_fp64:
        pytest.skip("no cl_khr_fp64")
    options = TraceOptions.walk(walk, intersect)
    slow = (intersect, walk) not in PAIRS
    for mesh, rays in request.getfixturevalue("all_cases" if slow else "cases"):
        for layout, grid in grids(mesh).items():
            if slow or walk == "packet" or layout == "rank":  # make test: both layouts on one walk
                _compare(device, grid, mesh, rays, options)


@pytest.mark.parametrize(
    "options",
    [
        TraceOptions(skip=4, triangles="indexed"),
        TraceOptions("mt", "slices", 8, skip=4, cull="bins"),  # the binned references' word flags
        pytest.param(TraceOptions("watertight", "slices", 8, skip=4), marks=pytest.mark.slow),
        pytest.param(TraceOptions(skip=2, packet=1), marks=pytest.mark.slow),
    ],
)
def test_runs_equal_plain_lists_with_skipping(device, request, options):
    slow = (options.traversal == "slices" and options.cull != "bins") or options.packet == 1
    for mesh, rays in request.getfixturevalue("all_cases" if slow else "cases"):
        for layout, grid in grids(mesh).items():
            if slow or layout == "compressed":  # make test: one layout, both in make test-all
                _compare(device, grid, mesh, rays, options)


def test_runs_shading_equals_plain(device):
    """The any-hit walk of shadow rays reads the lists through the same function: the same frame."""
    from harness.trace.shading import Renderer

    scene = load_scene("watertight_sphere")
    grid = grids(scene.mesh)["rank"]
    frames = [
        Renderer(device, scene.mesh, grid, scene.camera, scene.light, ("shadows",), 32, options=TraceOptions(lists=f))
        .render()
        .rgba
        for f in ("plain", "runs")
    ]
    assert np.array_equal(frames[0], frames[1])


def test_runs_are_refused_where_no_walk_reads_them(device):
    with pytest.raises(GridbenchError, match=r"boxes cull .* use cull bounds or bins"):
        TraceOptions(traversal="slices", packet=8, cull="boxes", lists="runs")
    assert TraceOptions(traversal="slices", packet=8, cull="bins", lists="runs").defines(False)["TR_REFBINS"]
    with pytest.raises(GridbenchError, match="list form"):
        TraceOptions(lists="deltas")
    mesh = random_soup(1, 100)
    with pytest.raises(GridbenchError, match="no run lists"):
        GridTracer(device, mesh, reference_grids(mesh)["uncompressed"], TraceOptions(lists="runs"))


def test_runs_footprint_counts_the_run_words(device):
    """The tracer binds the word starts and the run words, and its footprint counts those buffers."""
    import pyopencl as cl

    mesh = ordered_soup(6, 600)
    grid = grids(mesh)["rank"]
    tracer = GridTracer(device, mesh, grid, TraceOptions("mt", "slices", 8, skip=4, lists="runs"))
    bound = [a for a in tracer.grid_args() if isinstance(a, cl.Buffer)]
    held = tracer.device_buffers()
    assert sorted(map(id, bound)) == sorted(map(id, held.values()))
    ref = run_lists(grid.C, grid.L, id_bits(mesh.n_triangles))
    fp = tracer.footprint()
    assert fp == {k: b.get_info(cl.mem_info.SIZE) for k, b in held.items()}
    assert fp["L"] == ref.words.nbytes < grid.L.nbytes and fp["C"] == grid.C.nbytes
    assert np.array_equal(device.read(held["C"], len(grid.C)), ref.starts)
