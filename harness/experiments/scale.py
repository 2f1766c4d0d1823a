"""Experiment "scale": how build time, memory and trace speed grow with the model, past the paper's sizes.

One stand-in generator (`scale.scene`, a scan) at each size of `scale.triangles`; per size, one
structure at a time, each released before the next (the sizes are the point: nothing is held
that the current step does not need):
- the grid of each layout the traced variants need, built once (stage times, device time), then
  each variant of `scale.variants` on it (render variant names, e.g. "compressed" for the paper's
  walk): one warm-up trace and `scale.frames` timed traces of `scale.size`² primary rays (device
  time of the trace kernel), its device bytes per component (`GridTracer.footprint`) and its hits;
- Embree from C++ for each build of `scale.embree_modes` (default and compact BVH): its build
  time and its own count of bytes, and the coherent fast packets of 4, 8 and 16 rays timed
  (`measured_modes`); the structure's speed is its fastest mode's median.
Every step is a host-memory phase (rows host_peak_bytes, host_start_bytes: the process's
resident set at the step's peak and at the point's start, before the scene), and a step whose
measured cost (`harness.limits.STEPS`) would not fit this machine's memory is not run: the
structure gets a `does_not_fit` row naming the step's bytes, and its line ends there. Each
variant's hits are compared with Embree's default BVH (agreement rows), rays that hit counted.
"""

from __future__ import annotations

import statistics

import numpy as np

from harness import limits
from harness.errors import GridbenchError
from harness.experiments.render_variants import variant_table
from harness.host_memory import phase, release_free_memory, rss_bytes
from harness.optional import uses
from harness.paper_reference import paper_triangles
from harness.results import row

EXPERIMENT = "scale"
# the sweep's own steps in harness.limits.STEPS (its builds are the run's "build (<layout>)")
TRACE_STEP = "trace (one variant)"
EMBREE_STEPS = {False: "Embree BVH (default)", True: "Embree BVH (compact)"}


def sweep_points(cfg) -> list[str]:
    return [point_name(cfg.scale.scene, n) for n in cfg.scale.triangles]


def point_name(scene: str, n: int) -> str:
    return f"{scene}@{n}"


def parse_point(point: str) -> tuple[str, int]:
    name, n = point.rsplit("@", 1)
    return name, int(n)


def build_name(layout: str) -> str:
    """The rows of a layout's build: <layout>-build (the variant named <layout> is its paper walk)."""
    return f"{layout}-build"


def embree_structure(mode) -> str:
    """The name a BVH build goes by in the scale rows: embree-[robust-]<quality>[-compact]."""
    return f"embree-{'robust-' if mode.robust else ''}{mode.quality}" + ("-compact" if mode.compact else "")


def _fits(out: list[dict], point: str, structure: str, step: str, n: int) -> bool:
    """Whether `step` fits this machine's memory at n triangles; if not, the structure's
    does_not_fit row (the bytes the step would need) and False."""
    need = limits.step_bytes(step, n)
    if need <= limits.memory_bytes():
        return True
    out.append(row(EXPERIMENT, point, structure, "does_not_fit", need, "B"))
    return False


def _memory_rows(point: str, structure: str, step, base: int) -> list[dict]:
    return [
        row(EXPERIMENT, point, structure, "host_peak_bytes", step.peak, "B"),
        row(EXPERIMENT, point, structure, "host_start_bytes", base, "B"),
    ]


