"""`python -m harness benchmark`: frame rates per stand-in beside Embree, printed, not recorded.

The measurement is the render experiment's (`harness.experiments.frames`), on a [render] section
made from the flags: per stand-in, `--size`² primary rays with the scene's effects (diffuse, as in
the paper), each layout and the variants of `render_variants.variants` (the compressed and rank grids with
empty-space skipping, `--skip`, and by the slice walk, `--slices`, `--slice-packets`,
`--slice-culls`), one warm-up frame checked against Embree (the oracle's robust one-ray mode), then `--frames` (>= 5)
timed frames, each paired with a trace of the fastest Embree mode of `--embree-modes` (the C++
peer, all cores; default all 30). So the variant names, the timing loop and the ratio ours /
fastest Embree (the median of the paired per-frame ratios) are the report's. The benchmark adds
each layout's OpenCL build time (one cold build, device time) and prints two tables: every Embree
mode (with its memory per triangle), then every traced variant (with its device bytes per
triangle, `GridTracer.footprint`; `--triangles` adds the indexed form of every variant) with its
counters per ray (top cells, leaf cells of a two-level
grid, entries read, triangles loaded and tested: kernels/hit_record.h). `--costs` adds a third: each
one-level variant's time per ray split into its tests, triangle loads, entry reads, cell lookups
and walk by the cost ladder (`harness.trace.costs`).
"""

from __future__ import annotations

import statistics
import time
from collections import defaultdict

from harness.options import ALL_LAYOUTS, LAYOUTS, LIST_FORMS, SKIP_BLOCKS, SLICE_CULLS, SLICE_PACKETS, TRIANGLE_FORMS


def register(subparsers) -> None:
    from harness.scenes import STANDINS
    from harness.trace.peer import ALL_MODES

    p = subparsers.add_parser("benchmark", help="frame rates per stand-in beside the fastest Embree mode (printed)")
    p.add_argument("--scale", type=float, default=1.0, help="stand-in size relative to the paper")
    p.add_argument("--scenes", nargs="*", default=list(STANDINS))
    p.add_argument("--layouts", nargs="*", default=list(LAYOUTS), choices=ALL_LAYOUTS)
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--frames", type=int, default=5, help="timed frames per variant (at least 5)")
    p.add_argument(
        "--skip",
        type=int,
        nargs="*",
        default=[8],
        choices=[b for b in SKIP_BLOCKS if b],
        help="also trace the compressed and rank grids with empty-space skipping over blocks of this edge",
    )
    p.add_argument(
        "--slices",
        type=int,
        nargs="*",
        default=[4],
        choices=SKIP_BLOCKS,
        help="also trace the compressed and rank grids by the slice walk, skipping blocks of this edge (0: none)",
    )
    p.add_argument(
        "--slice-packets",
        type=int,
        nargs="*",
        default=list(SLICE_PACKETS),
        choices=SLICE_PACKETS,
        help="rays per packet of the slice walk",
    )
    p.add_argument(
        "--slice-culls",
        nargs="*",
        default=list(SLICE_CULLS),
        choices=SLICE_CULLS,
        help="the slice walk's cull: triangle bounds, boxed references (8 B per reference, in place of L) "
        "or binned references (2 B per reference beside L, plain or run lists)",
    )
    p.add_argument(
        "--triangles",
        nargs="*",
        default=["flat"],
        choices=TRIANGLE_FORMS,
        help="the triangles' forms on the device: every variant in each (indexed: <variant>+indexed)",
    )
    p.add_argument(
        "--lists",
        nargs="*",
        default=["plain"],
        choices=LIST_FORMS,
        help="the reference lists' forms: every compressed and rank variant but the boxes cull's in each "
        "(runs: <variant>+runs)",
    )
    p.add_argument(
        "--embree-modes",
        nargs="*",
        default=list(ALL_MODES),
        metavar="MODE",
        help=f"Embree peer modes <packet><c|i>-<robust|fast>-<low|medium|high>[-compact] (default: all "
        f"{len(ALL_MODES)}); the coherent fast 4, 8 and 16-ray packets of each build are always measured",
    )
    p.add_argument(
        "--costs",
        action="store_true",
        help="also take each one-level variant's walk apart (harness.trace.costs): ns per ray of its "
        "tests, triangle loads, entry reads, cell lookups and the walk itself",
    )
    p.add_argument("--device", default=None, help="OpenCL device spec (default: PoCL CPU)")
    p.set_defaults(func=benchmark_command)


