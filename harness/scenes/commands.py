"""The scene commands: `scenes` (list every scene), `scene NAME --export out.ply`, `calibrate` (the
stand-ins' grids beside the paper's Table 2) and `pictures` (an Embree picture of each stand-in)."""

from __future__ import annotations

import functools
from pathlib import Path

from harness.errors import GridbenchError


def register(sub) -> None:
    p = sub.add_parser("scenes", help="list the scenes: triangles, vertices, bounds, memory, cache state")
    p.add_argument("--scale", type=float, default=1.0, help="stand-in triangle count multiplier (default 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--no-generate",
        action="store_true",
        help="do not generate stand-ins that are not cached (show their target counts only)",
    )
    p.set_defaults(func=cmd_scenes)
    q = sub.add_parser("scene", help="generate or load one scene and export it as a mesh file")
    q.add_argument("name", help="a scene name (see `scenes`) or a mesh file path")
    q.add_argument("--export", required=True, help="output mesh file (.ply, .obj, .stl, .glb)")
    q.add_argument("--scale", type=float, default=1.0)
    q.add_argument("--seed", type=int, default=0)
    q.set_defaults(func=cmd_scene)
    c = sub.add_parser("calibrate", help="grid memory of the stand-ins beside the paper's Table 2 (numpy, no OpenCL)")
    c.add_argument("names", nargs="*", help="stand-ins to calibrate (default: all five)")
    c.add_argument("--scale", type=float, default=1.0, help="stand-in triangle count multiplier (default 1)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--no-nh", action="store_true", help="estimate NH by the non-empty count (fast)")
    c.set_defaults(func=cmd_calibrate)
    pic = sub.add_parser("pictures", help="trace each stand-in with Embree from its camera and save a PNG")
    pic.add_argument("names", nargs="*", help="scenes or mesh files (default: the five stand-ins)")
    pic.add_argument("--size", type=int, default=512, help="image edge in pixels (default 512)")
    pic.add_argument("--scale", type=float, default=1.0, help="stand-in triangle count multiplier (default 1)")
    pic.add_argument("--out", type=Path, help="folder for <name>.png (default reports/standins)")
    pic.set_defaults(func=cmd_pictures)


def cmd_scenes(args) -> int:
    from harness.scenes import GENERATOR_VERSION, SCENES, STANDINS, load_scene, scene_memory_bytes, standin_count
    from harness.scenes.cache import cache_path

    print(
        f"{'scene':<22}{'kind':<10}{'triangles':>11}{'vertices':>11}  {'bounding box (lo .. hi)':<52}"
        f"{'scene MB':>9}  cache"
    )
    for name in SCENES:
        kind = "stand-in" if name in STANDINS else "hard case"
        state = "-"
        if name in STANDINS:
            path = cache_path(name, GENERATOR_VERSION, args.scale, args.seed)
            state = "cached" if path.is_file() else "not cached"
            if state == "not cached" and args.no_generate:
                print(f"{name:<22}{kind:<10}{standin_count(name, args.scale):>11}{'?':>11}  {'?':<52}{'?':>9}  {state}")
                continue
        scene = load_scene(name, scale=args.scale, seed=args.seed, progress=True)
        if name in STANDINS and not scene.from_cache:
            state = f"generated ({scene.generation_seconds:.1f} s), now cached"
        m = scene.mesh
        lo, hi = m.bounds
        box = "(" + ", ".join(f"{x:.4g}" for x in lo) + ") .. (" + ", ".join(f"{x:.4g}" for x in hi) + ")"
        print(
            f"{name:<22}{kind:<10}{m.n_triangles:>11}{m.n_vertices:>11}  {box:<52}"
            f"{scene_memory_bytes(m) / 1e6:>9.2f}  {state}",
            flush=True,
        )
    return 0


def cmd_scene(args) -> int:
    import trimesh

    from harness.outputs import atomic_write, check_output
    from harness.scenes import load_scene

    out = Path(args.export)
    if out.suffix.lower() not in (".ply", ".obj", ".stl", ".glb"):
        raise GridbenchError(f"{out}: export format {out.suffix!r} not supported; use .ply, .obj, .stl or .glb")
    check_output(out, "--export", [("scene", args.name)])
    scene = load_scene(args.name, scale=args.scale, seed=args.seed, progress=True)
    m = scene.mesh
    tm = trimesh.Trimesh(m.vertices, m.faces, vertex_normals=m.normals, process=False)

    def write(tmp: Path) -> None:
        try:
            tm.export(str(tmp), file_type=out.suffix.lower()[1:])
        except OSError:
            raise
        except Exception as exc:
            raise GridbenchError(f"{out}: cannot write ({type(exc).__name__}: {exc})") from None

    atomic_write(out, write, "--export")
    print(f"wrote {out}: {m.n_triangles} triangles, {m.n_vertices} vertices ({scene.description})")
    return 0


def cmd_calibrate(args) -> int:
    from harness.paper_reference import paper_memory_ratio
    from harness.scenes import STANDINS, load_scene
    from harness.scenes.calibrate import CALIBRATION_RHO, HEADER, calibration_line, grid_stats

    names = args.names or list(STANDINS)
    unknown = [n for n in names if n not in STANDINS]
    if unknown:
        raise GridbenchError(
            f"calibrate: {', '.join(unknown)} is not a stand-in; the paper's Table 2 has {', '.join(STANDINS)}"
        )
    print(f"scale {args.scale:g}, rho {CALIBRATION_RHO:g}, exact overlap; memory in MB = 1e6 bytes")
    print(HEADER)
    for name in names:
        scene = load_scene(name, scale=args.scale, seed=args.seed, cache=True, progress=True)
        stats = grid_stats(scene.mesh, nh=not args.no_nh)
        print(calibration_line(scene, stats, paper_memory_ratio(name)), flush=True)
    return 0


def cmd_pictures(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from harness.limits import check_size
    from harness.outputs import atomic_write, check_folder
    from harness.scenes import STANDINS, load_scene
    from harness.scenes.pictures import PICTURES, render

    check_size("--size", args.size)
    out = check_folder(args.out or PICTURES, "--out")
    for name in args.names or list(STANDINS):
        scene = load_scene(name, scale=args.scale, progress=True)
        img, frac = render(scene, args.size)
        path = atomic_write(out / f"{scene.name}.png", functools.partial(plt.imsave, arr=img), "--out")
        print(f"{scene.name}: {scene.mesh.n_triangles} triangles, {frac:.1%} of pixels hit -> {path}", flush=True)
    return 0
