"""`python -m harness build`: build one scene's grid(s) and print what the paper measures."""

from __future__ import annotations

import json
import sys

from harness.options import ALL_LAYOUTS, LAYOUTS, OVERLAPS, ROW_ORDERS

MB = 1e6


def register(sub) -> None:
    p = sub.add_parser("build", help="build a scene's grid on OpenCL and print counts, memory and stage times")
    p.add_argument("--scene", required=True, help="scene name (see `scenes`) or a mesh file")
    p.add_argument("--scale", type=float, default=1.0, help="triangle-count scale of a stand-in")
    p.add_argument("--rho", type=float, default=5.0, help="grid density (paper: 5)")
    p.add_argument("--overlap", choices=OVERLAPS, default="exact")
    p.add_argument(
        "--layout",
        choices=(*ALL_LAYOUTS, "all"),
        action="append",
        help="layout(s) to build and time (repeatable; default compressed; all: the paper's three)",
    )
    p.add_argument("--row-order", choices=ROW_ORDERS, default="increasing")
    p.add_argument("--repeat", type=int, default=5, help="timed repeats after one warm-up")
    p.add_argument("--device", default=None, help="OpenCL device spec (default PoCL CPU; or PYOPENCL_CTX)")
    p.add_argument("--no-cpu-reference", action="store_true", help="skip the C++ FILLOFFSETS")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--export", metavar="GRID.npz", help="write the compressed grid's arrays")
    p.set_defaults(func=run)


def _layouts(arg) -> tuple[str, ...]:
    if not arg:
        return ("compressed",)
    return LAYOUTS if "all" in arg else tuple(dict.fromkeys(arg))


def run(args) -> int:
    from harness.cl import default_device
    from harness.grids.layouts import export_npz
    from harness.grids.summary import summarize_build
    from harness.limits import check_positive, check_repeats
    from harness.scenes import load_scene

    check_repeats("--repeat", args.repeat)
    check_positive("--rho", args.rho)
    layouts = _layouts(args.layout)
    if args.export:
        from harness.outputs import check_output

        check_output(args.export, "--export", [("--scene", args.scene)])
    if args.export and "compressed" not in layouts:
        layouts = ("compressed", *layouts)
    scene = load_scene(args.scene, scale=args.scale, progress=sys.stderr.isatty())
    summary, grids = summarize_build(
        default_device(args.device),
        scene.mesh,
        layouts,
        repeats=args.repeat,
        rho=args.rho,
        overlap=args.overlap,
        row_order=args.row_order,
        cpu_reference=not args.no_cpu_reference,
    )
    if args.export:
        export_npz(grids["compressed"], args.export)
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def format_summary(s: dict) -> str:
    mx, my, mz = s["resolution"]
    lines = [
        f"scene {s['scene']}: {s['triangles']:,} triangles, {s['vertices']:,} vertices (device: {s['device']})",
        f"grid {mx} x {my} x {mz} = {s['cells']:,} cells (rho {s['rho']}, overlap {s['overlap']})",
    ]
    if "nh" in s:
        lines.append(
            f"non-empty cells {s['non_empty']:,} ({100 * s['non_empty_fraction']:.1f}%), "
            f"NH {s['nh']:,} (capacity {s['capacity']:,}), row order {s['row_order']}"
        )
    lines.append(f"references NL {s['references']:,} ({s['references_per_triangle']:.2f} per triangle)")
    if "two_level" in s:
        t = s["two_level"]
        tx, ty, tz = t["top_resolution"]
        lines.append(
            f"two_level: top grid {tx} x {ty} x {tz}, {t['top_non_empty']:,} sub-grids (rho_leaf {t['rho_leaf']}), "
            f"{t['leaf_cells']:,} leaf cells, {t['leaf_non_empty']:,} non-empty, NL {t['references']:,}"
        )
    lines.append("memory (MB)      " + "".join(f"{k:>12}" for k in ("bits", "offsets", "cells", "references", "total")))
    for layout, parts in s["memory"].items():
        lines.append(
            f"  {layout:<14} "
            + "".join(
                f"{parts[k] / MB:12.3f}" if k in parts else f"{'-':>12}"
                for k in ("bits", "offsets", "cells", "references", "total")
            )
        )
    scene_mb = sum(s["scene_bytes"].values()) / MB
    lines.append(f"  scene          {scene_mb:.3f} MB")
    if "uncompressed_over_compressed" in s:
        lines.append(f"uncompressed / compressed = {s['uncompressed_over_compressed']:.2f}")
    for layout, stages in s["stages"].items():
        tot = stages["total"]["median"]
        rate = f", {s['triangles'] / tot / 1e6:.2f} M triangles/s" if tot else ""
        lines.append(f"{layout} build, ms (median / min / max of repeats){rate}")
        for name, st in stages.items():
            share = f"{100 * st['median'] / tot:5.1f}%" if name != "total" and tot else ""
            lines.append(
                f"  {name:<22}{1e3 * st['median']:10.2f}{1e3 * st['min']:10.2f}{1e3 * st['max']:10.2f}  {share}"
            )
    if "cpu_fill_offsets" in s:
        c = s["cpu_fill_offsets"]
        gpu = s["stages"]["compressed"]["fill_offsets"]["median"]
        lines.append(
            f"C++ fill_offsets (1 thread)  {1e3 * c['median']:10.2f}{1e3 * c['min']:10.2f}{1e3 * c['max']:10.2f}"
            f"  OpenCL/C++ = {gpu / c['median']:.2f} (same O and NH)"
        )
    return "\n".join(lines)
