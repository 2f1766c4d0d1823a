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
    from harness.experiments.frames import grid_of
    from harness.trace.images import write_png
    from harness.trace.shading import Renderer

    size = ctx.config.render.size
    grid = grid_of(ctx, scene, "compressed")  # the one the render keeps (`frames.read_later`), or built alone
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
