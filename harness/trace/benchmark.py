"""Frame-rate benchmark (not a test): `python -m harness.trace.benchmark [--scale S] [--scenes ...]`.

Per stand-in, as the paper measures: 1024 x 1024, one primary ray per pixel, diffuse shading.
For each layout (and the compressed and rank grids with empty-space skipping, `--skip`, and by the
slice walk, `--slices`, `--slice-packets`, `--slice-culls`): the OpenCL grid build (device time), then frames per
second and Mrays/s from the median of `--frames` (>= 5) frames after a warm-up frame (frame =
trace_primary + shade_diffuse, device time from profiling events), and the mean cells visited and
triangles tested per ray.
Beside it, in the same process and on the same rays (16 x 16 tile order): Embree's BVH build
(scene commit) and its Mrays/s on 1 and 2 threads (wall time, median of 3), and the ratio
ours / Embree-2T, the median over the frames of each frame against an Embree 2-thread trace run
right after it (this machine's speed drifts by 10-20 % within minutes; paired runs see the same
drift). Each layout's hits are checked against Embree before its time is reported.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from harness.experiments.frames import SKIP_LAYOUTS, skip_variant, slices_variant

LAYOUTS = ("compressed", "uncompressed", "compact", "rank")


def bench_scene(device, name: str, scale: float, size: int, frames: int, layouts, local_size: int,
                skips=(), slices=(), slice_packets=(8,), slice_culls=("bounds",)) -> list[dict]:
    from harness.cl import StageTimes
    from harness.oracle import EmbreeOracle, agreement
    from harness.scenes import load_scene
    from harness.trace.shading import Renderer
    from harness.trace.tracer import build_grid

    scene = load_scene(name, scale=scale)
    mesh = scene.mesh
    orc = EmbreeOracle(mesh)
    rows = []
    rays = None
    runs = [(layout, layout, 0, "dda", 8, "bounds") for layout in layouts]
    runs += [(skip_variant(layout, b), layout, b, "dda", 8, "bounds") for layout in layouts if layout in SKIP_LAYOUTS
             for b in skips]
    runs += [(slices_variant(layout, b, p, c), layout, b, "slices", p, c) for layout in layouts if layout in SKIP_LAYOUTS
             for c in slice_culls for p in slice_packets for b in slices]
    grids = {}
    for label, layout, skip, traversal, packet, cull in runs:
        if layout not in grids:
            grids[layout] = build_grid(device, mesh, layout)
        grid, build_s = grids[layout]
        r = Renderer(device, mesh, grid, scene.camera, scene.light, ("diffuse",), size, local_size=local_size, skip=skip,
                     traversal=traversal, packet=packet, cull=cull)
        rays = r.rays
        first = r.render()  # warm-up (PoCL compiles per local size on first launch)
        ref = orc.trace(rays, threads=2)
        diag = float(np.linalg.norm(grid.geometry.hi.astype(np.float64) - grid.geometry.lo))
        agree = agreement(first.hits.take(r.order), ref, diag)  # back to tile order, as Embree traced
        trace_s, frame_s, paired = [], [], []
        for _ in range(frames):
            st = StageTimes()
            r.launch(st)
            s = st.seconds()
            trace_s.append(s["trace_primary"])
            frame_s.append(s["trace_primary"] + s["shade_diffuse"])
            orc.trace(rays, threads=2)
            paired.append(orc.last_seconds / s["trace_primary"])
        hits = first.hits
        rows.append({
            "scene": name, "triangles": mesh.n_triangles, "layout": label, "res": "x".join(map(str, grid.geometry.res)),
            "build_s": build_s, "fps": 1 / statistics.median(frame_s),
            "mrays": r.n / statistics.median(trace_s) / 1e6,
            "trace_ms_min_max": (min(trace_s) * 1e3, max(trace_s) * 1e3),
            "cells": float(hits.cells.mean()), "tests": float(hits.tests.mean()),
            "hit_share": float((hits.prim >= 0).mean()), "agree": agree["agree_share"],
            "max_dt_rel": agree["max_dt_rel_diagonal"], "hit_miss_differ": agree["hit_miss_differ"],
            "ratio_2t": statistics.median(paired),
        })
    emb = {}
    for threads in (1, 2):
        ts = []
        for _ in range(3):
            orc.trace(rays, threads)
            ts.append(orc.last_seconds)
        emb[threads] = rays.n / statistics.median(ts) / 1e6
    for row in rows:
        row.update(embree_build_s=orc.build_seconds, embree_1t=emb[1], embree_2t=emb[2])
    return rows


def print_table(rows: list[dict], device) -> None:
    print(f"device: {device.device.name} ({device.platform.version}); Embree via embreex, rtcIntersect1 per ray")
    head = (f"{'scene':13s} {'tris':>9s} {'layout':34s} {'grid':>11s} {'build s':>8s} {'BVH s':>6s} {'fps':>6s} "
            f"{'Mrays/s':>8s} {'E-1T':>6s} {'E-2T':>6s} {'ours/E2T':>8s} {'cells':>6s} {'tests':>6s} {'hit%':>5s} {'agree%':>8s}")
    print(head)
    for r in rows:
        b = "-" if r["build_s"] is None else f"{r['build_s']:.3f}"
        print(f"{r['scene']:13s} {r['triangles']:9d} {r['layout']:34s} {r['res']:>11s} {b:>8s} {r['embree_build_s']:6.2f} "
              f"{r['fps']:6.2f} {r['mrays']:8.2f} {r['embree_1t']:6.2f} {r['embree_2t']:6.2f} {r['ratio_2t']:8.2f} "
              f"{r['cells']:6.1f} {r['tests']:6.1f} {100 * r['hit_share']:5.1f} {100 * r['agree']:8.4f}")


def main(argv=None) -> int:
    from harness.cl import Device
    from harness.scenes import STANDINS
    from harness.trace.tracer import SKIP_BLOCKS, SLICE_CULLS, SLICE_PACKETS

    p = argparse.ArgumentParser(prog="python -m harness.trace.benchmark", description=__doc__.splitlines()[0])
    p.add_argument("--scale", type=float, default=1.0, help="stand-in size relative to the paper")
    p.add_argument("--scenes", nargs="*", default=list(STANDINS))
    p.add_argument("--layouts", nargs="*", default=list(LAYOUTS[:3]), choices=LAYOUTS)
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--frames", type=int, default=5)
    p.add_argument("--skip", type=int, nargs="*", default=[8], choices=[b for b in SKIP_BLOCKS if b],
                   help="also trace the compressed and rank grids with empty-space skipping over blocks of this edge")
    p.add_argument("--slices", type=int, nargs="*", default=[4], choices=SKIP_BLOCKS,
                   help="also trace the compressed and rank grids by the slice walk, skipping blocks of this edge (0: none)")
    p.add_argument("--slice-packets", type=int, nargs="*", default=[8, 16], choices=SLICE_PACKETS,
                   help="rays per packet of the slice walk")
    p.add_argument("--slice-culls", nargs="*", default=["bounds", "boxes"], choices=SLICE_CULLS,
                   help="the slice walk's cull: triangle bounds, or boxed references (8 B per reference)")
    p.add_argument("--local-size", type=int, default=64)
    p.add_argument("--device", default=None)
    args = p.parse_args(argv)
    device = Device(args.device)
    rows = []
    for name in args.scenes:
        t0 = time.perf_counter()
        try:
            rows += bench_scene(device, name, args.scale, args.size, max(args.frames, 5), args.layouts, args.local_size,
                                args.skip, args.slices, args.slice_packets, args.slice_culls)
        except Exception as exc:  # one scene's failure (e.g. out of memory) must not lose the others
            print(f"[{name}: failed: {type(exc).__name__}: {exc}]", flush=True)
            continue
        print(f"[{name}: {time.perf_counter() - t0:.0f} s]", flush=True)
    print_table(rows, device)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
