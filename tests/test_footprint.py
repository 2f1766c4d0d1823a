"""The device footprint of a traced variant: the render rows count exactly the buffers the tracer holds."""

import numpy as np
import pyopencl as cl
import pytest

from harness.experiments.frames import footprint_rows
from harness.grids.rank import build_rank
from harness.grids.resolution import grid_geometry
from harness.options import TraceOptions
from harness.trace.tracer import GridTracer
from tests.test_trace import random_soup, reference_grids


def bound_buffers(tracer):
    """The cl.Buffer arguments the tracer binds to its trace kernel after the rays (grid_args)."""
    return [a for a in tracer.grid_args() if isinstance(a, cl.Buffer)]


def grids(mesh):
    out = reference_grids(mesh)
    out["rank"] = build_rank(grid_geometry(mesh.vertices, mesh.n_triangles), mesh.triangle_vertices())
    return out


@pytest.mark.parametrize(
    "layout,options",
    [
        ("compressed", TraceOptions()),
        ("uncompressed", TraceOptions()),
        ("rank", TraceOptions("mt", "slices", 8, skip=4, cull="boxes")),
        ("rank", TraceOptions("mt", "slices", 8, skip=4, cull="bins", lists="runs")),
    ],
)
def test_footprint_is_the_bound_buffers(device, layout, options):
    mesh = random_soup(5, 600)
    grid = grids(mesh)[layout]
    shared: dict = {}
    tracer = GridTracer(device, mesh, grid, options, shared=shared)
    bound = bound_buffers(tracer)
    held = tracer.device_buffers()
    # every buffer the kernel reads is counted once, and nothing else is
    assert sorted(map(id, bound)) == sorted(map(id, held.values()))
    fp = tracer.footprint()
    assert fp == {k: b.get_info(cl.mem_info.SIZE) for k, b in held.items()}
    assert sum(fp.values()) == sum(b.get_info(cl.mem_info.SIZE) for b in bound)
    # a second tracer of the same grid shares the buffers and still counts them all
    again = GridTracer(device, mesh, grid, options, shared=shared)
    assert all(a is b for a, b in zip(bound_buffers(again), bound, strict=True))
    assert again.footprint() == fp
    rows = {r["metric"]: r["value"] for r in footprint_rows("s", layout, fp, mesh.n_triangles)}
    assert rows["bytes_device_total"] == sum(b.get_info(cl.mem_info.SIZE) for b in bound)
    assert rows["bytes_device_per_triangle"] == rows["bytes_device_total"] / mesh.n_triangles
    if options.lists == "plain":
        assert rows["bytes_device_L"] == grid.L.nbytes
    if options.cull == "boxes":  # the boxed copy of L: 8 B a reference
        assert rows["bytes_device_ref_boxes"] == 8 * len(grid.L)
    if options.cull == "bins":  # a header word, the plain starts (run lists), 2 B a reference
        assert rows["bytes_device_ref_boxes"] == 4 * (1 + len(grid.C)) + 2 * len(grid.L)
    form = options.triangles
    per_triangle = 48 if form == "flat" else 12 + 12 * len(mesh.vertices) / mesh.n_triangles
    assert np.isclose(rows[f"bytes_device_triangles_{form}"], per_triangle * mesh.n_triangles, atol=4)
