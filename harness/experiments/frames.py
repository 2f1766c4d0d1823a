"""Experiment "render": frame rates as the paper measures them, beside Embree on the same rays.

Per scene and layout: one warm-up frame (PoCL compiles per local size), whose hits are checked
against Embree (agreement share and largest t difference where the triangle ids differ), then
`run.frames` timed frames of `render.size`² primary rays, one per pixel, with the scene's
declared effects (a [[scenes]] entry's `effects`: diffuse as in the paper, shadows, ao:N) and
diffuse shading; a frame's time is the device time of all its launches, each effect's stages are
rows of their own, and Embree's occlusion queries on the same secondary rays are timed beside them.
Beyond the paper, the compressed and rank grids are also traced with empty-space skipping
(`render.skip`) and by the slice walk (`render.slices`, `render.slice_packets`, `render.slice_culls`,
kernels/slices.h).
The speed peer is Embree from C++ (`harness.trace.peer`) on the same ray buffer, in each mode of
`render.embree_modes` (variants `embree-<mode>`: C++ wall time of `run.frames` traces after a
warm-up, its BVH build and Embree's own memory count); Embree has no shading step, so its frame is
the trace alone and `trace_s` is the like-for-like comparison. The fastest mode (lowest median) is
then traced right after each of our timed frames: `peer_trace_s` and `peer_ratio` (its time over
ours, so above 1 means faster than the fastest Embree) are paired per frame, because this
machine's speed drifts within minutes and paired runs see the same drift. Embree in the embreex
oracle's configuration (robust, one ray per query, `REFERENCE_MODE`) traces the rays once, for the
agreement rows, in the peer's scene of that mode (through embreex where the C++ peer is absent). A
run without the peer or the oracle (harness.optional, GRIDBENCH_OPTIONAL=skip) leaves out the rows
that need it.
"""

from __future__ import annotations

import functools

import numpy as np

from harness.cl import StageTimes
from harness.experiments.render_variants import variants
from harness.host_memory import phase, release_free_memory
from harness.optional import uses
from harness.options import BOXED_CULLS, TraceOptions
from harness.results import row
from harness.trace.peer import SEARCHED_PACKETS, PeerMode, device_config

EXPERIMENT = "render"


def grids_for(ctx, scene) -> dict:
    """The grids the build experiment made for this scene, or fresh builds (e.g. on resume)."""
    for layout in ctx.config.render.layouts:
        grid_of(ctx, scene, layout)
    return ctx.grids[scene.name]


def grid_of(ctx, scene, layout: str):
    """The scene's grid of one layout as the run keeps it in `ctx.grids`, built with the config's
    grid settings where the run holds none (a resumed run, or one the render released)."""
    grids = ctx.grids.setdefault(scene.name, {})
    if layout not in grids:
        from harness.grids.build import build_grid

        cfg = ctx.config
        grids[layout] = build_grid(
            ctx.device, scene.mesh, layout, rho=cfg.grid.rho, overlap=cfg.grid.overlap, row_order=cfg.grid.row_order
        ).grid
    return grids[layout]


def by_layout(todo: list) -> list:
    """The variants grouped by layout, each group in the order given: a layout's grid is then on
    the device only while its own variants run, not beside the next layouts' grids."""
    first = {layout: i for i, (_, layout, _) in reversed(list(enumerate(todo)))}
    return sorted(todo, key=lambda v: first[v[1]])


def forms_ahead(todo: list, i: int) -> set[str]:
    """The triangle buffers ("tris_<form>") that the variants after variant i read of the layout
    traced next (its own while it has variants left; `todo` grouped by `by_layout`): triangles in
    a form that none of them traces go, rather than sit beside the grid being traced (the paper's
    walk in one form, the slice walks in another)."""
    rest = todo[i + 1 :]
    return {f"tris_{o.triangles}" for _, layout, o in rest if layout == rest[0][1]} if rest else set()


def read_later(cfg) -> set[str]:
    """The layouts whose grids a measurement after the render reads on the same scene (figure 1
    the compressed grid, the accuracy experiment its layout): every other grid is released after
    its last variant."""
    return {"compressed", cfg.accuracy.layout}


def loaded_triangles(hits, options: TraceOptions) -> np.ndarray:
    """Triangles each ray's walk read from memory: the DDA walks and the slice walk's bounds cull
    read the triangle of every entry (to test it, or to bound it), the boxed and binned culls only
    those they keep, which are the tested ones (kernels/hit_record.h has what the counters count)."""
    boxed = options.traversal == "slices" and options.cull in BOXED_CULLS
    return hits.tests if boxed else hits.entries


