"""`python -m harness devices` and `python -m harness tune`: the OpenCL devices, and their tuning measured.

`devices` lists every device with the spec to type for it (`--device`, `run.device`,
PYOPENCL_CTX) and the tuning (`harness.cl.Tuning`) the harness uses on it.

`tune` times the project's variants on one device or several, interleaved round by round in one process
(a shared machine's speed drifts within minutes, so only ratios measured together mean
anything): the builds (compressed and rank) with each work-group of the data-parallel build
kernels and each FILLOFFSETS shape, then the trace of one scene's primary rays by the one-ray
kernel at several work-group sizes, the 8-ray packet kernel and the 8- and 16-ray slice walks. It
prints medians, each variant's ratio to the fastest, and marks the variant the device's tuning
picks, so a tuning choice can be checked (the goal: the default close to the fastest).
Hits of the one-ray and packet kernels are checked equal before anything is timed.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import asdict, replace

from harness.options import TraceOptions


def register(sub) -> None:
    p = sub.add_parser("devices", help="list the OpenCL devices, the names to choose them by, and their tuning")
    p.set_defaults(func=run_devices)
    t = sub.add_parser("tune", help="time build and trace variants on one device, interleaved (A/B in one process)")
    t.add_argument(
        "--device",
        default=None,
        help="OpenCL device, or several comma-separated (pocl,intel), interleaved (default PoCL)",
    )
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
    from harness.cl import Device, device_kind, device_list

    rows = device_list()
    if not rows:
        print("no OpenCL device found")
        return 1
    for spec, d in rows:
        t = Device(spec.split()[0]).tuning
        print(
            f"{spec:14s} {d.platform.name} / {d.name} ({device_kind(d)}, {d.max_compute_units} units, "
            f"{d.platform.version})"
        )
        print(
            f"{'':14s} tuning {t.family}: build work-group {t.tri_wg}, FILLOFFSETS {t.fill_shape[0]} items x "
            f"{t.fill_shape[1]} windows, trace work-group {t.trace_local}, dda packet {t.dda_packet}, "
            f"slice packet {t.slice_packet}"
        )
    return 0


def _table(title: str, medians: dict[str, float], default: str, unit: str, higher_is_better: bool) -> list[str]:
    best = max(medians.values()) if higher_is_better else min(medians.values())
    out = [title]
    for name, v in medians.items():
        ratio = v / best if higher_is_better else best / v
        out.append(
            f"  {name:34s} {v:10.3f} {unit:8s} {100 * ratio:6.1f} % of the fastest"
            + ("   <- default" if name == default else "")
        )
    return out


def build_variants(device) -> tuple[dict, str]:
    """Tunings to time the builds with: each build work-group at the device's FILLOFFSETS shape,
    and each FILLOFFSETS shape at its work-group; and the name of the device's own."""
    base = device.tuning
    pairs = [(wg, base.fill_shape) for wg in sorted({base.tri_wg, 8, 16, 64})]
    pairs += [(base.tri_wg, fs) for fs in sorted({(8, 4), (16, 4), (64, 16)} - {base.fill_shape})]
    return (
        {f"wg{wg} fill{fs[0]}x{fs[1]}": replace(base, tri_wg=wg, fill_shape=fs) for wg, fs in pairs},
        f"wg{base.tri_wg} fill{base.fill_shape[0]}x{base.fill_shape[1]}",
    )


def tune_builds(devices, mesh, rounds: int) -> dict[str, tuple[dict[str, dict[str, float]], str]]:
    """Per device: median stage times (ms) of the compressed + rank builds per tuning variant
    ("total" is their sum), all devices and variants interleaved round by round."""
    from harness.grids.build import build_grid
    from harness.grids.stages import DeviceMesh

    plan = {d.label: (d, DeviceMesh(d, mesh), *build_variants(d)) for d in devices}
    runs: dict = {(lab, name): [] for lab, (_, _, vs, _) in plan.items() for name in vs}
    for r in range(rounds + 1):  # round 0 compiles every program (not timed)
        for lab, (d, dmesh, variants, _) in plan.items():
            base = d.tuning
            try:
                for name, t in variants.items():
                    d.tuning = t
                    stages: dict[str, float] = {}
                    for layout in ("compressed", "rank"):
                        for k, v in build_grid(d, dmesh, layout).stage_seconds.items():
                            stages[f"{layout}:{k}"] = v * 1e3
                    stages["total"] = sum(stages.values())
                    if r:
                        runs[(lab, name)].append(stages)
            finally:
                d.tuning = base
    out = {}
    for lab, (_, _, variants, default) in plan.items():
        med = {
            name: {k: statistics.median(run[k] for run in runs[(lab, name)]) for k in runs[(lab, name)][0]}
            for name in variants
        }
        out[lab] = (med, default)
    return out


TRACE_VARIANTS: dict[str, tuple[TraceOptions, int | None]] = {  # name -> (options, work-group; None: the device's)
    "dda one-ray wg16": (TraceOptions(packet=1), 16),
    "dda one-ray wg64": (TraceOptions(packet=1), 64),
    "dda one-ray wg128": (TraceOptions(packet=1), 128),
    "dda packet8 wg64": (TraceOptions(packet=8), 64),
    "robust one-ray wg64": (TraceOptions(traversal="robust", packet=1), 64),
    "robust packet8 wg64": (TraceOptions(traversal="robust", packet=8), 64),
}


