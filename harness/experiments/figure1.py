"""Experiment "figure1": the paper's Figure 1, the Lucy stand-in at render.size² through the
compressed grid, with the compressed and uncompressed grid memory for its caption.

It runs on the scene named "lucy" in the config (or the last scene listed), right after that
scene's build, so it reuses the grids already in memory.
"""

from __future__ import annotations

from harness.grids.memory import grid_bytes, layout_bytes, total
from harness.results import row

EXPERIMENT = "figure1"


def figure1_scene(cfg) -> str:
    names = [s.name for s in cfg.scenes]
    return "lucy" if "lucy" in names else names[-1]


def measure(ctx, scene) -> list[dict]:
    from harness.trace.images import write_png
    from harness.trace.shading import Renderer

    size = ctx.config.render.size
    grid = compressed_grid(ctx, scene)
    frame = Renderer(ctx.device, scene.mesh, grid, scene.camera, scene.light, scene.effects, size).render()
    write_png(ctx.run.files / f"figure1_{scene.name}.png", frame.rgba)
    compressed = total(grid_bytes(grid))
    uncompressed = total(layout_bytes("uncompressed", grid.geometry, grid.nl))
    return [
        row(EXPERIMENT, scene.name, "compressed", "bytes_total", compressed, "B"),
        row(EXPERIMENT, scene.name, "uncompressed", "bytes_total", uncompressed, "B"),
        row(EXPERIMENT, scene.name, "image", "size", size, "px"),
        row(EXPERIMENT, scene.name, "image", "triangles", scene.mesh.n_triangles, "count"),
    ]


def compressed_grid(ctx, scene):
    """The scene's compressed grid: the one the build and render kept (`frames.read_later`), else a
    build of that layout alone (a resumed run, a config without it), never of the other layouts."""
    grid = ctx.grids.get(scene.name, {}).get("compressed")
    if grid is not None:
        return grid
    from harness.grids.build import build_grid

    cfg = ctx.config
    grid = build_grid(
        ctx.device, scene.mesh, "compressed", rho=cfg.grid.rho, overlap=cfg.grid.overlap, row_order=cfg.grid.row_order
    ).grid
    ctx.grids.setdefault(scene.name, {})["compressed"] = grid
    return grid