def footprint_rows(scene: str, variant: str, footprint: dict[str, int], triangles: int) -> list[dict]:
    """A traced variant's device memory: bytes_device_<component> of every buffer its tracer holds
    (`GridTracer.footprint`, shared with other variants or not), their total and the total per
    triangle."""
    total = sum(footprint.values())
    return [
        *(row(EXPERIMENT, scene, variant, f"bytes_device_{k}", b, "B") for k, b in footprint.items()),
        row(EXPERIMENT, scene, variant, "bytes_device_total", total, "B"),
        row(EXPERIMENT, scene, variant, "bytes_device_per_triangle", total / max(triangles, 1), "ratio"),
    ]


def _frames(
    ctx, scene, variant: str, grid, options: TraceOptions, reference, peer, occluded=None, shared=None, rays=None
):
    """Rows of one traced variant: agreement with Embree, counters, frame and stage times, each
    frame paired with a trace of the fastest Embree mode (`peer`: a callable timing one trace)
    and, for each declared effect, with Embree's occlusion queries on the frame's own shadow or AO
    rays (`occluded(kind, rays)`: a callable timing them; rows peer_occluded_<shadow|ao>_s).
    `shared`: the device buffers of the variants of the same grid (GridTracer's `shared`); `rays`:
    the frame's (rays, tile order) from camera_rays, the same for every variant. `reference`
    None: no agreement rows (no oracle); `peer` None: no peer rows (no speed peer)."""
    from harness.trace.oracle import agreement
    from harness.trace.shading import Renderer

    cfg, name = ctx.config, scene.name
    r = Renderer(
        ctx.device,
        scene.mesh,
        grid,
        scene.camera,
        scene.light,
        scene.effects,
        cfg.render.size,
        options=options,
        shared=shared,
        rays=rays,
    )
    first = r.render()
    ours = first.hits.take(r.order)  # back to the tile order Embree traced
    assert ours.cells is not None and ours.tests is not None  # the grid tracer's hits carry its counters
    assert ours.leaf_cells is not None and ours.entries is not None
    out = [row(EXPERIMENT, name, variant, "rays", r.n, "count")]
    if reference is not None:
        agree = agreement(ours, reference, r.diagonal)
        out += [
            row(EXPERIMENT, name, variant, "agreement", agree["agree_share"], "share"),
            row(EXPERIMENT, name, variant, "hit_miss_differ", agree["hit_miss_differ"], "count"),
            row(EXPERIMENT, name, variant, "max_t_diff_rel", agree["max_dt_rel_diagonal"], "ratio"),
        ]
    out += [
        row(EXPERIMENT, name, variant, "cells_per_ray", float(np.mean(ours.cells)), "mean"),
        row(EXPERIMENT, name, variant, "leaf_cells_per_ray", float(np.mean(ours.leaf_cells)), "mean"),
        row(EXPERIMENT, name, variant, "entries_per_ray", float(np.mean(ours.entries)), "mean"),
        row(EXPERIMENT, name, variant, "loaded_per_ray", float(np.mean(loaded_triangles(ours, options))), "mean"),
        row(EXPERIMENT, name, variant, "tris_per_ray", float(np.mean(ours.tests)), "mean"),
    ]
    out += footprint_rows(name, variant, r.tracer.footprint(), scene.mesh.n_triangles)
    if options.skip:
        out += [
            row(EXPERIMENT, name, variant, "block_bits_s", r.tracer.block_bits_seconds, "s"),
            row(EXPERIMENT, name, variant, "bytes_block_bits", r.tracer.block_bits_bytes, "B"),
        ]
    if options.lists == "runs":
        out += [row(EXPERIMENT, name, variant, f"{stage}_s", s, "s") for stage, s in r.tracer.run_lists_seconds.items()]
    if options.cull in BOXED_CULLS:
        out += [
            row(EXPERIMENT, name, variant, "ref_boxes_s", r.tracer.ref_boxes_seconds, "s"),
            row(EXPERIMENT, name, variant, "bytes_ref_boxes", r.tracer.ref_boxes_bytes, "B"),
        ]
    for kind, count in first.rays.items():
        out.append(row(EXPERIMENT, name, variant, f"rays_{kind}", count, "count"))
    for i in range(cfg.run.frames):
        times = StageTimes()
        r.launch(times)
        secs = times.seconds()
        out.append(row(EXPERIMENT, name, variant, "frame_s", sum(secs.values()), "s", i))
        out.append(row(EXPERIMENT, name, variant, "trace_s", secs["trace_primary"], "s", i))
        for stage, s in secs.items():
            out.append(row(EXPERIMENT, name, variant, f"stage_{stage}_s", s, "s", i))
        if peer is None:
            continue
        peer_s = peer()
        out.append(row(EXPERIMENT, name, variant, "peer_trace_s", peer_s, "s", i))
        for kind in (k for k in ("shadow", "ao") if occluded is not None and k in first.rays):
            out.append(
                row(
                    EXPERIMENT, name, variant, f"peer_occluded_{kind}_s", occluded(kind, r.secondary_rays(kind)), "s", i
                )
            )
        out.append(row(EXPERIMENT, name, variant, "peer_ratio", peer_s / secs["trace_primary"], "ratio", i))
    return out