def _trace_rows(ctx, point: str, variant: str, grid, options, mesh, rays):
    from harness.cl import StageTimes
    from harness.trace.tracer import GridTracer

    scale = ctx.config.scale
    tracer = GridTracer(ctx.device, mesh, grid, options)
    device_rays = tracer.upload(rays)
    hits = tracer.trace(device_rays)  # warm-up (PoCL compiles per local size) and the compared hits
    assert hits.entries is not None and hits.tests is not None  # the grid tracer's hits carry counters
    out = [row(EXPERIMENT, point, variant, "rays", rays.n, "count")]
    out.append(row(EXPERIMENT, point, variant, "hits", int(np.count_nonzero(hits.prim >= 0)), "count"))
    out.append(row(EXPERIMENT, point, variant, "entries_per_ray", float(np.mean(hits.entries)), "mean"))
    out.append(row(EXPERIMENT, point, variant, "tris_per_ray", float(np.mean(hits.tests)), "mean"))
    for i in range(scale.frames):
        times = StageTimes()
        tracer.trace(device_rays, times)
        out.append(row(EXPERIMENT, point, variant, "trace_s", times.seconds()["trace_primary"], "s", i))
    setup = {"block_bits": tracer.block_bits_seconds, "ref_boxes": tracer.ref_boxes_seconds}
    setup.update(tracer.run_lists_seconds)
    out += [row(EXPERIMENT, point, variant, f"{k}_s", s, "s") for k, s in setup.items() if s]  # device time
    footprint = tracer.footprint()
    out += [row(EXPERIMENT, point, variant, f"bytes_device_{k}", b, "B") for k, b in footprint.items()]
    out.append(row(EXPERIMENT, point, variant, "bytes_device_total", sum(footprint.values()), "B"))
    return out, hits


def _grid_rows(ctx, point: str, layout: str, mesh, n: int, base: int, wanted, rays) -> tuple[list[dict], dict]:
    """The layout's build and each wanted variant's traces, the grid released after the last."""
    from harness.grids.build import build_grid
    from harness.grids.memory import grid_bytes

    cfg = ctx.config
    out: list[dict] = []
    hits: dict = {}
    build_step, built_as = f"build ({layout})", build_name(layout)
    if not _fits(out, point, built_as, build_step, n):
        out += [row(EXPERIMENT, point, v, "does_not_fit", limits.step_bytes(build_step, n), "B") for v, _ in wanted]
        return out, hits
    with phase(built_as) as step:
        built = build_grid(
            ctx.device, mesh, layout, rho=cfg.grid.rho, overlap=cfg.grid.overlap, row_order=cfg.grid.row_order
        )
    out += _memory_rows(point, built_as, step, base)
    out += [row(EXPERIMENT, point, built_as, f"stage_{k}_s", s, "s") for k, s in built.stage_seconds.items()]
    out.append(row(EXPERIMENT, point, built_as, "build_s", built.total_seconds, "s"))
    out.append(row(EXPERIMENT, point, built_as, "bytes_grid", sum(grid_bytes(built.grid).values()), "B"))
    for variant, options in wanted:
        if not _fits(out, point, variant, TRACE_STEP, n):
            continue
        release_free_memory()
        with phase(variant) as step:
            rows, hits[variant] = _trace_rows(ctx, point, variant, built.grid, options, mesh, rays)
        out += rows + _memory_rows(point, variant, step, base)
    del built
    release_free_memory()
    return out, hits


def _embree_rows(ctx, point: str, mesh, n: int, base: int, rays) -> tuple[list[dict], dict]:
    """Each BVH build of `scale.embree_modes`, alone: build, Embree's bytes, its coherent fast
    packets timed; structure `embree_structure`."""
    from harness.trace.peer import EmbreePeer, PeerMode, measured_modes

    scale = ctx.config.scale
    out: list[dict] = []
    hits: dict = {}
    modes = measured_modes(scale.embree_modes)
    for key in dict.fromkeys(m.scene_key for m in modes):
        robust, quality, compact = key
        first = next(m for m in modes if m.scene_key == key)
        structure = embree_structure(first)
        if not _fits(out, point, structure, EMBREE_STEPS[compact], n):
            continue
        release_free_memory()
        with phase(structure) as step:
            peer = EmbreePeer(mesh, robust, quality, compact=compact)
            medians = {}
            for mode in (m for m in modes if m.scene_key == key):
                hits.setdefault(structure, peer.run(mode, rays))  # warm-up; the first mode's hits compared
                times = []
                for i in range(scale.frames):
                    peer.run(mode, rays)
                    times.append(peer.last_seconds)
                    out.append(row(EXPERIMENT, point, mode.variant, "trace_s", peer.last_seconds, "s", i))
                medians[mode] = statistics.median(times)
            best: PeerMode = min(medians, key=medians.__getitem__)
            out += [
                row(EXPERIMENT, point, structure, "build_s", peer.build_seconds, "s"),
                row(EXPERIMENT, point, structure, "bytes_device_total", peer.memory_bytes, "B"),
                row(EXPERIMENT, point, structure, "rays", rays.n, "count"),
                row(EXPERIMENT, point, structure, "trace_s", medians[best], "s"),
                row(EXPERIMENT, point, structure, "fastest_packet", best.packet, "count"),
                row(EXPERIMENT, point, structure, "hits", int(np.count_nonzero(hits[structure].prim >= 0)), "count"),
            ]
            del peer
        out += _memory_rows(point, structure, step, base)
    return out, hits


