"""`python -m harness devices` and `python -m harness tune`: the OpenCL devices, and their tuning measured.

`devices` lists every device with the spec to type for it (`--device`, `run.device`,
PYOPENCL_CTX) and the tuning (`harness.cl.Tuning`) the harness uses on it.

`tune` times the project's variants on one device, interleaved round by round in one process
(this machine's speed drifts by 10-20 % within minutes, so only ratios measured together mean
anything): the builds (compressed and rank) with each work-group of the data-parallel build
kernels and each FILLOFFSETS shape, then the trace of one scene's primary rays by the one-ray
kernel at several work-group sizes, the 8-ray packet kernel and the 8- and 16-ray slice walks. It
prints medians, each variant's ratio to the fastest, and marks the variant the device's tuning
picks, so a tuning choice can be checked (the goal: the default within 10 % of the fastest).
Hits of the one-ray and packet kernels are checked equal before anything is timed.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import asdict, replace


def register(sub) -> None:
    p = sub.add_parser("devices", help="list the OpenCL devices, the names to choose them by, and their tuning")
    p.set_defaults(func=run_devices)
    t = sub.add_parser("tune", help="time build and trace variants on one device, interleaved (A/B in one process)")
    t.add_argument("--device", default=None, help="OpenCL device (default PoCL; see `devices`)")
    t.add_argument("--scene", default="buddha", help="scene name or mesh file")
    t.add_argument("--scale", type=float, default=0.1, help="triangle-count scale of a stand-in")
    t.add_argument("--size", type=int, default=512, help="image edge of the traced frame")
    t.add_argument("--rounds", type=int, default=3, help="interleaved rounds (medians over them)")
    t.add_argument("--skip", type=int, default=4, help="block edge the slice walk skips (as render.slices)")
    t.add_argument("--no-build", action="store_true", help="time the trace variants only")
    t.add_argument("--no-trace", action="store_true", help="time the build variants only")
    t.add_argument("--json", metavar="FILE", help="also write the medians as JSON")
    t.set_defaults(func=run_tune)


def run_devices(args) -> int:
    from harness.cl import Device, device_list, device_kind
    rows = device_list()
    if not rows:
        print("no OpenCL device found")
        return 1
    for spec, d in rows:
        t = Device(spec.split()[0]).tuning
        print(f"{spec:14s} {d.platform.name} / {d.name} ({device_kind(d)}, {d.max_compute_units} units, "
              f"{d.platform.version})")
        print(f"{'':14s} tuning {t.family}: build work-group {t.tri_wg}, FILLOFFSETS {t.fill_shape[0]} items x "
              f"{t.fill_shape[1]} windows, trace work-group {t.trace_local}, dda packet {t.dda_packet}, "
              f"slice packet {t.slice_packet}")
    return 0


def _table(title: str, medians: dict[str, float], default: str, unit: str, higher_is_better: bool) -> list[str]:
    best = max(medians.values()) if higher_is_better else min(medians.values())
    out = [title]
    for name, v in medians.items():
        ratio = v / best if higher_is_better else best / v
        out.append(f"  {name:34s} {v:10.3f} {unit:8s} {100 * ratio:6.1f} % of the fastest"
                   + ("   <- default" if name == default else ""))
    return out


def tune_builds(device, mesh, rounds: int) -> tuple[dict[str, float], str]:
    """Median total build time (ms) of compressed + rank per (build work-group, FILLOFFSETS shape)."""
    from harness.grids.build import DeviceMesh, build_grid
    base = device.tuning
    pairs = [(wg, base.fill_shape) for wg in sorted({base.tri_wg, 8, 16, 64})]
    pairs += [(base.tri_wg, fs) for fs in sorted({(8, 4), (16, 4), (64, 16)} - {base.fill_shape})]
    variants = {f"wg{wg} fill{fs[0]}x{fs[1]}": replace(base, tri_wg=wg, fill_shape=fs) for wg, fs in pairs}
    default = f"wg{base.tri_wg} fill{base.fill_shape[0]}x{base.fill_shape[1]}"
    dmesh = DeviceMesh(device, mesh)
    times: dict[str, list[float]] = {k: [] for k in variants}
    try:
        for r in range(rounds + 1):  # round 0 compiles every program (not timed)
            for name, t in variants.items():
                device.tuning = t
                total = sum(build_grid(device, dmesh, layout).total_seconds for layout in ("compressed", "rank"))
                if r:
                    times[name].append(total * 1e3)
    finally:
        device.tuning = base
    return {k: statistics.median(v) for k, v in times.items()}, default


def tune_traces(device, scene, size: int, rounds: int, skip: int) -> tuple[dict[str, float], str]:
    """Median Mrays/s of the primary rays per trace variant (compressed grid)."""
    import numpy as np

    from harness.cl import StageTimes
    from harness.grids.build import build_grid
    from harness.trace.shading import Renderer
    grid = build_grid(device, scene.mesh, "compressed").grid
    t = device.tuning
    variants = {f"dda one-ray wg{ls}": dict(packet=1, local_size=ls) for ls in (16, 64, 128)}
    variants["dda packet8 wg64"] = dict(packet=8, local_size=64)
    for p in (8, 16):
        variants[f"slices{p}+skip{skip}"] = dict(traversal="slices", packet=p, skip=skip)
    default = f"dda one-ray wg{t.trace_local}" if t.dda_packet == 1 else f"dda packet8 wg{t.trace_local}"
    renderers, hits = {}, {}
    for name, kw in variants.items():
        r = Renderer(device, scene.mesh, grid, scene.camera, scene.light, ("diffuse",), size, **kw)
        hits[name] = r.render().hits  # compiles, and is the frame checked below
        renderers[name] = r
    ref = hits["dda one-ray wg64"]
    for name in ("dda one-ray wg16", "dda one-ray wg128", "dda packet8 wg64"):
        if not (np.array_equal(hits[name].prim, ref.prim) and np.array_equal(hits[name].t, ref.t)):
            raise RuntimeError(f"{name}: hits differ from the one-ray kernel's on {device.label}")
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(rounds):
        for name, r in renderers.items():
            st = StageTimes()
            r.launch(st)
            times[name].append(r.n / st.seconds()["trace_primary"] / 1e6)
    return {k: statistics.median(v) for k, v in times.items()}, default


def run_tune(args) -> int:
    from harness.cl import Device
    from harness.errors import GridbenchError
    from harness.scenes import load_scene
    if not 1 <= args.rounds <= 1000:
        raise GridbenchError(f"--rounds must be 1 to 1000, got {args.rounds}")
    device = Device(args.device)
    scene = load_scene(args.scene, scale=args.scale)
    print(f"device {device.label}: {device.platform.name} / {device.device.name}; tuning {device.tuning.family}; "
          f"{scene.name} ({scene.mesh.n_triangles} triangles), {args.rounds} interleaved rounds")
    out = {"device": device.testbed(), "tuning": asdict(device.tuning), "scene": scene.name,
           "triangles": scene.mesh.n_triangles}
    if not args.no_build:
        med, default = tune_builds(device, scene.mesh, args.rounds)
        print("\n".join(_table("build, compressed + rank (median total)", med, default, "ms", False)), flush=True)
        out["build_ms"] = med
    if not args.no_trace:
        med, default = tune_traces(device, scene, args.size, args.rounds, args.skip)
        print("\n".join(_table(f"trace, {args.size}x{args.size} primary rays, compressed (median)", med, default,
                               "Mrays/s", True)))
        out["trace_mrays"] = med
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0