def _peer_rows(ctx, scene, rays, threads: int):
    """Rows of every measured Embree mode on the rays, the fastest mode, its scenes and the
    agreement reference's hits (`reference_hits`), one BVH held at a time: the reference's hits are
    taken while its scene is committed for timing (where the config's modes build it), and the
    fastest mode's scene is committed again at the end, the peer of every frame until the run moves
    to the next scene."""
    from harness.trace.peer import PeerScenes, measured_modes

    name = scene.name
    peers = PeerScenes(scene.mesh, measured_modes(ctx.config.render.embree_modes))
    ref_mode, got = PeerMode.parse(REFERENCE_MODE), {}

    def visit(key, peer):
        if key == ref_mode.scene_key and not device_config():  # under an ISA cap: built apart, below
            got["hits"] = peer.run(ref_mode, rays, threads)

    best, times = peers.fastest(rays, ctx.config.run.frames, visit=visit)
    reference = got.get("hits") or reference_hits(peers, rays, threads)
    peers.release(keep=[])
    peers.scene(best)
    shared = getattr(ctx, "peers", None)
    if shared is not None:
        shared[name] = peers
    out = []
    for mode, ts in times.items():
        build_s, nbytes = peers.builds[mode.scene_key]
        out += [
            row(EXPERIMENT, name, mode.variant, "bvh_build_s", build_s, "s"),
            row(EXPERIMENT, name, mode.variant, "bytes_total", nbytes, "B"),
        ]
        for i, t in enumerate(ts):
            out += [
                row(EXPERIMENT, name, mode.variant, "frame_s", t, "s", i),
                row(EXPERIMENT, name, mode.variant, "trace_s", t, "s", i),
            ]
    return out, best, peers, reference


REFERENCE_MODE = "1i-robust-medium"  # the embreex oracle's: rtcIntersect1, robust, Embree's default BVH


def reference_hits(peers, rays, threads: int):
    """The hits the agreement rows compare with: Embree in the embreex oracle's configuration
    (`REFERENCE_MODE`; the same libembree4, so the same hits bit for bit), traced from C++ in the
    peer's scene of that mode (`_peer_rows` takes them while timing that scene where the run's
    modes build it): an upload and BVH build of the same scene through embreex would give the same.
    The oracle runs at the native ISA: where GRIDBENCH_EMBREE_ISA caps the peer, the reference
    scene is built apart at the native ISA, so the agreement rows (our figures) never follow the cap."""
    from harness.trace.peer import EmbreePeer

    mode = PeerMode.parse(REFERENCE_MODE)
    if device_config():
        return EmbreePeer(peers.mesh, mode.robust, mode.quality, isa="").run(mode, rays, threads)
    return peers.scene(mode).run(mode, rays, threads)


