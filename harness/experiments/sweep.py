"""Experiment "figure5": FILLOFFSETS on OpenCL against the single-threaded C++ reference over a
sweep of scene sizes (the paper's Figure 5: the CPU wins on small rows Mx, the GPU on large).

One scene generator at several scales gives grids from about 10 K to 28 M triangles. Each size is
built once; then only FILLOFFSETS is timed, on the same D, `figure5.repeats` times on each side
after a warm-up, and both sides must produce identical O and NH.

A point that is also a [[scenes]] entry of the run (same generator, scale and seed, with
`run.repeats` equal to `figure5.repeats` and the C++ reference on) is not built and timed again:
the build experiment already timed FILLOFFSETS on that grid, on OpenCL (its `stage_fill_offsets_s`
runs) and in C++ (checked against each other there), so its rows are this point's. At the paper's
scale that is the thai_statue scene of Table 1, the sweep's largest and slowest point.
"""

from __future__ import annotations

from harness.grids.build import build_grid
from harness.grids.compressed import CompressedGrid
from harness.grids.summary import cpu_fill_offsets_runs
from harness.grids.timing import time_fill_offsets
from harness.results import row

EXPERIMENT = "figure5"


def sweep_points(cfg) -> list[str]:
    return [f"{cfg.figure5.scene}@{scale:g}" for scale in cfg.figure5.scales]


def shared_build_scene(cfg, name: str, scale: float) -> str | None:
    """The [[scenes]] entry whose build experiment measured this point's grid, if there is one."""
    if cfg.run.repeats != cfg.figure5.repeats or not cfg.run.cpu_reference:
        return None
    for entry in cfg.scenes:
        if entry.name == name and entry.scale == scale and entry.seed == 0:
            return entry.name
    return None


def point_from_build(point: str, build) -> list[dict]:
    """This point's rows taken from the build experiment's rows of the same grid (a DataFrame)."""

    def values(variant: str, metric: str):
        sel = build[(build.variant == variant) & (build.metric == metric)].sort_values("repeat")
        return list(zip(sel.repeat, sel.value, strict=False))

    out = [
        row(EXPERIMENT, point, "opencl", "fill_offsets_s", v, "s", int(i))
        for i, v in values("compressed", "stage_fill_offsets_s")
    ]
    out += [row(EXPERIMENT, point, "cpp", "fill_offsets_s", v, "s", int(i)) for i, v in values("cpp", "fill_offsets_s")]
    for metric, source in (
        ("triangles", "triangles"),
        ("mx", "mx"),
        ("rows", "rows"),
        ("non_empty", "non_empty"),
        ("nh", "nh"),
    ):
        ((_, value),) = values("compressed", source)
        out.append(row(EXPERIMENT, point, "grid", metric, int(value), "count"))
    return out


def measure_point(ctx, point: str) -> list[dict]:
    from harness.scenes import load_scene

    name, scale = point.rsplit("@", 1)
    cfg = ctx.config
    shared = shared_build_scene(cfg, name, float(scale))
    if shared is not None and ctx.run.has_part("build", shared):
        return point_from_build(point, ctx.run.read_part("build", shared))
    scene = load_scene(name, scale=float(scale), progress=ctx.progress)
    grid = build_grid(
        ctx.device, scene.mesh, "compressed", rho=cfg.grid.rho, overlap=cfg.grid.overlap, row_order=cfg.grid.row_order
    ).grid
    assert isinstance(grid, CompressedGrid)  # what the "compressed" layout builds
    repeats, budget = cfg.figure5.repeats, cfg.run.repeat_budget_s
    out = [
        row(EXPERIMENT, point, "opencl", "fill_offsets_s", s, "s", i)
        for i, s in enumerate(time_fill_offsets(ctx.device, grid, repeats, budget_s=budget)[2])
    ]
    out += [
        row(EXPERIMENT, point, "cpp", "fill_offsets_s", s, "s", i)
        for i, s in enumerate(cpu_fill_offsets_runs(grid, repeats, budget))
    ]
    geom = grid.geometry
    for metric, value in (
        ("triangles", scene.mesh.n_triangles),
        ("mx", geom.res[0]),
        ("rows", geom.rows),
        ("non_empty", grid.non_empty),
        ("nh", grid.nh),
    ):
        out.append(row(EXPERIMENT, point, "grid", metric, value, "count"))
    return out
