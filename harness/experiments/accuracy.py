"""Experiment "accuracy": what each numerical shortcut costs in wrong rays, and each safeguard in time.

Per scene, for every combination of [accuracy] intersections x traversals x overlaps (one layout),
and for Embree (the C++ peer, coherent packets of its native width on all cores) with its robust mode on and
off: the device time of `frames` traces of the `size`² primary rays (after one warm-up trace,
whose hits are the ones compared), the grid's references and bytes, and the error against the
float64 reference of the same rays, computed in the same run: Moller-Trumbore in float64 with
the robust DDA on the exact-overlap grid (`REFERENCE`). Errors: the share of rays whose hit/miss
or triangle differs, and the largest and mean relative t error |t - t_ref| / t_ref over rays both
hit.

"Traversals" are the walks of `harness.options.WALKS`: the one-ray DDA (the paper's, "dda") and robust DDA, the
8-ray DDA packet kernel ("packet": the one-ray hits bit for bit, in float8 lanes) and the slice
walk with 8 or 16 rays per packet and either cull, so that the cost of accuracy shows on the walks
a user runs for speed too. The timed traces alternate: every variant is set up and warmed first
(the tracers of one grid share its device buffers), then each of the `frames` rounds traces every
variant once in turn, so that drift and load on the machine fall on all of them alike; the report
takes medians.

The crack test runs once per run, with the part of the first [[scenes]] entry it measures, on the closed meshes of
[accuracy] crack_scenes: rays aimed at every shared edge and vertex and a few ulps away
(harness.trace.cracks), from 2 box diagonals away (crack_miss_*) and from `FAR` = 1e4 diagonals
away (crack_far_miss_*); a miss is a crack. Rows carry the crack mesh's name as their scene.
A run without the peer or the oracle (harness.optional) leaves out Embree's rows that need it.
"""

from __future__ import annotations

import numpy as np

from harness.cl import StageTimes
from harness.host_memory import phase
from harness.optional import uses
from harness.options import Intersection, Overlap, TraceOptions
from harness.results import row

EXPERIMENT = "accuracy"
REFERENCE: tuple[Intersection, str, Overlap] = ("mt64", "robust", "exact")
FAR = 1e4  # the crack test's far origins, in box diagonals


def variant_name(intersect: str, traversal: str, overlap: str) -> str:
    return f"{intersect}-{traversal}-{overlap}"


def errors(hits, ref) -> dict[str, float]:
    differ = hits.prim != ref.prim
    both = (hits.prim >= 0) & (ref.prim >= 0) & (ref.t > 0)
    rel = np.abs(hits.t[both].astype(np.float64) - ref.t[both]) / ref.t[both].astype(np.float64)
    return {
        "differ_share": float(differ.mean()) if hits.n else 0.0,
        "hit_miss_differ": int(((hits.prim >= 0) != (ref.prim >= 0)).sum()),
        "prim_differ": int((differ & (hits.prim >= 0) & (ref.prim >= 0)).sum()),
        "t_rel_max": float(rel.max()) if len(rel) else 0.0,
        "t_rel_mean": float(rel.mean()) if len(rel) else 0.0,
    }


def _grid(ctx, scene, overlap: str, cache: dict):
    from harness.grids.build import build_grid

    cfg, layout = ctx.config, ctx.config.accuracy.layout
    if overlap not in cache:
        shared = ctx.grids.get(scene.name, {}).get(layout)
        if shared is not None and cfg.grid.overlap == overlap:
            cache[overlap] = shared
        else:
            cache[overlap] = build_grid(
                ctx.device, scene.mesh, layout, rho=cfg.grid.rho, overlap=overlap, row_order=cfg.grid.row_order
            ).grid
    return cache[overlap]


def tracer(device, mesh, grid, intersect: Intersection, walk: str, shared: dict | None = None):
    """The GridTracer of intersection test `intersect` on walk `walk` (a `harness.options.WALKS` name)."""
    from harness.trace.tracer import GridTracer

    return GridTracer(device, mesh, grid, TraceOptions.walk(walk, intersect), shared=shared)


class Timed:
    """A variant ready for repeated frames: its tracer, resident rays and hit buffers."""

    def __init__(self, tracer, rays):
        self.tracer = tracer
        self.rays = tracer.upload(rays)
        self.out = tracer.alloc_hits(self.rays.n)

    def hits(self):
        self.tracer.launch_closest(self.rays, self.out)
        return self.tracer.read_hits(self.out, self.rays.n)

    def frame(self) -> float:
        """Device seconds of one trace of the rays."""
        st = StageTimes()
        self.tracer.launch_closest(self.rays, self.out, st)
        return st.seconds()["trace_primary"]


def alternate(timed: list, frames: int) -> dict[str, list[float]]:
    """`frames` rounds, each timing every (name, Timed) once in turn: name -> seconds per round."""
    secs: dict[str, list[float]] = {v: [] for v, _ in timed}
    for _ in range(frames):
        for v, t in timed:
            secs[v].append(t.frame())
    return secs


def reference_hits(ctx, scene, rays, warm: dict, grids: dict, shared: dict):
    """The float64 reference's hits: the warm-up trace of its own variant where the config has it
    (the same program on the same grid and rays: tracing it again would give the same bits)."""
    name = variant_name(*REFERENCE)
    if name in warm:
        return warm[name][1]
    grid = _grid(ctx, scene, REFERENCE[2], grids)
    return Timed(tracer(ctx.device, scene.mesh, grid, *REFERENCE[:2], shared.setdefault(REFERENCE[2], {})), rays).hits()


def combinations(acc):
    return [(i, t, o) for o in acc.overlaps for i in acc.intersections for t in acc.traversals]


