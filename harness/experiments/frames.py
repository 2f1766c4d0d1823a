"""Experiment "render": frame rates as the paper measures them, beside Embree on the same rays.

Per scene and layout: one warm-up frame (PoCL compiles per local size), whose hits are checked
against Embree (agreement share and largest t difference where the triangle ids differ), then
`run.frames` timed frames of `render.size`² primary rays, one per pixel, with the scene's
declared effects and diffuse shading; a frame's time is the device time of all its launches.
Beyond the paper, the compressed and rank grids are also traced with empty-space skipping
(`render.skip`) and by the slice walk (`render.slices`, `render.slice_packets`, `render.slice_culls`,
kernels/trace_slices.h).
Embree traces the same ray buffer on 1 and 2 threads (wall time; embreex has no shading step,
so its frame is the trace alone and `trace_s` is the like-for-like comparison).
"""

from __future__ import annotations

import numpy as np

from harness.cl import StageTimes
from harness.results import row

EXPERIMENT = "render"


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        import os
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def grids_for(ctx, scene) -> dict:
    """The grids the build experiment made for this scene, or fresh builds (e.g. on resume)."""
    from harness.grids.build import build_grid
    grids = ctx.grids.get(scene.name, {})
    cfg = ctx.config
    for layout in cfg.render.layouts:
        if layout not in grids:
            grids[layout] = build_grid(ctx.device, scene.mesh, layout, rho=cfg.grid.rho, overlap=cfg.grid.overlap,
                                       row_order=cfg.grid.row_order if layout == "compressed" else "increasing").grid
    ctx.grids[scene.name] = grids
    return grids


SKIP_LAYOUTS = ("compressed", "rank")  # the layouts also traced with empty-space skipping and slices


def skip_variant(layout: str, block: int) -> str:
    """The render variant of a layout's grid traced with empty-space skipping over block^3 cells."""
    return f"{layout}+skip{block}"


def slices_variant(layout: str, block: int, packet: int, cull: str = "bounds") -> str:
    """The render variant of a layout's grid traced by the slice walk in packets of `packet` rays
    (skipping block^3 cells if block > 0; culling by boxed references if `cull` is "boxes")."""
    return f"{layout}+slices{packet}" + (f"+skip{block}" if block else "") + ("+boxes" if cull == "boxes" else "")


def _frames(ctx, scene, variant: str, grid, oracle, reference, **tracer_kw):
    """Rows of one traced variant: agreement with Embree, counters, frame and stage times; returns
    (rows, rays, Embree's hits on them)."""
    from harness.oracle import agreement
    from harness.trace.shading import Renderer
    cfg, name = ctx.config, scene.name
    r = Renderer(ctx.device, scene.mesh, grid, scene.camera, scene.light, scene.effects, cfg.render.size, **tracer_kw)
    first = r.render()
    if reference is None:
        reference = oracle.trace(r.rays, threads=max(cfg.render.embree_threads))
    ours = first.hits.take(r.order)  # back to the tile order Embree traced
    agree = agreement(ours, reference, r.diagonal)
    out = [row(EXPERIMENT, name, variant, "rays", r.n, "count"),
           row(EXPERIMENT, name, variant, "agreement", agree["agree_share"], "share"),
           row(EXPERIMENT, name, variant, "hit_miss_differ", agree["hit_miss_differ"], "count"),
           row(EXPERIMENT, name, variant, "max_t_diff_rel", agree["max_dt_rel_diagonal"], "ratio"),
           row(EXPERIMENT, name, variant, "cells_per_ray", float(np.mean(ours.cells)), "mean"),
           row(EXPERIMENT, name, variant, "tris_per_ray", float(np.mean(ours.tests)), "mean")]
    if r.tracer.skip:
        out += [row(EXPERIMENT, name, variant, "block_bits_s", r.tracer.block_bits_seconds, "s"),
                row(EXPERIMENT, name, variant, "bytes_block_bits", r.tracer.block_bits_bytes, "B")]
    if r.tracer.cull == "boxes":
        out += [row(EXPERIMENT, name, variant, "ref_boxes_s", r.tracer.ref_boxes_seconds, "s"),
                row(EXPERIMENT, name, variant, "bytes_ref_boxes", r.tracer.ref_boxes_bytes, "B")]
    for kind, count in first.rays.items():
        out.append(row(EXPERIMENT, name, variant, f"rays_{kind}", count, "count"))
    for i in range(cfg.run.frames):
        times = StageTimes()
        r.launch(times)
        secs = times.seconds()
        out.append(row(EXPERIMENT, name, variant, "frame_s", sum(secs.values()), "s", i))
        out.append(row(EXPERIMENT, name, variant, "trace_s", secs["trace_primary"], "s", i))
        for stage, s in secs.items():
            out.append(row(EXPERIMENT, name, variant, f"stage_{stage}_s", s, "s", i))
    return out, r.rays, reference


def measure(ctx, scene) -> list[dict]:
    from harness.oracle import EmbreeOracle
    cfg, name, out = ctx.config, scene.name, []
    rss0 = _rss_bytes()
    oracle = EmbreeOracle(scene.mesh)
    out.append(row(EXPERIMENT, name, "embree", "bytes_total", max(0, _rss_bytes() - rss0), "B"))
    out.append(row(EXPERIMENT, name, "embree", "bvh_build_s", oracle.build_seconds, "s"))
    reference, rays = None, None
    grids = grids_for(ctx, scene)
    variants = [(layout, grid, {}) for layout, grid in grids.items() if layout in cfg.render.layouts]
    for layout in SKIP_LAYOUTS:  # beyond the paper: the same grids, traced with empty-space skipping
        if layout in grids and layout in cfg.render.layouts:
            variants += [(skip_variant(layout, b), grids[layout], {"skip": b}) for b in cfg.render.skip]
            variants += [(slices_variant(layout, b, p, c), grids[layout],
                          {"skip": b, "traversal": "slices", "packet": p, "cull": c})
                         for c in cfg.render.slice_culls for p in cfg.render.slice_packets for b in cfg.render.slices]
    for variant, grid, tracer_kw in variants:
        rows, rays, reference = _frames(ctx, scene, variant, grid, oracle, reference, **tracer_kw)
        out += rows
    for threads in cfg.render.embree_threads:
        for i in range(cfg.run.frames):
            oracle.trace(rays, threads)
            for metric in ("frame_s", "trace_s"):
                out.append(row(EXPERIMENT, name, f"embree_{threads}t", metric, oracle.last_seconds, "s", i))
    return out
