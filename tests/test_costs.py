"""The cost model's ladder (TR_ABLATE, harness/trace/costs.py): every level compiles and traces on
every walk it is measured on, hits nothing above level 0, and on the clipped rays visits the cells
the full trace visited (the DDA walks) or a subset of them (the slice walk, whose last slice then
spans the segment up to the hit only), so the time between two levels is that of the step left out
and not of a longer walk."""

import numpy as np
import pytest

from harness.cli import main
from harness.experiments.render_variants import variant_table
from harness.grids.build import build_grid
from harness.scenes import load_scene
from harness.trace.costs import LEVELS, TERMS, clipped, metric
from harness.trace.rays import camera_rays
from harness.trace.tracer import GridTracer

# make test: the paper's walk and our fastest on the scans; make test-all: the other walks and forms
FAST = ("compressed", "rank+slices8+skip4+boxes")
SLOW = ("rank+slices16+skip4", "rank+slices8+skip4+indexed+runs", "compressed+skip4+runs", "uncompressed")


@pytest.fixture(scope="module")
def scene_rays():
    scene = load_scene("buddha", scale=0.005)
    rays, _ = camera_rays(scene.camera, 48, 48)
    return scene.mesh, rays


def _ladder(device, mesh, rays, variant):
    layout, options = variant_table()[variant]
    grid = build_grid(device, mesh, layout).grid
    shared: dict = {}
    full = GridTracer(device, mesh, grid, options, shared=shared).trace(rays)
    clip = clipped(rays, full)
    assert np.all(clip.tmax[full.prim < 0] == rays.tmax[full.prim < 0])
    assert np.all(clip.tmax[full.prim >= 0] > full.t[full.prim >= 0])
    assert (full.prim >= 0).any()
    for level in LEVELS:
        hits = GridTracer(device, mesh, grid, options, defines={"TR_ABLATE": level}, shared=shared).trace(clip)
        assert (hits.prim < 0).all(), (variant, level)
        # a hit on a cell's exit plane walks one cell on
        same = np.mean(hits.cells <= full.cells if options.traversal == "slices" else hits.cells == full.cells)
        assert same >= 0.99, (variant, level, same)


@pytest.mark.parametrize("variant", FAST)
def test_every_level_walks_the_full_traces_cells_and_hits_nothing(device, scene_rays, variant):
    _ladder(device, *scene_rays, variant)


@pytest.mark.slow
@pytest.mark.parametrize("variant", SLOW)
def test_the_ladder_on_the_other_walks_and_forms(device, scene_rays, variant):
    _ladder(device, *scene_rays, variant)


def test_the_costs_command_prints_a_row_per_variant(capsys):
    argv = ["costs", "--scenes", "buddha", "--scale", "0.005", "--size", "32", "--rounds", "1"]
    assert main([*argv, "--variants", *FAST]) == 0
    out = capsys.readouterr().out
    assert all(f" {v} " in out for v in FAST) and "Embree:" in out
    assert main([*argv, "--variants", "rank+slices5"]) == 2
    assert "is not a render variant" in capsys.readouterr().err
    assert main(["costs", "--scenes", "buddha", "nosuch"]) == 2  # refused before the first scene's work
    assert "'nosuch' is not a stand-in" in capsys.readouterr().err


def test_the_render_experiment_records_the_ladder_and_the_report_shows_it(device, scene_rays):
    from types import SimpleNamespace

    import pandas as pd

    from harness.experiments.frames import cost_rows
    from harness.report.counters import cost_table
    from harness.report.data import RunData
    from harness.results import row

    mesh, rays = scene_rays
    layout, options = variant_table()["compressed"]
    grid = build_grid(device, mesh, layout).grid
    ctx = SimpleNamespace(device=device, config=SimpleNamespace(run=SimpleNamespace(frames=1)))
    scene = SimpleNamespace(name="buddha", mesh=mesh)
    rows = cost_rows(ctx, scene, "compressed", grid, options, rays, {})
    got = {r["metric"]: r["value"] for r in rows}
    terms = [got[metric(t)] for t in TERMS]
    assert [metric(t) for t in TERMS[:2]] == ["cost_tests_s", "cost_triangle_loads_s"]
    assert sum(terms) == pytest.approx(got["cost_clipped_s"], rel=1e-12)
    assert got["cost_full_s"] > 0 and got["cost_unaccounted"] == pytest.approx(
        1 - got["cost_clipped_s"] / got["cost_full_s"]
    )
    rows += [row("render", "buddha", "compressed", "rays", rays.n, "count")]
    rows += [row("render", "buddha", "embree-16c-fast-medium", "trace_s", 1e-3, "s")]
    html = cost_table(SimpleNamespace(data=RunData(pd.DataFrame(rows))))
    assert "The cost ladder" in html and "compressed" in html and "fastest Embree" in html