def render_config(args):
    """The run configuration the render experiment reads, from the benchmark's flags."""
    from harness.config import Config, RenderSection, RunSection
    from harness.limits import check_size
    from harness.trace.peer import PeerMode

    check_size("--size", args.size)
    modes = tuple(PeerMode.parse(m).name for m in args.embree_modes)  # a bad mode fails before any work
    render = RenderSection(
        size=args.size,
        layouts=tuple(dict.fromkeys(args.layouts)),
        embree_modes=modes,
        skip=tuple(args.skip),
        slices=tuple(args.slices),
        slice_packets=tuple(args.slice_packets),
        slice_culls=tuple(args.slice_culls),
        triangles=tuple(dict.fromkeys(args.triangles)),
        lists=tuple(dict.fromkeys(args.lists)),
    )
    return Config("benchmark", "", run=RunSection(name="benchmark", frames=max(args.frames, 5)), render=render)


def medians(rows: list[dict]) -> dict[tuple[str, str], float]:
    """(variant, metric) -> median over the repeats of the experiment's rows."""
    values = defaultdict(list)
    for r in rows:
        values[(r["variant"], r["metric"])].append(r["value"])
    return {k: statistics.median(v) for k, v in values.items()}


def bench_scene(ctx, name: str, scale: float, costs: bool = False) -> tuple[list[dict], list[dict]]:
    """(a table row per traced variant of ours, a table row per Embree mode) of one stand-in; with
    `costs`, each one-level variant's row has its cost ladder (`harness.trace.costs.measure`)."""
    from harness.experiments import frames
    from harness.experiments.render_variants import variants
    from harness.grids.build import build_grid
    from harness.scenes import load_scene
    from harness.trace.peer import measured_modes

    cfg = ctx.config
    scene = load_scene(name, scale=scale)
    builds = {
        layout: build_grid(ctx.device, scene.mesh, layout, rho=cfg.grid.rho, overlap=cfg.grid.overlap)
        for layout in cfg.render.layouts
    }
    ctx.grids[scene.name] = {layout: b.grid for layout, b in builds.items()}
    try:
        med = medians(frames.measure(ctx, scene))
    finally:  # as the run does after each scene: its grids and Embree scenes go
        ctx.grids.pop(scene.name, None)
        ctx.peers.pop(scene.name, None)
    rays = cfg.render.size**2
    peer_rows = []
    for mode in measured_modes(cfg.render.embree_modes):
        v = mode.variant
        peer_rows.append(
            {
                "scene": name,
                "mode": mode.name,
                "call": mode.describe(),
                "trace_s": med[(v, "trace_s")],
                "mrays": rays / med[(v, "trace_s")] / 1e6,
                "build_s": med[(v, "bvh_build_s")],
                "bytes": med[(v, "bytes_total")],
                "b_tri": med[(v, "bytes_total")] / scene.mesh.n_triangles,
            }
        )
    best = min(peer_rows, key=lambda r: r["trace_s"])  # the render experiment's peer: the lowest median
    for r in peer_rows:
        r["best"] = r is best
    rows = []
    for variant, layout, options in variants(cfg.render):
        grid = builds[layout].grid
        rows.append(
            {
                "scene": name,
                "triangles": scene.mesh.n_triangles,
                "layout": variant,
                "res": "x".join(map(str, grid.geometry.res)),
                "build_s": builds[layout].total_seconds if variant == layout else None,
                "fps": 1 / med[(variant, "frame_s")],
                "mrays": rays / med[(variant, "trace_s")] / 1e6,
                "b_tri": med[(variant, "bytes_device_per_triangle")],
                "embree_mode": best["mode"],
                "embree_mrays": best["mrays"],
                "ratio_best": med[(variant, "peer_ratio")],
                "top": med[(variant, "cells_per_ray")] - med[(variant, "leaf_cells_per_ray")],
                "leaves": med[(variant, "leaf_cells_per_ray")],
                "entries": med[(variant, "entries_per_ray")],
                "loaded": med[(variant, "loaded_per_ray")],
                "tests": med[(variant, "tris_per_ray")],
                "agree": med[(variant, "agreement")],
            }
        )
        if costs and layout != "two_level":  # the ladder's levels are the one-level walks'
            rows[-1]["costs"] = _costs(ctx, scene, grid, options)
    return rows, peer_rows


