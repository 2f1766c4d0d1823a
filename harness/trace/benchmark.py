"""Frame-rate benchmark (not a test): `python -m harness.trace.benchmark [--scale S] [--scenes ...]`.

Per stand-in, as the paper measures: 1024 x 1024, one primary ray per pixel, diffuse shading.
For each layout (and the compressed and rank grids with empty-space skipping, `--skip`, and by the
slice walk, `--slices`, `--slice-packets`, `--slice-culls`): the OpenCL grid build (device time), then frames per
second and Mrays/s from the median of `--frames` (>= 5) frames after a warm-up frame (frame =
trace_primary + shade_diffuse, device time from profiling events), and the mean cells visited and
triangles tested per ray.
Beside it, in the same process and on the same rays (16 x 16 tile order): the C++ Embree peer
(`harness.trace.peer`) in every mode of `--embree-modes` (default: all 30: packets of 1, 4, 8, 16
rays, coherent and incoherent single rays, robust on and off, low / medium / high BVH quality; all
cores; BVH build and traces timed in C++), each mode's Mrays/s the median of 3 traces. The
fastest mode is the peer: ours / best Embree is the median over the frames of each frame against
a trace of the fastest mode run right after it (this machine's speed drifts by 10-20 % within
minutes; paired runs see the same drift). Each layout's hits are checked against the embreex
oracle before its time is reported.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from harness.experiments.frames import SKIP_LAYOUTS, skip_variant, slices_variant
from harness.trace.peer import ALL_MODES, PeerMode, PeerScenes

LAYOUTS = ("compressed", "uncompressed", "compact", "rank")


def bench_scene(device, name: str, scale: float, size: int, frames: int, layouts, local_size: int,
                skips=(), slices=(), slice_packets=(8,), slice_culls=("bounds",),
                embree_modes=ALL_MODES) -> tuple[list[dict], list[dict]]:
    """(a row per traced variant of ours, a row per Embree mode)."""
    from harness.cl import StageTimes
    from harness.trace.oracle import EmbreeOracle, agreement
    from harness.scenes import load_scene
    from harness.trace.rays import camera_rays
    from harness.trace.shading import Renderer
    from harness.trace.tracer import build_grid

    scene = load_scene(name, scale=scale)
    mesh = scene.mesh
    orc = EmbreeOracle(mesh)
    rays, _ = camera_rays(scene.camera, size, size)  # the Renderer's rays, in the same tile order
    peers = PeerScenes(mesh, embree_modes)
    best, peer_times = peers.fastest(rays)
    peer_s = {m: statistics.median(t) for m, t in peer_times.items()}
    peer_rows = [{"scene": name, "mode": m.name, "call": m.describe(), "mrays": rays.n / t / 1e6,
                  "build_s": peers.builds[m.scene_key][0], "bytes": peers.builds[m.scene_key][1], "best": m == best}
                 for m, t in peer_s.items()]
    ref = orc.trace(rays, threads=2)
    rows = []
    # The DDA walks take the device's own packet (harness.cl.Tuning: 8 rays per work-item on PoCL,
    # the one-ray kernel where a runtime vectorises across work-items itself).
    runs = [(layout, layout, 0, "dda", None, "bounds") for layout in layouts]
    runs += [(skip_variant(layout, b), layout, b, "dda", None, "bounds") for layout in layouts if layout in SKIP_LAYOUTS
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
        first = r.render()  # warm-up (PoCL compiles per local size on first launch)
        diag = float(np.linalg.norm(grid.geometry.hi.astype(np.float64) - grid.geometry.lo))
        agree = agreement(first.hits.take(r.order), ref, diag)  # back to tile order, as Embree traced
        trace_s, frame_s, paired = [], [], []
        for _ in range(frames):
            st = StageTimes()
            r.launch(st)
            s = st.seconds()
            trace_s.append(s["trace_primary"])
            frame_s.append(s["trace_primary"] + s["shade_diffuse"])
            paired.append(peers.time(best, rays) / s["trace_primary"])
        hits = first.hits
        rows.append({
            "scene": name, "triangles": mesh.n_triangles, "layout": label, "res": "x".join(map(str, grid.geometry.res)),
            "build_s": build_s, "fps": 1 / statistics.median(frame_s),
            "mrays": r.n / statistics.median(trace_s) / 1e6,
            "trace_ms_min_max": (min(trace_s) * 1e3, max(trace_s) * 1e3),
            "cells": float(hits.cells.mean()), "tests": float(hits.tests.mean()),
            "hit_share": float((hits.prim >= 0).mean()), "agree": agree["agree_share"],
            "max_dt_rel": agree["max_dt_rel_diagonal"], "hit_miss_differ": agree["hit_miss_differ"],
            "ratio_best": statistics.median(paired),
        })
    for row in rows:
        row.update(embree_mode=best.name, embree_build_s=peers.builds[best.scene_key][0],
                   embree_mrays=rays.n / peer_s[best] / 1e6)
    return rows, peer_rows


def print_table(rows: list[dict], peer_rows: list[dict], device) -> None:
    from harness.trace.peer import peer_info

    info = peer_info()
    print(f"device: {device.device.name} ({device.platform.version}); peer: Embree {info.get('version', '?')} from C++ "
          f"({info.get('isa', '?').split()[-1] if info.get('isa') else '?'}, all cores, timed in C++)")
    print("Embree modes (Mrays/s, median of 3 traces; * = fastest, the peer of the table below):")
    print(f"{'scene':13s} {'mode':18s} {'Mrays/s':>8s} {'BVH s':>7s} {'MB':>8s}  call")
    for r in peer_rows:
        print(f"{r['scene']:13s} {r['mode'] + ('*' if r['best'] else ''):18s} {r['mrays']:8.2f} {r['build_s']:7.2f} "
              f"{r['bytes'] / 2**20:8.1f}  {r['call']}")
    head = (f"{'scene':13s} {'tris':>9s} {'layout':34s} {'grid':>11s} {'build s':>8s} {'fps':>6s} {'Mrays/s':>8s} "
            f"{'best Embree':>18s} {'E Mrays/s':>9s} {'ours/E':>7s} {'cells':>6s} {'tests':>6s} {'hit%':>5s} "
            f"{'agree%':>8s}")
    print(head)
    for r in rows:
        b = "-" if r["build_s"] is None else f"{r['build_s']:.3f}"
        print(f"{r['scene']:13s} {r['triangles']:9d} {r['layout']:34s} {r['res']:>11s} {b:>8s} "
              f"{r['fps']:6.2f} {r['mrays']:8.2f} {r['embree_mode']:>18s} {r['embree_mrays']:9.2f} "
              f"{r['ratio_best']:7.2f} "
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
    p.add_argument("--embree-modes", nargs="*", default=list(ALL_MODES), metavar="MODE",
                   help="Embree peer modes <packet><c|i>-<robust|fast>-<low|medium|high> (default: all 30)")
    p.add_argument("--local-size", type=int, default=64)
    p.add_argument("--device", default=None)
    args = p.parse_args(argv)
    device = Device(args.device)
    modes = [PeerMode.parse(m) for m in args.embree_modes]
    rows, peer_rows = [], []
    for name in args.scenes:
        t0 = time.perf_counter()
        try:
            ours, theirs = bench_scene(device, name, args.scale, args.size, max(args.frames, 5), args.layouts,
                                       args.local_size, args.skip, args.slices, args.slice_packets, args.slice_culls,
                                       modes)
        except Exception as exc:  # one scene's failure (e.g. out of memory) must not lose the others
            print(f"[{name}: failed: {type(exc).__name__}: {exc}]", flush=True)
            continue
        rows += ours
        peer_rows += theirs
        print(f"[{name}: {time.perf_counter() - t0:.0f} s]", flush=True)
    print_table(rows, peer_rows, device)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
