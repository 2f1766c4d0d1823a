"""`python -m harness costs`: where a ray's time goes, measured by taking the walk apart.

The kernels' cost ladder (`TR_ABLATE`, kernels/trace_grid.h) compiles the same walk with one more
of its steps left out at each level: 1 no triangle tests, 2 no triangle loads, 3 no entry reads,
4 no cell lookups. Above level 0 nothing is hit, so every level traces the rays clipped at the
distance of their hit in the full trace (`clipped`): the walk then ends in the cell (or slice)
where the full walk found the hit, and visits the cells it visited (the slice walk: a subset, as
a clipped ray's last slice spans its segment up to the hit, not to the slab's exit plane). The
time between two levels is the cost of the step the upper one leaves out:

    tests = clipped - L1, triangle loads = L1 - L2, entry reads = L2 - L3,
    cell lookups = L3 - L4, walk = L4 (stepping, empty-space skips, ray set-up, packet bookkeeping)

so the terms sum to the clipped trace exactly; what the model does not account for is the
difference between the clipped trace and the real one (`unaccounted`), shown beside it. Every
level is timed in each round, rounds interleaved (this machine's speed drifts), medians of device
time; per step the time per unit of its counter (ns per test, per entry, per lookup) follows
from the per-ray counters (kernels/hit_record.h). Embree's fastest coherent packet mode on the
same rays is timed in the same rounds, its time per ray beside ours.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import numpy as np

from harness.options import TraceOptions

LEVELS = (1, 2, 3, 4)
TERMS = ("tests", "triangle loads", "entry reads", "cell lookups", "walk")


def metric(term: str) -> str:
    """The render experiment's row of a term (`render.costs`): cost_<term>_s."""
    return f"cost_{term.replace(' ', '_')}_s"


def clipped(rays, hits):
    """The rays with tmax at their hit distance (misses unchanged): the same walk, ending where
    the full trace's hit was found."""
    import dataclasses

    hit = hits.prim >= 0
    tmax = np.where(hit, np.nextafter(hits.t.astype(np.float32), np.float32(np.inf)), rays.tmax).astype(np.float32)
    return dataclasses.replace(rays, tmax=tmax)


@dataclass
class Split:
    """Median device seconds of the full trace, the clipped one and each ladder level, and the
    per-ray counters of the full trace."""

    rays: int
    full: float
    clipped: float
    levels: dict[int, float]
    cells: float
    entries: float
    tests: float

    def terms(self) -> dict[str, float]:
        """Seconds of each step (`TERMS`), summing to the clipped trace."""
        t = [self.clipped, *(self.levels[k] for k in LEVELS)]
        return {**{name: t[i] - t[i + 1] for i, name in enumerate(TERMS[:-1])}, "walk": t[-1]}

    def ns_per_ray(self) -> dict[str, float]:
        """Each term's and the full trace's ("full") nanoseconds per ray."""
        return {k: x / self.rays * 1e9 for k, x in {**self.terms(), "full": self.full}.items()}

    @property
    def unaccounted(self) -> float:
        """Share of the real trace the ladder does not cover (the clipped trace's difference)."""
        return (self.full - self.clipped) / self.full

    def per_unit_ns(self) -> dict[str, float | None]:
        """ns per test, per entry read, per cell lookup (the term over its counter's total)."""
        terms, n = self.terms(), self.rays
        units = {"tests": self.tests, "entry reads": self.entries, "cell lookups": self.cells}
        return {k: (terms[k] / (c * n) * 1e9 if c else None) for k, c in units.items()}


def measure(device, mesh, grid, options: TraceOptions, rays, rounds: int = 5, shared=None) -> Split:
    """The ladder of one variant on these rays (`shared`: the device buffers its tracers share)."""
    from harness.cl import StageTimes
    from harness.trace.tracer import GridTracer

    shared = {} if shared is None else shared
    full = GridTracer(device, mesh, grid, options, shared=shared)  # set-up (block bits, boxes) made here
    ladder = {k: GridTracer(device, mesh, grid, options, defines={"TR_ABLATE": k}, shared=shared) for k in LEVELS}
    rays_d = full.upload(rays)
    hits = full.trace(rays_d)  # warm-up, and the distances the clipped rays end at
    clip_d = full.upload(clipped(rays, hits))
    for tracer in ladder.values():
        tracer.trace(clip_d)  # warm-up: compiled and paged in
    runs: dict[object, list[float]] = {}

    def timed(key, tracer, r):
        times = StageTimes()
        tracer.trace(r, times)
        runs.setdefault(key, []).append(times.seconds()["trace_primary"])

    for _ in range(rounds):
        timed("full", full, rays_d)
        timed("clipped", full, clip_d)
        for k, tracer in ladder.items():
            timed(k, tracer, clip_d)
    med = {k: statistics.median(v) for k, v in runs.items()}
    assert hits.cells is not None and hits.entries is not None and hits.tests is not None
    return Split(
        rays.n,
        med["full"],
        med["clipped"],
        {k: med[k] for k in LEVELS},
        float(np.mean(hits.cells)),
        float(np.mean(hits.entries)),
        float(np.mean(hits.tests)),
    )


