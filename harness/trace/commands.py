"""`python -m harness render` and `python -m harness trace` (registered by harness/cli.py).

render: one frame of a scene at --size (1024 as in the paper) with the scene's effects, written as
an 8-bit PNG (--out) and, with --exr, a float EXR of depth and triangle ids.
trace:  a caller's rays (rays.npz: origins, directions (N x 3), optional tmin, tmax) through the
scene's grid; writes hits.npz (t: inf on a miss, prim: -1 on a miss, u, v, and the counters).
Heavy imports stay inside the functions (see harness/cli.py).
"""

from __future__ import annotations

from pathlib import Path

from harness.options import ALL_LAYOUTS, INTERSECTIONS, OVERLAPS, SKIP_BLOCKS, SLICE_CULLS, SLICE_PACKETS, TRAVERSALS


def _common(p) -> None:
    p.add_argument("--scene", required=True, help="stand-in, hard case or mesh file path")
    p.add_argument("--scale", type=float, default=1.0, help="stand-in size relative to the paper (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--layout", choices=ALL_LAYOUTS, default="compressed")
    p.add_argument("--device", default=None, help="OpenCL device spec (default: PoCL CPU)")
    p.add_argument(
        "--intersect",
        choices=INTERSECTIONS,
        default=None,
        help="ray-triangle test: mt (float32, the paper; the default), watertight (Woop et al. 2013), "
        "mt64 (float64; the default for scenes beyond float32, see harness.trace.precision)",
    )
    p.add_argument(
        "--traversal",
        choices=TRAVERSALS,
        default="dda",
        help="grid walk: dda (incremental, the paper), robust (recomputed, never steps back) or "
        "slices (8 or 16 coherent rays slice by slice, beyond the paper); every --intersect test runs on each",
    )
    p.add_argument("--overlap", choices=OVERLAPS, default="exact", help="triangle-cell test of the build")
    p.add_argument(
        "--skip",
        type=int,
        choices=SKIP_BLOCKS,
        default=0,
        help="empty-space skipping over blocks of this many cells per edge (0: off, the paper's walk; dda or slices)",
    )
    p.add_argument(
        "--packet",
        type=int,
        choices=SLICE_PACKETS,
        default=None,
        help="rays per packet of the slice walk (default 8; the dda walk always uses 8)",
    )
    p.add_argument(
        "--cull",
        choices=SLICE_CULLS,
        default=None,
        help="the slice walk's cull of a cell's triangles: bounds (default; loads each triangle), "
        "boxes (boxed references, 8 B per reference of L) or bins (binned references, 2 B per reference)",
    )


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="render a scene's frame through its grid (PNG, optional EXR)")
    _common(p)
    p.add_argument("--size", type=int, default=1024, help="image width and height (default 1024)")
    p.add_argument("--effects", default=None, help="comma list overriding the scene's effects (diffuse,shadows,ao:8)")
    p.add_argument("--out", required=True, help="output PNG path")
    p.add_argument("--exr", default=None, help="also write depth and triangle ids to this EXR")
    p.set_defaults(func=render_command)

    p = subparsers.add_parser("trace", help="trace rays.npz through a scene's grid into hits.npz")
    _common(p)
    p.add_argument("--rays", required=True, help="rays.npz with origins, directions, optional tmin, tmax")
    p.add_argument("--out", required=True, help="output hits.npz path")
    p.set_defaults(func=trace_command)


def _scene_and_grid(args, origins=None):
    """The scene, device and grid; sets args.intersect (mt, or mt64 for a scene beyond float32, said
    on stderr) before the build, so a scene no test can trace is refused before the work."""
    import numpy as np

    from harness.cl import Device
    from harness.errors import warn
    from harness.grids.build import build_grid
    from harness.scenes import load_scene
    from harness.trace.precision import choose_intersect

    scene = load_scene(args.scene, scale=args.scale, seed=args.seed)
    if origins is None:  # a render's rays start at the camera
        origins = np.asarray([scene.camera.eye], np.float64)
    args.intersect, note = choose_intersect(scene.mesh, args.intersect, origins)
    if note:
        warn(note)
    device = Device(args.device)
    grid = build_grid(device, scene.mesh, args.layout, overlap=args.overlap).grid
    return scene, device, grid


def _trace_options(args):
    """The tracer's options from the flags; --packet and --cull apply to the slice walk only
    (elsewhere the device's packet and the bounds cull stand)."""
    from harness.errors import GridbenchError
    from harness.options import TraceOptions

    for flag, value in (("--packet", args.packet), ("--cull", args.cull)):
        if value is not None and args.traversal != "slices":
            raise GridbenchError(f"{flag} {value} needs --traversal slices (got {args.traversal})")
    return TraceOptions(args.intersect, args.traversal, args.packet, args.skip, args.cull or "bounds")


def render_command(args) -> int:
    from harness.errors import GridbenchError
    from harness.limits import check_size
    from harness.outputs import write_all
    from harness.trace.images import check_image_path, exr_writer, png_writer
    from harness.trace.shading import Renderer

    check_size("--size", args.size)
    inputs = [("--scene", args.scene)]
    check_image_path(args.out, "--out", inputs)  # before the work: a bad path fails now, not after the frame
    if args.exr:
        check_image_path(args.exr, "--exr", inputs)
        if Path(args.exr).resolve() == Path(args.out).resolve():
            raise GridbenchError(f"--exr {args.exr} is the same file as --out")
    scene, device, grid = _scene_and_grid(args)
    effects = args.effects.split(",") if args.effects else scene.effects
    r = Renderer(device, scene.mesh, grid, scene.camera, scene.light, effects, args.size, options=_trace_options(args))
    frame = r.render()
    images = [(args.out, png_writer(frame.rgba))]
    if args.exr:
        images.append((args.exr, exr_writer(frame.depth, frame.prim)))
    write_all(images, "image")  # both images or neither
    stages = ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in frame.stage_seconds.items())
    print(
        f"{scene.name}: {args.size}x{args.size}, {args.layout}, {args.intersect}/{args.traversal}/{args.overlap}, "
        f"effects {'+'.join(r.effects.names)}; "
        f"{stages}; rays {frame.rays}; wrote {args.out}"
    )
    return 0


def trace_command(args) -> int:
    from harness.outputs import check_output
    from harness.trace.rays import load_rays, save_hits
    from harness.trace.tracer import GridTracer

    check_output(args.out, "--out", [("--rays", args.rays), ("--scene", args.scene)])
    rays = load_rays(args.rays)
    scene, device, grid = _scene_and_grid(args, rays.origins)
    hits = GridTracer(device, scene.mesh, grid, _trace_options(args)).trace(rays)
    save_hits(hits, args.out)
    print(
        f"{scene.name}: traced {rays.n} rays through the {args.layout} grid "
        f"({args.intersect}, {args.traversal}, {args.overlap}), "
        f"{int((hits.prim >= 0).sum())} hits; wrote {args.out}"
    )
    return 0
