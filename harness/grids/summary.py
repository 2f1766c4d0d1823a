"""One scene's grid build, measured: what `python -m harness build` prints and experiments record.

`summarize_build` builds the requested layouts with `timed_build`, checks the OpenCL FILLOFFSETS
against the C++ reference (identical O and NH, or it raises), times the C++ step over the same
number of repeats, and returns a plain dict (JSON-ready): resolution, counts, memory of every
layout by component, and per-stage median/min/max seconds.
"""

from __future__ import annotations

import numpy as np

from harness.cl import Device
from harness.grids.compressed import CompressedGrid, row_order_permutation
from harness.grids.layouts import layout_of
from harness.grids.memory import total
from harness.grids.stages import DeviceMesh
from harness.grids.timing import more_repeats, stats, timed_build
from harness.host_memory import phase
from harness.options import ALL_LAYOUTS
from harness.scenes.mesh import Mesh


def cpu_fill_offsets_runs(grid: CompressedGrid, repeats: int, budget_s: float = 0.0) -> list[float]:
    """Seconds of each timed run of the C++ reference on the grid's D (after one warm-up run;
    fewer runs once they took `budget_s`, `timing.more_repeats`); raises if its O or NH differ
    from the OpenCL build's."""
    from harness.grids.cpu_reference import FillOffsetsResult, cpu_fill_offsets

    geom = grid.geometry
    order = row_order_permutation(grid.D, geom.res, grid.row_order)
    cpu_fill_offsets(grid.D, geom.res, order)  # warm-up
    runs: list[FillOffsetsResult] = []
    while more_repeats(len(runs), sum(r.seconds for r in runs), repeats, budget_s):
        runs.append(cpu_fill_offsets(grid.D, geom.res, order))
    got = runs[-1]
    if not (np.array_equal(got.O, grid.O) and got.nh == grid.nh):
        raise RuntimeError(f"C++ and OpenCL FILLOFFSETS disagree (NH {got.nh} vs {grid.nh})")
    return [r.seconds for r in runs]


def _counts(grid, cpu_reference: bool, repeats: int, budget_s: float) -> dict:
    """The summary's fields read off one built grid: the compressed grid's counts and its C++
    FILLOFFSETS check and timings, the two-level grid's counts; nothing for the others."""
    if grid.layout == "compressed":
        out: dict = dict(non_empty=grid.non_empty, nh=grid.nh, capacity=grid.capacity)
        if cpu_reference:
            out["cpu_fill_offsets_runs"] = cpu_fill_offsets_runs(grid, repeats, budget_s)
            out["cpu_fill_offsets"] = stats(out["cpu_fill_offsets_runs"])
        return out
    if grid.layout == "two_level":
        return {
            "two_level": {
                "top_resolution": list(grid.geometry.res),
                "top_non_empty": grid.top_non_empty,
                "leaf_cells": grid.leaf_cells,
                "leaf_non_empty": grid.leaf_non_empty,
                "references": grid.nl,
                "rho_leaf": grid.rho_leaf,
            }
        }
    return {}


def summarize_build(
    device: Device,
    mesh: Mesh,
    layouts=("compressed",),
    *,
    repeats: int = 5,
    rho: float = 5.0,
    overlap: str = "exact",
    row_order: str = "increasing",
    cpu_reference: bool = True,
    budget_s: float = 0.0,
    keep=None,
) -> tuple[dict, dict]:
    """(summary dict, {layout: grid}) for one mesh; `budget_s`: each timing's repeat budget
    (`timing.more_repeats`). `keep(layout, grid)`, called as each build ends, gives what the
    returned dict holds for it (the grid itself by default; e.g. a memory-mapped copy), so that
    the builds of later layouts do not run beside every earlier grid."""
    dmesh = DeviceMesh(device, mesh)
    grids: dict = {}
    stages: dict = {}
    runs: dict = {}
    memory: dict = {}
    counts: dict = {}
    geom, nl = None, None
    for layout in layouts:  # the row order is the compressed build's; the other layouts ignore it
        with phase(layout):
            tb = timed_build(device, dmesh, layout, repeats, budget_s, rho=rho, overlap=overlap, row_order=row_order)
            grid, stages[layout] = tb.grid, tb.stage_stats()
            runs[layout] = {stage: [run[stage] for run in tb.stage_runs] for stage in tb.stage_runs[0]}
            runs[layout]["build_total"] = [sum(run.values()) for run in tb.stage_runs]
            del tb
            memory[layout] = layout_of(layout).memory(grid)
            counts.update(_counts(grid, cpu_reference, repeats, budget_s))
            # the one-level grids share the scene's geometry and NL; a two-level grid has a top grid of its own
            first_one_level = layout_of(layout).one_level and not any(layout_of(g).one_level for g in grids)
            if geom is None or first_one_level:
                geom, nl = grid.geometry, grid.nl
            grids[layout] = keep(layout, grid) if keep else grid
            del grid  # the built grid itself, where `keep` kept a copy
    one_level = any(layout_of(name).one_level for name in grids)
    assert geom is not None and nl is not None, "no layout to build"
    out = {
        "scene": mesh.name,
        "triangles": mesh.n_triangles,
        "vertices": mesh.n_vertices,
        "rho": rho,
        "overlap": overlap,
        "row_order": row_order,
        "resolution": list(geom.res),
        "cells": geom.cells,
        "rows": geom.rows,
        "references": nl,
        "references_per_triangle": nl / mesh.n_triangles,
        "scene_bytes": mesh.memory_bytes(),
        "stages": stages,
        "stage_runs": runs,
        "device": device.testbed()["cl_device"],
        **counts,
    }
    if "non_empty" in counts:
        out["non_empty_fraction"] = counts["non_empty"] / geom.cells
    for layout in ALL_LAYOUTS:  # the paper's layouts sized by M and NL alone appear even when not built
        kind = layout_of(layout)
        if layout not in memory and kind.paper and kind.sized_by_cells and one_level:
            memory[layout] = kind.memory_from_counts(geom, nl)
    memory = {lay: memory[lay] for lay in ALL_LAYOUTS if lay in memory}
    out["memory"] = {k: dict(v, total=total(v)) for k, v in memory.items()}
    if "compressed" in memory:
        out["uncompressed_over_compressed"] = total(memory["uncompressed"]) / total(memory["compressed"])
    return out, grids