def measure_point(ctx, point: str) -> list[dict]:
    from harness.scenes import load_scene
    from harness.trace.oracle import agreement
    from harness.trace.rays import camera_rays

    name, target = parse_point(point)
    cfg = ctx.config
    scale = cfg.scale
    base = rss_bytes()
    with phase("scene") as step:
        # its own steps are checked one at a time below, so only the scene's is checked here
        scene = load_scene(
            name, scale=target / paper_triangles(name), progress=ctx.progress, steps=(limits.SCENE_STEP,)
        )
    mesh, n = scene.mesh, scene.mesh.n_triangles
    out = [
        row(EXPERIMENT, point, "machine", "memory_bytes", limits.memory_bytes(), "B"),  # the budget each step met
        row(EXPERIMENT, point, "scene", "triangles", n, "count"),
        row(EXPERIMENT, point, "scene", "vertices", mesh.n_vertices, "count"),
        *_memory_rows(point, "scene", step, base),
    ]
    rays, _ = camera_rays(scene.camera, scale.size, scale.size)
    table = variant_table()
    hits: dict = {}
    for layout in dict.fromkeys(table[v][0] for v in scale.variants):
        wanted = [(v, table[v][1]) for v in scale.variants if table[v][0] == layout]
        rows, got = _grid_rows(ctx, point, layout, mesh, n, base, wanted, rays)
        out += rows
        hits.update(got)
    rows, theirs = _embree_rows(ctx, point, mesh, n, base, rays) if uses(ctx, "peer") else ([], {})
    out += rows
    reference = next(iter(theirs.values()), None)  # the default BVH's hits where it ran, else the compact's
    if reference is not None:
        diagonal = float(np.linalg.norm(np.ptp(np.asarray(mesh.vertices, np.float64), axis=0)))
        for variant, h in hits.items():
            share = agreement(h, reference, diagonal)["agree_share"]
            out.append(row(EXPERIMENT, point, variant, "agreement", share, "share"))
    return out


def check_section(where: str, section) -> None:
    """The [scale] section's names: a stand-in, render variants the sweep can trace, Embree modes,
    and sizes the stand-in can be made at and whose scene generation fits this machine."""
    from harness.scenes import STANDINS, check_standin_scale
    from harness.trace.peer import PeerMode

    if section.scene not in STANDINS:
        raise GridbenchError(f"{where}: scale.scene = {section.scene!r} is not a stand-in; choose from {STANDINS}")
    table = variant_table()
    for i, v in enumerate(section.variants):
        if v not in table:
            raise GridbenchError(
                f"{where}: scale.variants[{i}] = {v!r} is not a render variant of a one-level grid "
                f"(e.g. compressed, rank+slices8+skip4+boxes, rank+slices8+skip4+indexed+runs)"
            )
    for i, m in enumerate(section.embree_modes):
        try:
            PeerMode.parse(m)
        except GridbenchError as exc:
            raise GridbenchError(f"{where}: scale.embree_modes[{i}]: {exc}") from None
    for i, n in enumerate(section.triangles):
        what = f"{where}: scale.triangles[{i}] = {n:,} ({section.scene})"
        check_standin_scale(what, section.scene, n / paper_triangles(section.scene))
        step = limits.SCENE_STEP
        if limits.step_bytes(step, n) > limits.memory_bytes():
            raise GridbenchError(
                f"{what}: the step {step!r} alone would hold about {limits.step_bytes(step, n) / 2**30:.1f} GiB, "
                f"and this machine has {limits.memory_bytes() / 2**30:.1f} GiB; the most it fits here is "
                f"{limits.step_max_triangles(step):,} triangles"
            )
