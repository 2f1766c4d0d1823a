"""Experiment "build": every layout of every scene built and timed, memory and counts recorded.

The paper's three layouts and our variants (`BUILT_LAYOUTS`: rank, with no FILLOFFSETS) are all
built, and so is an opt-in layout (the two-level grid) that `render.layouts` names; where
`grid.time_other_row_order` asks for it, FILLOFFSETS is also timed in the other row order on the
same domain bits, so that the report can set each variant beside the paper's method.

Feeds table1, table2, figure3 and figure4. The OpenCL FILLOFFSETS is checked against the C++
reference inside the measurement (identical O and NH, or the run stops), so no timing is recorded
for a build that is wrong.
"""

from __future__ import annotations

from harness.grids.memory import layout_bytes, total
from harness.grids.summary import summarize_build
from harness.grids.timing import time_fill_offsets
from harness.options import BUILT_LAYOUTS, OPT_IN_LAYOUTS, ROW_ORDERS
from harness.results import row

EXPERIMENT = "build"
COUNTS = ("triangles", "vertices", "cells", "rows", "non_empty", "nh", "capacity", "references")
TWO_LEVEL_COUNTS = ("top_non_empty", "leaf_cells", "leaf_non_empty", "references")


def built_layouts(cfg) -> tuple[str, ...]:
    """`BUILT_LAYOUTS`, then the opt-in layouts that the run also traces (render.layouts)."""
    return BUILT_LAYOUTS + tuple(lay for lay in cfg.render.layouts if lay in OPT_IN_LAYOUTS)


def measure(ctx, scene) -> list[dict]:
    cfg = ctx.config
    summary, grids = summarize_build(
        ctx.device,
        scene.mesh,
        built_layouts(cfg),
        repeats=cfg.run.repeats,
        rho=cfg.grid.rho,
        overlap=cfg.grid.overlap,
        row_order=cfg.grid.row_order,
        cpu_reference=cfg.run.cpu_reference,
        budget_s=cfg.run.repeat_budget_s,
        keep=_keeper(ctx, scene.name, scene.mesh),
    )
    ctx.grids[scene.name] = grids
    out = summary_rows(scene.name, summary)
    if cfg.grid.time_other_row_order:
        out += row_order_rows(ctx, scene.name, grids["compressed"])
    return out


def _keeper(ctx, scene: str, mesh):
    """How a built grid is kept until the scene's render: spilled to the run's folder and mapped
    back (`harness.experiments.spill`), or as it is where there is no run (the benchmark)."""
    run = getattr(ctx, "run", None)
    if run is None:
        return None
    from harness.experiments.spill import release_pages, spill_dir, spilled
    from harness.host_memory import release_free_memory

    def keep(layout, grid):
        release_pages(mesh)  # uploaded for the build: its pages come back from the cache if read
        out = spilled(grid, spill_dir(run.dir, scene))
        release_free_memory()
        return out

    return keep


def row_order_rows(ctx, scene: str, grid) -> list[dict]:
    """The other FILLOFFSETS row order on the same D (first-fit-decreasing packs the
    rows with most cells first, as parser-table packing does): its NH, the compressed memory that
    NH gives, and the stage's time, as variant `compressed_<order>`."""
    out = []
    for order in ROW_ORDERS:
        if order == grid.row_order:
            continue
        run = ctx.config.run
        _, nh, secs = time_fill_offsets(ctx.device, grid, run.repeats, order, run.repeat_budget_s)
        variant = f"compressed_{order}"
        out += [row(EXPERIMENT, scene, variant, "stage_fill_offsets_s", t, "s", i) for i, t in enumerate(secs)]
        out.append(row(EXPERIMENT, scene, variant, "nh", nh, "count"))
        out.append(
            row(
                EXPERIMENT,
                scene,
                variant,
                "bytes_total",
                total(layout_bytes("compressed", grid.geometry, grid.nl, nh)),
                "B",
            )
        )
    return out


def summary_rows(scene: str, s: dict) -> list[dict]:
    """Tidy rows of one `summarize_build` summary."""
    out = []
    for layout, stages in s["stage_runs"].items():
        for stage, runs in stages.items():
            metric = "build_total_s" if stage == "build_total" else f"stage_{stage}_s"
            for i, secs in enumerate(runs):
                out.append(row(EXPERIMENT, scene, layout, metric, secs, "s", i))
    for layout, parts in s["memory"].items():
        for comp, nbytes in parts.items():
            out.append(row(EXPERIMENT, scene, layout, f"bytes_{comp}", nbytes, "B"))
    for comp, nbytes in s["scene_bytes"].items():
        out.append(row(EXPERIMENT, scene, "scene", f"bytes_{comp}", nbytes, "B"))
    out.append(row(EXPERIMENT, scene, "scene", "bytes_total", sum(s["scene_bytes"].values()), "B"))
    for key in COUNTS:
        if key in s:
            out.append(row(EXPERIMENT, scene, "compressed", key, s[key], "count"))
    two = s.get("two_level", {})
    for key in TWO_LEVEL_COUNTS:
        if key in two:
            out.append(row(EXPERIMENT, scene, "two_level", key, two[key], "count"))
    if "rho_leaf" in two:  # a density, not a count
        out.append(row(EXPERIMENT, scene, "two_level", "rho_leaf", two["rho_leaf"], "ratio"))
    for axis, m in zip("xyz", two.get("top_resolution", ()), strict=False):
        out.append(row(EXPERIMENT, scene, "two_level", f"m{axis}", m, "count"))
    for axis, m in zip("xyz", s["resolution"], strict=False):
        out.append(row(EXPERIMENT, scene, "compressed", f"m{axis}", m, "count"))
    out.append(row(EXPERIMENT, scene, "compressed", "references_per_triangle", s["references_per_triangle"], "ratio"))
    for i, secs in enumerate(s.get("cpu_fill_offsets_runs", [])):
        out.append(row(EXPERIMENT, scene, "cpp", "fill_offsets_s", secs, "s", i))
    return out