def measure(ctx, scene) -> list[dict]:
    from harness.experiments.spill import release_pages
    from harness.trace.rays import camera_rays

    cfg, name = ctx.config, scene.name
    rays, order = camera_rays(scene.camera, cfg.render.size, cfg.render.size)  # the Renderer's rays and order
    reference, threads = None, max(cfg.render.embree_threads)
    with phase("peer"):
        out, best, peers = [], None, None
        if uses(ctx, "peer"):
            out, best, peers, reference = _peer_rows(ctx, scene, rays, threads)
    with phase("oracle"):
        if peers is None and uses(ctx, "oracle"):
            from harness.trace.oracle import EmbreeOracle

            reference = EmbreeOracle(scene.mesh).trace(rays, threads=threads)
        release_pages(scene.mesh)  # read by the BVH builds; Embree's BVH holds what it traces
        release_free_memory()
    with phase("grids"):
        grids = grids_for(ctx, scene)
    occlusion = _FastestOcclusion(peers, best, name, cfg.run.frames) if peers is not None else None
    # One upload of the triangles for every variant and of each grid for the variants that trace
    # it (Lucy: 1 GB of triangles and up to 1.1 GB of cells, which each of 18 variants uploaded),
    # a grid's buffers released after its last variant.
    todo = by_layout(variants(cfg.render))
    last = {layout: i for i, (_, layout, _) in enumerate(todo)}
    tris: dict = {}
    uploads: dict[str, dict] = {}
    for i, (variant, layout, options) in enumerate(todo):
        peer = functools.partial(peers.time, best, rays) if peers is not None else None  # the fastest mode
        shared = uploads.setdefault(layout, dict(tris))
        grid, frame_rays = grids[layout], (rays, order)
        with phase(variant):
            out += _frames(ctx, scene, variant, grid, options, reference, peer, occlusion, shared, frame_rays)
            if cfg.render.costs and layout != "two_level":  # the ladder's levels are the one-level walks'
                out += cost_rows(ctx, scene, variant, grid, options, rays, shared)
            release_pages(grid)  # on the device now: a mapped grid's or mesh's pages can go
            release_pages(scene.mesh)
            release_free_memory()
        tris.update({k: b for k, b in shared.items() if k.startswith("tris_")})
        ahead = forms_ahead(todo, i)
        for key in [k for k in tris if k not in ahead]:  # uploaded again if read later
            del tris[key]
            shared.pop(key, None)
        if last[layout] == i:
            del uploads[layout], grid, shared
            if layout not in read_later(cfg):
                del grids[layout]
            release_free_memory()  # the layout's freed buffers, before the next layout's uploads
    return out + (occlusion.rows if occlusion is not None else [])


def cost_rows(ctx, scene, variant: str, grid, options: TraceOptions, rays, shared) -> list[dict]:
    """The variant's cost ladder on the frame's rays (`harness.trace.costs.measure`, `run.frames`
    rounds): cost_<term>_s per step (they sum to cost_clipped_s), cost_full_s, the same trace's
    median over the rounds, and cost_unaccounted, the share of it beyond the ladder's sum."""
    from harness.trace.costs import measure, metric

    split = measure(ctx.device, scene.mesh, grid, options, rays, ctx.config.run.frames, shared)
    name = scene.name
    out = [row(EXPERIMENT, name, variant, metric(t), s, "s") for t, s in split.terms().items()]
    return [
        *out,
        row(EXPERIMENT, name, variant, "cost_clipped_s", split.clipped, "s"),
        row(EXPERIMENT, name, variant, "cost_full_s", split.full, "s"),
        row(EXPERIMENT, name, variant, "cost_unaccounted", split.unaccounted, "ratio"),
    ]


class _FastestOcclusion:
    """Embree's occlusion queries on a frame's shadow or AO rays, in the peer's fastest scene and the
    fastest of rtcOccluded1 and rtcOccluded4/8/16 incoherent or coherent for that ray kind:
    measured once per kind on the first frame's rays (rows embree-<mode> occluded_<kind>_s), then
    called once per frame (`peer_occluded_<kind>_s` of each variant)."""

    CANDIDATES = ((1, False), *((p, c) for p in SEARCHED_PACKETS for c in (False, True)))

    def __init__(self, peers, best, scene: str, repeats: int):
        self.peers, self.best, self.scene, self.repeats = peers, best, scene, max(1, repeats)
        self.mode: dict[str, PeerMode] = {}
        self.rows: list[dict] = []

    def __call__(self, kind: str, secondary) -> float:
        peer = self.peers.scene(self.best)
        if kind not in self.mode:
            med = {}
            for packet, coherent in self.CANDIDATES:
                mode = PeerMode(packet, coherent, self.best.robust, self.best.quality, self.best.compact)
                peer.occluded(secondary, packet, coherent)  # warm-up
                times = []
                for i in range(self.repeats):
                    peer.occluded(secondary, packet, coherent)
                    times.append(peer.last_seconds)
                    self.rows.append(row(EXPERIMENT, self.scene, mode.variant, f"occluded_{kind}_s", times[-1], "s", i))
                med[mode] = sorted(times)[len(times) // 2]
            self.mode[kind] = min(med, key=med.__getitem__)
        mode = self.mode[kind]
        peer.occluded(secondary, mode.packet, mode.coherent)
        return peer.last_seconds