def embree_ns_per_ray(mesh, rays, rounds: int) -> tuple[str, float]:
    """Embree's fastest coherent fast mode on its default BVH (4, 8 and 16-ray packets), ns per ray."""
    from harness.trace.peer import PeerScenes, measured_modes

    peers = PeerScenes(mesh, measured_modes(["16c-fast-medium"]))
    best, times = peers.fastest(rays, rounds)
    return best.name, statistics.median(times[best]) / rays.n * 1e9


def register(subparsers) -> None:
    from harness.scenes import STANDINS

    p = subparsers.add_parser("costs", help="where a ray's time goes: each step of the walk taken out in turn")
    p.add_argument("--scenes", nargs="*", default=list(STANDINS))
    p.add_argument("--scale", type=float, default=1.0, help="stand-in size relative to the paper")
    p.add_argument("--size", type=int, default=1024, help="size x size primary rays from the scene's camera")
    p.add_argument("--rounds", type=int, default=5, help="timed rounds, every level once per round")
    p.add_argument(
        "--variants",
        nargs="*",
        default=["compressed", "rank+slices8+skip4+boxes", "rank+slices16+skip4"],
        help="render variant names (the paper's walk, our fastest on the scans and on the others)",
    )
    p.add_argument(
        "--rho",
        type=float,
        nargs="*",
        default=[5.0],
        help="grid densities (cells per triangle) to build and measure each variant on; 5 is the paper's",
    )
    p.add_argument("--device", default=None, help="OpenCL device spec (default: PoCL CPU)")
    p.set_defaults(func=costs_command)


def costs_command(args) -> int:
    from harness.cl import Device
    from harness.experiments.render_variants import checked_variants
    from harness.grids.build import build_grid
    from harness.limits import check_cells, check_positive, check_repeats, check_size
    from harness.scenes import check_standin_names, load_scene
    from harness.trace.rays import camera_rays

    check_size("--size", args.size)
    check_repeats("--rounds", args.rounds)
    for rho in args.rho:
        check_positive("--rho", rho)
    check_standin_names("--scenes", args.scenes)
    table = checked_variants("--variants", args.variants)
    device = Device(args.device)
    print(f"device: {device.device.name}; ns per ray (median device time of {args.rounds} interleaved rounds)")
    head = f"{'scene':13s} {'variant':30s} {'rho':>4s} {'full':>7s} {'clip':>7s} " + " ".join(
        f"{t[:7]:>7s}" for t in TERMS
    )
    print(head + f" {'unacc':>6s} {'ns/test':>7s} {'ns/ent':>7s} {'ns/cell':>7s} {'Embree':>7s} {'ours/E':>6s}")
    for name in args.scenes:
        scene = load_scene(name, scale=args.scale)
        rays, _ = camera_rays(scene.camera, args.size, args.size)
        grids: dict[tuple[str, float], tuple] = {}
        mode, embree_ns = embree_ns_per_ray(scene.mesh, rays, args.rounds)
        for v, rho in ((v, rho) for rho in args.rho for v in args.variants):
            layout, options = table[v]
            if (layout, rho) not in grids:
                check_cells("--rho", rho, scene.mesh.n_triangles)
                grids[(layout, rho)] = (build_grid(device, scene.mesh, layout, rho=rho).grid, {})
            grid, shared = grids[(layout, rho)]
            s = measure(device, scene.mesh, grid, options, rays, args.rounds, shared)
            ns = s.ns_per_ray()
            unit = s.per_unit_ns()
            full_ns = ns["full"]
            print(
                f"{name:13s} {v:30s} {rho:4g} {full_ns:7.1f} {s.clipped / s.rays * 1e9:7.1f} "
                + " ".join(f"{ns[t]:7.1f}" for t in TERMS)
                + f" {100 * s.unaccounted:5.1f}% "
                + " ".join(f"{x:7.2f}" if x is not None else f"{'-':>7s}" for x in unit.values())
                + f" {embree_ns:7.1f} {embree_ns / full_ns:6.2f}",
                flush=True,
            )
        print(f"{name:13s} Embree: {mode}, {embree_ns:.1f} ns per ray", flush=True)
    return 0