def measure(ctx, scene) -> list[dict]:
    from harness.grids.memory import grid_bytes
    from harness.trace.rays import camera_rays

    cfg, acc, name = ctx.config, ctx.config.accuracy, scene.name
    rays, _ = camera_rays(scene.camera, acc.size, acc.size)
    grids: dict = {}
    shared: dict = {}  # per overlap, the device buffers its tracers share
    tris: dict = {}  # the triangles' buffers, the same for both overlaps' grids
    out, timed, warm = [], [], {}
    with phase("variants"):
        for intersect, traversal, overlap in combinations(acc):
            grid = _grid(ctx, scene, overlap, grids)
            v = variant_name(intersect, traversal, overlap)
            buffers = shared.setdefault(overlap, dict(tris))
            t = Timed(tracer(ctx.device, scene.mesh, grid, intersect, traversal, buffers), rays)
            tris.update({k: b for k, b in buffers.items() if k.startswith("tris_")})
            warm[v] = (grid, t.hits())  # the warm-up frame: its hits are the compared ones
            timed.append((v, t))
        ref = reference_hits(ctx, scene, rays, warm, grids, shared)
        secs_of = alternate(timed, acc.frames)
    for v, secs in secs_of.items():
        grid, hits = warm[v]
        out += [row(EXPERIMENT, name, v, "frame_s", s, "s", i) for i, s in enumerate(secs)]
        out += [
            row(EXPERIMENT, name, v, "rays", rays.n, "count"),
            row(EXPERIMENT, name, v, "references", len(grid.L), "count"),
            row(EXPERIMENT, name, v, "bytes_total", sum(grid_bytes(grid).values()), "B"),
        ]
        out += [
            row(EXPERIMENT, name, v, k, x, "share" if k == "differ_share" else "count" if "differ" in k else "ratio")
            for k, x in errors(hits, ref).items()
        ]
    del timed, shared, tris
    if acc.embree and uses(ctx, "peer"):  # the C++ peer in coherent packets of the native width, robust on and off
        with phase("peer"):
            out += _peer_rows(ctx, scene, rays, ref)
    if name == next((s.name for s in cfg.scenes if acc.measures(s.name)), None):
        with phase("cracks"):
            out += crack_test(ctx)
    return out


def _peer_rows(ctx, scene, rays, ref) -> list[dict]:
    """Embree's rows: robust on and off, coherent packets of the native width, errors against `ref`."""
    from harness.trace.peer import RECOMMENDED, PeerMode, PeerScenes, native_packets

    name, acc, out = scene.name, ctx.config.accuracy, []
    # The render experiment's fastest scene when it ran on this scene and is one of these; each
    # other scene is built here and released after its rows, so at most one more BVH is held.
    peers = getattr(ctx, "peers", {}).get(name) or PeerScenes(scene.mesh, [RECOMMENDED])
    kept = set(peers.scenes)
    # The native width, not the fastest: Embree's hits differ in the last bits between packet
    # widths at one ISA, and these rows must be the same on every run of a testbed.
    packet = max(native_packets() or (16,))
    for robust in (True, False):
        mode = PeerMode(packet, True, robust, "medium")
        peer = peers.scene(mode)
        v = "embree-robust" if robust else "embree-fast"
        out.append(row(EXPERIMENT, name, v, "bytes_total", peer.memory_bytes, "B"))
        out.append(row(EXPERIMENT, name, v, "packet", packet, "count"))
        hits = peer.run(mode, rays)
        for i in range(acc.frames):
            peer.run(mode, rays)
            out.append(row(EXPERIMENT, name, v, "frame_s", peer.last_seconds, "s", i))
        out.append(row(EXPERIMENT, name, v, "rays", rays.n, "count"))
        out += [
            row(EXPERIMENT, name, v, k, x, "share" if k == "differ_share" else "count" if "differ" in k else "ratio")
            for k, x in errors(hits, ref).items()
        ]
        del peer
        if mode.scene_key not in kept:
            peers.scenes.pop(mode.scene_key, None)
    return out


def crack_test(ctx) -> list[dict]:
    from harness.grids.build import build_grid
    from harness.scenes import load_scene
    from harness.trace.cracks import crack_rays, miss_shares
    from harness.trace.oracle import EmbreeOracle

    cfg, acc, out = ctx.config, ctx.config.accuracy, []
    for cname in acc.crack_scenes:
        mesh = load_scene(cname).mesh
        rays, kinds = crack_rays(mesh, acc.crack_directions)
        far, kinds_far = crack_rays(mesh, acc.crack_directions, distance=FAR)
        variants = []
        for overlap in acc.overlaps:
            grid = build_grid(ctx.device, mesh, acc.layout, rho=cfg.grid.rho, overlap=overlap).grid
            shared: dict = {}
            for intersect in acc.intersections:
                for traversal in acc.traversals:
                    tr = tracer(ctx.device, mesh, grid, intersect, traversal, shared)
                    variants.append(
                        (variant_name(intersect, traversal, overlap), tr.trace(rays).prim, tr.trace(far).prim)
                    )
        if acc.embree and uses(ctx, "oracle"):
            for robust in (True, False):
                orc = EmbreeOracle(mesh, robust=robust)
                variants.append(
                    ("embree-robust" if robust else "embree-fast", orc.trace(rays, 2).prim, orc.trace(far, 2).prim)
                )
        for v, prim, prim_far in variants:
            out.append(row(EXPERIMENT, cname, v, "crack_rays", rays.n, "count"))
            for kind, share in miss_shares(prim, kinds).items():
                out.append(row(EXPERIMENT, cname, v, f"crack_miss_{kind}", share, "share"))
            for kind, share in miss_shares(prim_far, kinds_far).items():
                out.append(row(EXPERIMENT, cname, v, f"crack_far_miss_{kind}", share, "share"))
    return out
