"""Kernel warm-up: the run's OpenCL programs compiled on every core before the first scene.

PoCL compiles a program at its build and each of its kernels again at the first launch of each
local size, one after another in the calling process, and keeps both in its on-disk kernel cache
(POCL_CACHE_DIR, default ~/.cache/pocl), keyed by source, options and device. A run needs some
sixty programs (every layout, walk, intersection test, packet and effect it measures), and without
a warm-up the first scene pays for all of them on one core. Here a pool of one process per core
runs a job for every program the run's measurements will build (`JOBS`: a build of each layout, a
frame of each render variant, a trace of each accuracy variant, enumerated by the experiments' own
functions) on a small closed mesh, with the functions the measurements call, so the same programs
are built and the same kernels launched at the same local sizes and in the same size classes (a
frame of `render.size`^2 rays, a trace of the accuracy experiment's and the crack test's ray
counts); the run's own process then loads them from the cache. Build kernels launched once per
grid row compile for large grids (more rows than the limit below) in the run itself.

Builds come first and traces after (a trace job builds its grid, whose programs are then cached).
A stamp file in PoCL's cache records a finished warm-up of the same jobs, kernel sources and
device, so a run on a warm cache (or a resumed run) skips it.
Only PoCL is warmed: other runtimes keep no cache that another process would see, or keep one
that this code does not know (a device whose cache is off, POCL_KERNEL_CACHE=0, is not warmed
either).
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
from collections.abc import Iterable
from pathlib import Path

from harness import KERNELS
from harness.options import TraceOptions

MESH = "watertight_sphere"  # the jobs' mesh: small, closed, a camera that sees it
# PoCL compiles a kernel apart for launches of fewer than 65535 work-items ("smallgrid" in its
# cache) and for larger ones, so a trace job launches as many rays as the measurement it stands
# for, and builds run on the small mesh and on a stand-in of more triangles than that.
LARGE = ("conference", 0.25)

# A job is a tuple:
#   ("build", layout, overlap)                             build_grid of the layout on both meshes
#   ("frame", layout, overlap, TraceOptions, effects, size) one Renderer frame of size^2 pixels
#   ("trace", layout, overlap, TraceOptions, rays)         one GridTracer trace of that many rays
Job = tuple


def build_job(layout: str, overlap: str) -> Job:
    return ("build", layout, overlap)


def frame_job(layout: str, overlap: str, options: TraceOptions, effects: Iterable[str], size: int) -> Job:
    return ("frame", layout, overlap, options, tuple(effects), int(size))


def trace_job(layout: str, overlap: str, options: TraceOptions, rays: int) -> Job:
    return ("trace", layout, overlap, options, int(rays))


def build_jobs(cfg) -> list[Job]:
    """The build experiment's: every layout it builds (`builds.built_layouts`)."""
    from harness.experiments.builds import built_layouts

    return [build_job(layout, cfg.grid.overlap) for layout in built_layouts(cfg)]


def render_jobs(cfg) -> list[Job]:
    """The render experiment's: a frame of every variant (`render_variants.variants`) with the effects of
    every scene, on the build experiment's grids."""
    from harness.experiments.render_variants import variants

    effects = dict.fromkeys(tuple(entry.effects) for entry in cfg.scenes)
    overlap, size = cfg.grid.overlap, cfg.render.size
    return [
        frame_job(layout, overlap, options, fx, size) for _, layout, options in variants(cfg.render) for fx in effects
    ]


def accuracy_jobs(cfg) -> list[Job]:
    """The accuracy experiment's: a trace of every variant (`accuracy.combinations`) and of the
    float64 reference on its layout, of its size^2 rays and of each crack test's ray count."""
    from harness.experiments.accuracy import REFERENCE, combinations
    from harness.scenes import load_scene
    from harness.trace.cracks import crack_rays

    acc = cfg.accuracy
    counts = [acc.size * acc.size]
    if cfg.scenes:  # the crack test runs with the first scene's part
        counts += [crack_rays(load_scene(name).mesh, acc.crack_directions)[0].n for name in acc.crack_scenes]
    return [
        trace_job(acc.layout, overlap, TraceOptions.walk(walk, intersect), n)
        for intersect, walk, overlap in [*combinations(acc), REFERENCE]
        for n in dict.fromkeys(counts)
    ]


def figure1_jobs(cfg) -> list[Job]:
    """Figure 1's: the pictured frame, on the compressed grid with its scene's effects."""
    from harness.experiments.figure1 import figure1_scene

    name = figure1_scene(cfg)
    effects = next(entry.effects for entry in cfg.scenes if entry.name == name)
    return [frame_job("compressed", cfg.grid.overlap, TraceOptions(), effects, cfg.render.size)]


def sweep_jobs(cfg) -> list[Job]:
    """The Figure 5 sweep's: the compressed build, whose program has FILLOFFSETS."""
    return [build_job("compressed", cfg.grid.overlap)]


