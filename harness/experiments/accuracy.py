"""Experiment "accuracy": what each numerical shortcut costs in wrong rays, and each safeguard in time.

Per scene, for every combination of [accuracy] intersections x traversals x overlaps (one layout),
and for Embree (the C++ peer, 16-ray coherent packets on all cores) with its robust mode on and off: the device time of `frames` traces of the
`size`² primary rays (after one warm-up trace, whose hits are the ones compared), the grid's
references and bytes, and the error against the float64 reference of the same rays, computed in
the same run: Moller-Trumbore in float64 with the robust DDA on the exact-overlap grid
(`REFERENCE`). Errors: the share of rays whose hit/miss or triangle differs, and the largest and
mean relative t error |t - t_ref| / t_ref over rays both hit.

The crack test runs once per run, with the first [[scenes]] entry's part, on the closed meshes of
[accuracy] crack_scenes: rays aimed at every shared edge and vertex and a few ulps away
(harness.trace.cracks); a miss is a crack. Rows carry the crack mesh's name as their scene.
"""

from __future__ import annotations

import numpy as np

from harness.cl import StageTimes
from harness.results import row

EXPERIMENT = "accuracy"
REFERENCE = ("mt64", "robust", "exact")


def variant_name(intersect: str, traversal: str, overlap: str) -> str:
    return f"{intersect}-{traversal}-{overlap}"


def errors(hits, ref) -> dict[str, float]:
    differ = hits.prim != ref.prim
    both = (hits.prim >= 0) & (ref.prim >= 0) & (ref.t > 0)
    rel = np.abs(hits.t[both].astype(np.float64) - ref.t[both]) / ref.t[both].astype(np.float64)
    return {"differ_share": float(differ.mean()) if hits.n else 0.0,
            "hit_miss_differ": int(((hits.prim >= 0) != (ref.prim >= 0)).sum()),
            "prim_differ": int((differ & (hits.prim >= 0) & (ref.prim >= 0)).sum()),
            "t_rel_max": float(rel.max()) if len(rel) else 0.0,
            "t_rel_mean": float(rel.mean()) if len(rel) else 0.0}


def _grid(ctx, scene, overlap: str, cache: dict):
    from harness.grids.build import build_grid
    cfg, layout = ctx.config, ctx.config.accuracy.layout
    if overlap not in cache:
        shared = ctx.grids.get(scene.name, {}).get(layout)
        if shared is not None and cfg.grid.overlap == overlap:
            cache[overlap] = shared
        else:
            cache[overlap] = build_grid(ctx.device, scene.mesh, layout, rho=cfg.grid.rho, overlap=overlap,
                                        row_order=cfg.grid.row_order if layout == "compressed" else "increasing").grid
    return cache[overlap]


def _trace(ctx, mesh, grid, rays, intersect, traversal, frames: int):
    """(hits of the warm-up trace, device seconds of each timed trace). Every variant runs on the
    one-ray kernel: the 8-ray packet kernel exists for mt + dda only (same hits, bit for bit), and
    timing it against one-ray kernels would credit the paper's test with the vectorisation."""
    from harness.trace.tracer import GridTracer
    tr = GridTracer(ctx.device, mesh, grid, intersect=intersect, traversal=traversal, packet=1)
    dr = tr.upload(rays)
    out = tr.alloc_hits(dr.n)
    tr.launch_closest(dr, out)
    hits = tr.read_hits(out, dr.n)
    secs = []
    for _ in range(frames):
        st = StageTimes()
        tr.launch_closest(dr, out, st)
        secs.append(st.seconds()["trace_primary"])
    return hits, secs


def combinations(acc):
    return [(i, t, o) for o in acc.overlaps for i in acc.intersections for t in acc.traversals]


def measure(ctx, scene) -> list[dict]:
    from harness.grids.memory import grid_bytes
    from harness.trace.peer import EmbreePeer
    from harness.trace.rays import camera_rays
    cfg, acc, name = ctx.config, ctx.config.accuracy, scene.name
    rays, _ = camera_rays(scene.camera, acc.size, acc.size)
    grids: dict = {}
    ref, _ = _trace(ctx, scene.mesh, _grid(ctx, scene, REFERENCE[2], grids), rays, *REFERENCE[:2], 0)
    out = []
    for intersect, traversal, overlap in combinations(acc):
        grid = _grid(ctx, scene, overlap, grids)
        hits, secs = _trace(ctx, scene.mesh, grid, rays, intersect, traversal, acc.frames)
        v = variant_name(intersect, traversal, overlap)
        out += [row(EXPERIMENT, name, v, "frame_s", s, "s", i) for i, s in enumerate(secs)]
        out += [row(EXPERIMENT, name, v, "rays", rays.n, "count"),
                row(EXPERIMENT, name, v, "references", len(grid.L), "count"),
                row(EXPERIMENT, name, v, "bytes_total", sum(grid_bytes(grid).values()), "B")]
        out += [row(EXPERIMENT, name, v, k, x, "share" if k == "differ_share" else "count" if "differ" in k else "ratio")
                for k, x in errors(hits, ref).items()]
    if acc.embree:  # the C++ peer in Embree's recommended primary-ray mode, robust on and off
        for robust in (True, False):
            peer = EmbreePeer(scene.mesh, robust=robust)
            v = "embree-robust" if robust else "embree-fast"
            out.append(row(EXPERIMENT, name, v, "bytes_total", peer.memory_bytes, "B"))
            hits = peer.trace(rays)
            for i in range(acc.frames):
                peer.trace(rays)
                out.append(row(EXPERIMENT, name, v, "frame_s", peer.last_seconds, "s", i))
            out.append(row(EXPERIMENT, name, v, "rays", rays.n, "count"))
            out += [row(EXPERIMENT, name, v, k, x, "share" if k == "differ_share" else "count" if "differ" in k else "ratio")
                    for k, x in errors(hits, ref).items()]
            del peer
    if cfg.scenes and cfg.scenes[0].name == name:
        out += crack_test(ctx)
    return out


def crack_test(ctx) -> list[dict]:
    from harness.grids.build import build_grid
    from harness.oracle import EmbreeOracle
    from harness.scenes import load_scene
    from harness.trace.cracks import crack_rays, miss_shares
    from harness.trace.tracer import GridTracer
    cfg, acc, out = ctx.config, ctx.config.accuracy, []
    for cname in acc.crack_scenes:
        mesh = load_scene(cname).mesh
        rays, kinds = crack_rays(mesh, acc.crack_directions)
        variants = []
        for overlap in acc.overlaps:
            grid = build_grid(ctx.device, mesh, acc.layout, rho=cfg.grid.rho, overlap=overlap).grid
            for intersect in acc.intersections:
                for traversal in acc.traversals:
                    h = GridTracer(ctx.device, mesh, grid, intersect=intersect, traversal=traversal).trace(rays)
                    variants.append((variant_name(intersect, traversal, overlap), h.prim))
        if acc.embree:
            for robust in (True, False):
                variants.append(("embree-robust" if robust else "embree-fast",
                                 EmbreeOracle(mesh, robust=robust).trace(rays, 2).prim))
        for v, prim in variants:
            out.append(row(EXPERIMENT, cname, v, "crack_rays", rays.n, "count"))
            for kind, share in miss_shares(prim, kinds).items():
                out.append(row(EXPERIMENT, cname, v, f"crack_miss_{kind}", share, "share"))
    return out