def _costs(ctx, scene, grid, options) -> dict:
    from harness.trace import costs
    from harness.trace.rays import camera_rays

    size = ctx.config.render.size
    rays, _ = camera_rays(scene.camera, size, size)
    split = costs.measure(ctx.device, scene.mesh, grid, options, rays, ctx.config.run.frames)
    return {**split.ns_per_ray(), "unaccounted": split.unaccounted}


def print_tables(rows: list[dict], peer_rows: list[dict], device) -> None:
    from harness.trace.peer import peer_info

    info = peer_info()
    print(
        f"device: {device.device.name} ({device.platform.version}); peer: Embree {info.get('version', '?')} from C++ "
        f"({info.get('isa', '?').split()[-1] if info.get('isa') else '?'}, all cores, timed in C++)"
    )
    print("Embree modes (Mrays/s, median of the frames' traces; * = fastest, the peer of the table below):")
    print(f"{'scene':13s} {'mode':18s} {'Mrays/s':>8s} {'BVH s':>7s} {'MB':>8s} {'B/tri':>6s}  call")
    for r in peer_rows:
        print(
            f"{r['scene']:13s} {r['mode'] + ('*' if r['best'] else ''):18s} {r['mrays']:8.2f} {r['build_s']:7.2f} "
            f"{r['bytes'] / 2**20:8.1f} {r['b_tri']:6.1f}  {r['call']}"
        )
    print(
        f"{'scene':13s} {'tris':>9s} {'layout':34s} {'grid':>11s} {'build s':>8s} {'fps':>6s} {'Mrays/s':>8s} "
        f"{'B/tri':>6s} {'best Embree':>18s} {'E Mrays/s':>9s} {'ours/E':>7s} {'top':>6s} {'leaves':>6s} {'entry':>6s} "
        f"{'loaded':>6s} {'tests':>6s} {'agree%':>8s}"
    )
    for r in rows:
        b = "-" if r["build_s"] is None else f"{r['build_s']:.3f}"
        print(
            f"{r['scene']:13s} {r['triangles']:9d} {r['layout']:34s} {r['res']:>11s} {b:>8s} "
            f"{r['fps']:6.2f} {r['mrays']:8.2f} {r['b_tri']:6.1f} {r['embree_mode']:>18s} {r['embree_mrays']:9.2f} "
            f"{r['ratio_best']:7.2f} {r['top']:6.1f} {r['leaves']:6.1f} {r['entries']:6.1f} {r['loaded']:6.1f} "
            f"{r['tests']:6.1f} {100 * r['agree']:8.4f}"
        )
    costed = [r for r in rows if "costs" in r]
    if costed:
        from harness.trace.costs import TERMS

        print("Where the time goes (ns per ray, harness.trace.costs; unacc.: the real trace beyond the ladder's sum):")
        print(f"{'scene':13s} {'layout':34s} {'trace':>7s} " + " ".join(f"{t[:10]:>10s}" for t in TERMS) + " unacc.")
        for r in costed:
            c = r["costs"]
            print(
                f"{r['scene']:13s} {r['layout']:34s} {c['full']:7.1f} "
                + " ".join(f"{c[t]:10.1f}" for t in TERMS)
                + f" {100 * c['unaccounted']:5.1f}%"
            )


def benchmark_command(args) -> int:
    from harness.cl import Device
    from harness.experiments.runner import RunContext

    cfg = render_config(args)
    device = Device(args.device)
    ctx = RunContext(cfg, device, run=None)  # no Run: the benchmark prints and records nothing
    rows, peer_rows = [], []
    for name in args.scenes:
        t0 = time.perf_counter()
        try:
            ours, theirs = bench_scene(ctx, name, args.scale, args.costs)
        except Exception as exc:  # one scene's failure (e.g. out of memory) must not lose the others
            print(f"[{name}: failed: {type(exc).__name__}: {exc}]", flush=True)
            continue
        rows += ours
        peer_rows += theirs
        print(f"[{name}: {time.perf_counter() - t0:.0f} s]", flush=True)
    print_tables(rows, peer_rows, device)
    return 0
