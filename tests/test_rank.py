"""The rank layout (no FILLOFFSETS) held to the compressed layout's invariants.

Same seeded scenes as tests/test_grids.py: D equal to the numpy reference bit for bit; per-cell
triangle sets equal to the reference and to the compressed grid; every point sampled on a
triangle lies in a cell listing it; R is the exclusive prefix count of D per block; the dense
indices of the non-empty cells are a bijection onto 0 .. nonEmpty - 1; C[nonEmpty] == NL; memory
accounting equals the allocations; and the tracer's hits through rank equal the compressed
layout's bit for bit.
"""

import numpy as np
import pytest

from harness.grids.build import build_grid
from harness.grids.cell_lists import build_reference_lists
from harness.grids.layouts import export_npz
from harness.grids.memory import grid_bytes, layout_bytes
from harness.grids.rank import RankGrid, block_prefix_counts, build_rank, build_rank_on_device
from harness.grids.resolution import grid_geometry
from harness.grids.stages import BuildState, DeviceMesh
from harness.options import ALL_LAYOUTS, LAYOUTS, VARIANT_LAYOUTS
from harness.trace.tracer import GridTracer
from tests.conftest import assert_sampled_points_listed
from tests.test_grids import SCENES


@pytest.fixture(scope="module")
def builds(device):
    out = {}
    for mesh in SCENES:
        geom = grid_geometry(mesh.vertices, mesh.n_triangles)
        for overlap in ("exact", "bbox"):
            grids = {
                layout: build_grid(device, mesh, layout, overlap=overlap).grid for layout in ("compressed", "rank")
            }
            out[mesh.name, overlap] = (mesh, geom, grids)
    return out


def test_layout_lists():
    assert LAYOUTS == ("compressed", "uncompressed", "compact")  # the paper's, unchanged
    assert "rank" in VARIANT_LAYOUTS and ALL_LAYOUTS == LAYOUTS + VARIANT_LAYOUTS


@pytest.mark.parametrize("overlap", ["exact", "bbox"])
def test_rank_equals_numpy_reference_and_compressed(builds, overlap):
    for mesh in SCENES:
        _, geom, grids = builds[mesh.name, overlap]
        got, comp = grids["rank"], grids["compressed"]
        expect = build_rank(geom, mesh.triangle_vertices(), overlap)
        assert np.array_equal(got.D, expect.D) and np.array_equal(got.D, comp.D), mesh.name
        assert np.array_equal(got.R, expect.R), mesh.name
        assert np.array_equal(got.C, expect.C), mesh.name
        assert got.non_empty == comp.non_empty == expect.non_empty
        lists = got.cell_lists()
        assert lists.equals(expect.cell_lists()) and lists.equals(comp.cell_lists()), mesh.name
        assert lists.equals(build_reference_lists(geom, mesh.triangle_vertices(), overlap)), mesh.name