def scale_jobs(cfg) -> list[Job]:
    """The scale sweep's: each layout its variants trace, built, and each variant's trace of its
    size^2 rays (run lists of a large mesh take more id bits, a program of their own, compiled at
    first use)."""
    from harness.experiments.render_variants import variant_table

    table, overlap = variant_table(), cfg.grid.overlap
    wanted = [table[v] for v in cfg.scale.variants]
    builds = [build_job(layout, overlap) for layout in dict.fromkeys(layout for layout, _ in wanted)]
    return builds + [trace_job(layout, overlap, options, cfg.scale.size**2) for layout, options in wanted]


# Per measurement (harness.experiments.runner.MODULES), the jobs that build its programs.
JOBS = {
    "build": build_jobs,
    "render": render_jobs,
    "accuracy": accuracy_jobs,
    "figure1": figure1_jobs,
    "figure5": sweep_jobs,
    "scale": scale_jobs,
}


def jobs_for(cfg, measurements: Iterable[str]) -> list[Job]:
    return [job for m in measurements for job in JOBS[m](cfg)]


def ordered(jobs: Iterable[Job]) -> tuple[list[Job], list[Job]]:
    """(builds, traces) without repeats, each trace's grid build among the builds."""
    builds: dict[Job, None] = {}
    traces: dict[Job, None] = {}
    for job in jobs:
        builds[build_job(job[1], job[2])] = None
        if job[0] != "build":
            traces[job] = None
    return list(builds), list(traces)


def wanted(device) -> bool:
    """Whether warming helps on this device: PoCL with its kernel cache on."""
    return device.alias == "pocl" and os.environ.get("POCL_KERNEL_CACHE", "1") != "0"


def cache_dir() -> Path:
    """PoCL's kernel cache folder, found as PoCL finds it: POCL_CACHE_DIR, else
    $XDG_CACHE_HOME/pocl/kcache, else ~/.cache/pocl/kcache."""
    if os.environ.get("POCL_CACHE_DIR"):
        return Path(os.environ["POCL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pocl" / "kcache"


def stamp(device, jobs: Iterable[Job]) -> Path:
    """The file in PoCL's cache that says these jobs ran there on this device with these kernel
    sources: it goes when the cache goes, so a stamp never outlives the programs it vouches for."""
    text = "".join(f"{p.name}\n{p.read_text()}" for p in sorted(KERNELS.iterdir()) if p.is_file())
    ident = sorted(device.testbed().items())
    key = hashlib.sha256(repr((text, ident, sorted(map(repr, jobs)))).encode()).hexdigest()[:20]
    return cache_dir() / f"gridbench-warm-{key}"


def warm_kernels(device, spec: str | None, jobs: Iterable[Job], rho: float, row_order: str, workers: int = 0) -> int:
    """Run the jobs in `workers` processes (0: one per core) on device `spec` (`device`, this
    process's, names the stamp); the number of jobs run, 0 when the stamp says they already ran.
    The processes are spawned, not forked: a fork would copy this process's OpenCL state."""
    jobs = list(jobs)
    done = stamp(device, jobs)
    if done.exists():
        return 0
    builds, traces = ordered(jobs)
    n = workers or os.cpu_count() or 1
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(n, max(len(builds), len(traces), 1)), _start, (spec, rho, row_order)) as pool:
        for phase in (builds, traces):
            for _ in pool.imap_unordered(_run, phase):
                pass
    done.parent.mkdir(parents=True, exist_ok=True)
    done.write_text("".join(f"{job}\n" for job in builds + traces))
    return len(builds) + len(traces)


class Warmer:
    """One process's device, the jobs' mesh and the grids built so far: runs jobs."""

    def __init__(self, device, rho: float, row_order: str):
        from harness.scenes import load_scene

        self.device, self.rho, self.row_order = device, rho, row_order
        self.scene = load_scene(MESH)
        self.large = load_scene(LARGE[0], scale=LARGE[1])
        self.grids: dict[tuple[str, str], object] = {}

    def build(self, mesh, layout: str, overlap: str):
        from harness.grids.build import build_grid

        return build_grid(self.device, mesh, layout, rho=self.rho, overlap=overlap, row_order=self.row_order).grid

    def grid(self, layout: str, overlap: str):
        key = (layout, overlap)
        if key not in self.grids:
            self.grids[key] = self.build(self.scene.mesh, layout, overlap)
        return self.grids[key]

    def run(self, job: Job) -> None:
        import math

        import numpy as np

        from harness.trace.rays import camera_rays
        from harness.trace.shading import Renderer
        from harness.trace.tracer import GridTracer

        kind, layout, overlap, *rest = job
        grid, scene = self.grid(layout, overlap), self.scene
        if kind == "build":
            self.build(self.large.mesh, layout, overlap)
        elif kind == "frame":
            options, effects, size = rest
            Renderer(self.device, scene.mesh, grid, scene.camera, scene.light, effects, size, options=options).render()
        elif kind == "trace":
            options, n = rest
            side = math.isqrt(n - 1) + 1
            rays = camera_rays(scene.camera, side, side)[0].take(np.arange(n))
            GridTracer(self.device, scene.mesh, grid, options).trace(rays)


_WORKER: list[Warmer] = []  # the pool process's own


def _start(spec: str | None, rho: float, row_order: str) -> None:
    from harness.cl import Device

    _WORKER.append(Warmer(Device(spec), rho, row_order))


def _run(job: Job) -> None:
    _WORKER[0].run(job)