def trace_variants(skip: int) -> dict[str, tuple[TraceOptions, int | None]]:
    """The paper's walks (TRACE_VARIANTS) and the 8- and 16-ray slice walks skipping skip^3 blocks."""
    variants = dict(TRACE_VARIANTS)
    for p in (8, 16):
        variants[f"slices{p}+skip{skip}"] = (TraceOptions(traversal="slices", packet=p, skip=skip), None)
    return variants


def tune_traces(
    devices, scene, size: int, rounds: int, variants: dict[str, tuple[TraceOptions, int | None]]
) -> dict[str, tuple[dict[str, float], str]]:
    """Per device: median Mrays/s of the primary rays (compressed grid) per trace variant, all
    devices and variants interleaved frame by frame; the one-ray and packet kernels' hits are
    checked equal first. A device's variants share one upload of its triangles and grid (at Lucy's
    28 M triangles each copy is 1.5 GB: eight per device were what ran two devices out of memory)."""
    import numpy as np

    from harness.cl import StageTimes
    from harness.grids.build import build_grid
    from harness.trace.shading import Renderer

    plan = {}
    for d in devices:
        grid = build_grid(d, scene.mesh, "compressed").grid
        shared: dict = {}  # the device buffers of this mesh and grid, uploaded once (GridTracer's `shared`)
        t = d.tuning
        default = f"dda one-ray wg{t.trace_local}" if t.dda_packet == 1 else f"dda packet8 wg{t.trace_local}"
        renderers, hits = {}, {}
        for name, (options, local_size) in variants.items():
            r = Renderer(
                d,
                scene.mesh,
                grid,
                scene.camera,
                scene.light,
                ("diffuse",),
                size,
                local_size=local_size,
                options=options,
                shared=shared,
            )
            hits[name] = r.render().hits  # compiles, and is the frame checked below
            renderers[name] = r
        for name in variants:
            walk = name.split()[0]
            if walk in ("dda", "robust") and name != f"{walk} one-ray wg64" and f"{walk} one-ray wg64" in hits:
                ref = hits[f"{walk} one-ray wg64"]
                if not (np.array_equal(hits[name].prim, ref.prim) and np.array_equal(hits[name].t, ref.t)):
                    raise RuntimeError(f"{name}: hits differ from the one-ray kernel's on {d.label}")
        plan[d.label] = (renderers, default)
    times: dict = {(lab, name): [] for lab, (rs, _) in plan.items() for name in rs}
    for _ in range(rounds):
        for lab, (renderers, _) in plan.items():
            for name, r in renderers.items():
                st = StageTimes()
                r.launch(st)
                times[(lab, name)].append(r.n / st.seconds()["trace_primary"] / 1e6)
    return {
        lab: ({name: statistics.median(times[(lab, name)]) for name in rs}, default)
        for lab, (rs, default) in plan.items()
    }


def run_tune(args) -> int:
    from harness.cl import Device
    from harness.errors import GridbenchError
    from harness.experiments.runner import device_specs
    from harness.scenes import load_scene

    if not 1 <= args.rounds <= 1000:
        raise GridbenchError(f"--rounds must be 1 to 1000, got {args.rounds}")
    devices = [Device(s or None) for s in device_specs(args.device or "")]
    if len({d.label for d in devices}) < len(devices):
        raise GridbenchError(f"--device {args.device!r} names one device twice")
    scene = load_scene(args.scene, scale=args.scale)
    for d in devices:
        print(f"device {d.label}: {d.platform.name} / {d.device.name}; tuning {d.tuning.family}")
    print(f"{scene.name} ({scene.mesh.n_triangles} triangles), {args.rounds} interleaved rounds")
    out = {
        "scene": scene.name,
        "triangles": scene.mesh.n_triangles,
        "rounds": args.rounds,
        "devices": {d.label: {"testbed": d.testbed(), "tuning": asdict(d.tuning)} for d in devices},
    }
    if not args.no_build:
        for lab, (med, default) in tune_builds(devices, scene.mesh, args.rounds).items():
            totals = {name: m["total"] for name, m in med.items()}
            print("\n".join(_table(f"{lab}: build, compressed + rank (median total)", totals, default, "ms", False)))
            print(
                f"  {lab} default, stages (ms): "
                + ", ".join(f"{k} {v:.1f}" for k, v in med[default].items() if k != "total" and v >= 0.05),
                flush=True,
            )
            out["devices"][lab]["build_ms"] = med
    if not args.no_trace:
        traces = tune_traces(devices, scene, args.size, args.rounds, trace_variants(args.skip))
        for lab, (mrays, default) in traces.items():
            print(
                "\n".join(
                    _table(
                        f"{lab}: trace, {args.size}x{args.size} primary rays, compressed (median)",
                        mrays,
                        default,
                        "Mrays/s",
                        True,
                    )
                )
            )
            out["devices"][lab]["trace_mrays"] = mrays
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0
