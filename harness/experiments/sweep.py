"""Experiment "figure5": FILLOFFSETS on OpenCL against the single-threaded C++ reference over a
sweep of scene sizes (the paper's Figure 5: the CPU wins on small rows Mx, the GPU on large).

One scene generator at several scales gives grids from about 10 K to 28 M triangles. Each size is
built once; then only FILLOFFSETS is timed, on the same D, `figure5.repeats` times on each side
after a warm-up, and both sides must produce identical O and NH.
"""

from __future__ import annotations

from harness.grids.build import build_grid, time_fill_offsets
from harness.grids.summary import cpu_fill_offsets_runs
from harness.results import row

EXPERIMENT = "figure5"


def sweep_points(cfg) -> list[str]:
    return [f"{cfg.figure5.scene}@{scale:g}" for scale in cfg.figure5.scales]


def measure_point(ctx, point: str) -> list[dict]:
    from harness.scenes import load_scene
    name, scale = point.rsplit("@", 1)
    cfg = ctx.config
    scene = load_scene(name, scale=float(scale), progress=ctx.progress)
    grid = build_grid(ctx.device, scene.mesh, "compressed", rho=cfg.grid.rho, overlap=cfg.grid.overlap,
                      row_order=cfg.grid.row_order).grid
    repeats = cfg.figure5.repeats
    out = [row(EXPERIMENT, point, "opencl", "fill_offsets_s", s, "s", i)
           for i, s in enumerate(time_fill_offsets(ctx.device, grid, repeats)[2])]
    out += [row(EXPERIMENT, point, "cpp", "fill_offsets_s", s, "s", i)
            for i, s in enumerate(cpu_fill_offsets_runs(grid, repeats))]
    geom = grid.geometry
    for metric, value in (("triangles", scene.mesh.n_triangles), ("mx", geom.res[0]), ("rows", geom.rows),
                          ("non_empty", grid.non_empty), ("nh", grid.nh)):
        out.append(row(EXPERIMENT, point, "grid", metric, value, "count"))
    return out