def test_rank_invariants(builds):
    for (name, _overlap), (_mesh, geom, grids) in builds.items():
        g = grids["rank"]
        nwords = (geom.cells + 31) // 32
        assert len(g.D) == nwords and len(g.R) == -(-nwords // g.block_words) + 1
        assert g.R[0] == 0 and g.R[-1] == g.non_empty
        assert np.array_equal(g.R, block_prefix_counts(g.D, g.block_words))
        k = g.dense_index(g.occupied_cells())
        assert np.array_equal(k, np.arange(g.non_empty)), name  # a bijection onto 0 .. nonEmpty - 1
        assert g.C[0] == 0 and g.C[g.non_empty] == g.nl == g.cell_lists().tris.size
        assert np.all(np.diff(g.C.astype(np.int64)) > 0), name  # every non-empty cell has a triangle


@pytest.mark.parametrize("overlap", ["exact", "bbox"])
def test_sampled_points_lie_in_cells_listing_their_triangle(builds, overlap):
    for mesh in SCENES:
        _, geom, grids = builds[mesh.name, overlap]
        assert_sampled_points_listed(mesh, geom, grids["rank"].cell_lists(), f"{mesh.name} rank")


def test_memory_accounting_equals_allocations(builds):
    for (name, _), (_mesh, geom, grids) in builds.items():
        g = grids["rank"]
        got = grid_bytes(g)
        assert got == {"bits": g.D.nbytes, "offsets": g.R.nbytes, "cells": g.C.nbytes, "references": g.L.nbytes}
        assert got == layout_bytes("rank", geom, g.nl, non_empty=g.non_empty), name
        comp = grid_bytes(grids["compressed"])
        assert got["bits"] == comp["bits"] and got["references"] == comp["references"]
        assert got["cells"] <= comp["cells"]  # nonEmpty + 1 <= NH + 1


@pytest.mark.parametrize("block_words", [1, 3, 16])
def test_other_block_sizes(device, block_words):
    mesh = SCENES[12]  # a sphere: long runs of non-empty cells
    build = BuildState(DeviceMesh(device, mesh), grid_geometry(mesh.vertices, mesh.n_triangles), "exact")
    g = build_rank_on_device(build, block_words)
    assert g.block_words == block_words
    assert np.array_equal(g.R, block_prefix_counts(g.D, block_words))
    assert g.cell_lists().equals(build_grid(device, mesh, "compressed").grid.cell_lists())
    expect = build_rank(g.geometry, mesh.triangle_vertices(), block_words=block_words)
    assert np.array_equal(g.R, expect.R) and np.array_equal(g.C, expect.C)


def test_build_stages_have_no_fill_offsets(device):
    res = build_grid(device, SCENES[0], "rank")
    assert set(res.stage_seconds) == {
        "compute_domain_bits",
        "count_block_bits",
        "scan_block_bits",
        "compute_offsets",
        "compute_prefix_sum",
        "insert_indices",
    }
    assert isinstance(res.grid, RankGrid) and res.grid.layout == "rank"


def test_timed_build_repeats_agree(device):
    from harness.grids.timing import timed_build

    tb = timed_build(device, SCENES[3], "rank", 2)
    assert "total" in tb.stage_stats() and tb.grid.non_empty > 0


def test_export_npz(tmp_path, builds):
    g = builds[SCENES[0].name, "exact"][2]["rank"]
    export_npz(g, tmp_path / "g.npz")
    z = np.load(tmp_path / "g.npz")
    assert str(z["layout"]) == "rank" and int(z["block_words"]) == g.block_words
    for k in ("D", "R", "C", "L"):
        assert np.array_equal(z[k], getattr(g, k)) and z[k].dtype == np.uint32


def test_summary_reports_rank_memory_and_stages(device):
    from harness.grids.summary import summarize_build

    s, grids = summarize_build(device, SCENES[1], ("compressed", "rank"), repeats=1, cpu_reference=False)
    assert s["memory"]["rank"]["total"] == sum(grid_bytes(grids["rank"]).values())
    assert "scan_block_bits" in s["stages"]["rank"] and "fill_offsets" not in s["stages"]["rank"]


def test_tracer_hits_equal_compressed_bit_for_bit(device):
    from tests.test_trace import random_rays, random_soup

    for seed in (0, 1):
        mesh = random_soup(seed)
        rays = random_rays(mesh, seed + 10, 20000)
        hits = {
            layout: GridTracer(device, mesh, build_grid(device, mesh, layout).grid).trace(rays)
            for layout in ("compressed", "rank")
        }
        assert (hits["compressed"].prim >= 0).mean() > 0.1
        for f in ("t", "prim", "u", "v", "cells", "tests", "leaf_cells", "entries"):
            assert np.array_equal(getattr(hits["rank"], f), getattr(hits["compressed"], f)), (seed, f)


def test_tracer_hits_on_sphere_and_reference_grid(device):
    """The numpy rank grid (independent of the kernels) traces like the OpenCL compressed grid."""
    from tests.test_trace import random_rays

    mesh = SCENES[13]
    geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    rays = random_rays(mesh, 3, 10000)
    a = GridTracer(device, mesh, build_rank(geom, mesh.triangle_vertices(), block_words=3)).trace(rays)
    c = GridTracer(device, mesh, build_grid(device, mesh, "compressed").grid).trace(rays)
    assert (c.prim >= 0).any()
    for f in ("t", "prim", "u", "v", "cells", "tests", "leaf_cells", "entries"):
        assert np.array_equal(getattr(a, f), getattr(c, f)), f


def test_report_sets_rank_beside_the_paper_layout(tmp_path, monkeypatch):
    """Table 2 (other structures, build time, frame rate) and Figure 4b show rank when its rows exist."""
    import tests.test_report as tr
    from harness.report import build_report
    from harness.results import row

    plain = tr.scene_rows

    def with_rank(scene, k, render):
        out = plain(scene, k, render)
        out["build"] += [row("build", scene, "rank", "bytes_total", 777_777 * k, "B")]
        out["build"] += [row("build", scene, "rank", "build_total_s", 0.0123 * k, "s", i) for i in range(3)]
        if render:
            out["render"] += [row("render", scene, "rank", "frame_s", 0.04 * k, "s", i) for i in range(3)]
        return out

    monkeypatch.setattr(tr, "scene_rows", with_rank)
    html = build_report(tr.make_run(tmp_path / "results"), tmp_path / "reports").read_text()
    assert "rank grid (ours)" in html and "build time, rank" in html and "frame rate, rank" in html
    assert "12.3" in html  # fairy_forest's rank build, ms
    assert "25.0" in html  # its frame rate, fps
