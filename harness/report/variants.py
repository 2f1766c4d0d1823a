"""Report section "Beyond the paper": what the build-speed variants buy.

Three questions, each answered from the build and render rows of the same run:
- FILLOFFSETS: the paper's first fit in row order on OpenCL, the other row order
  (first-fit-decreasing) on the same D, the single-threaded C++ reference, and the rank layout's
  replacement for the whole stage (a popcount per 256 cells and its scan) — time, NH, memory.
- Build throughput in triangles per second, compressed and rank.
- Build plus one frame, ours against the fastest Embree mode's BVH build plus its trace of the
  same rays (Embree from C++, harness.trace.peer).
And two about tracing: what empty-space skipping (render variants <layout>+skipB, the same
grid plus one bit per block of B^3 cells) buys over the paper's cell-by-cell walk, and what the
slice walk (<layout>+slicesP[+skipB][+boxes|+bins]: P = 8 or 16 coherent rays per packet walk the
grid slice by slice and share every cell lookup and triangle load; +boxes culls by boxed references,
+bins by binned ones) buys over both.
"""

from __future__ import annotations

from harness.options import BOXED_CULLS
from harness.report import paper
from harness.report.data import div_or_none, fastest_peer, paper_walk, sum_or_none
from harness.report.html import count, esc, mbytes, ms, num, ratio, section, table
from harness.report.sections import Ctx


def variants(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = d.scenes("build")
    other = [
        v
        for v in ("compressed_decreasing", "compressed_increasing")
        if any(d.med("build", s, v, "nh") is not None for s in scenes)
    ]
    if not scenes or not (other or any(d.med("build", s, "rank", "build_total_s") for s in scenes)):
        return None
    ffd = other[0] if other else "compressed_decreasing"
    fill_rows, speed_rows = [], []
    for s in scenes:
        fill = d.med("build", s, "compressed", "stage_fill_offsets_s")
        fill_other = d.med("build", s, ffd, "stage_fill_offsets_s")
        cpp = d.med("build", s, "cpp", "fill_offsets_s")
        rank_fill = sum_or_none(
            d.med("build", s, "rank", "stage_count_block_bits_s"), d.med("build", s, "rank", "stage_scan_block_bits_s")
        )
        best = min((v for v in (fill, fill_other, rank_fill) if v is not None), default=None)
        fill_rows.append(
            [
                esc(paper.label(s)),
                ms(fill),
                count(d.med("build", s, "compressed", "nh")),
                ms(fill_other),
                count(d.med("build", s, ffd, "nh")),
                mbytes(d.med("build", s, "compressed", "bytes_total")),
                mbytes(d.med("build", s, ffd, "bytes_total")),
                ms(cpp),
                ms(rank_fill),
                ratio(div_or_none(best, cpp)),
            ]
        )
        tris = d.med("build", s, "compressed", "triangles")
        comp, rank = d.med("build", s, "compressed", "build_total_s"), d.med("build", s, "rank", "build_total_s")
        frame = d.med("render", s, paper_walk(d, s), "frame_s")
        rank_frame = d.med("render", s, paper_walk(d, s, "rank"), "frame_s")
        peer = fastest_peer(d, s)
        embree = (
            sum_or_none(d.med("render", s, peer, "bvh_build_s"), d.med("render", s, peer, "trace_s")) if peer else None
        )
        ours = min(
            (
                v
                for v in (
                    sum_or_none(rank, rank_frame),
                    sum_or_none(comp, frame),
                    sum_or_none(comp, _best_frame(d, s, "compressed")),
                    sum_or_none(rank, _best_frame(d, s, "rank")),
                )
                if v is not None
            ),
            default=None,
        )
        speed_rows.append(
            [
                esc(paper.label(s)),
                num(div_or_none(div_or_none(tris, comp), 1e6), 3, "M/s"),
                num(div_or_none(div_or_none(tris, rank), 1e6), 3, "M/s"),
                ms(sum_or_none(comp, frame)),
                ms(sum_or_none(rank, rank_frame)),
                ms(embree),
                esc(peer.removeprefix("embree-") if peer else "—"),
                ratio(div_or_none(embree, ours)),
            ]
        )
    order_name = ffd.removeprefix("compressed_")
    body = [
        table(
            [
                "scene",
                "FILLOFFSETS, paper's order",
                "NH",
                f"FILLOFFSETS, {order_name} order",
                "NH",
                "compressed memory",
                f"memory, {order_name}",
                "C++ FILLOFFSETS",
                "rank: its replacement",
                "best / C++",
            ],
            fill_rows,
            f"FILLOFFSETS variants on {ctx.device} (medians). Both row orders are exact first fit on the same "
            "domain bits; the rank layout has no FILLOFFSETS, only a popcount per 256 cells and a scan. "
            "best / C++ below 1 means a variant beats the single-threaded C++ reference.",
        ),
        table(
            [
                "scene",
                "build throughput, compressed",
                "rank",
                "build + frame, compressed",
                "build + frame, rank",
                "fastest Embree: BVH + trace",
                "its mode",
                "speed-up over Embree",
            ],
            speed_rows,
            "Triangles per second of the whole build (sum of stage medians); build plus one frame at the run's "
            "size, ours (the best of compressed and rank, each with the paper's walk, with skipping and with "
            "the slice walk, whose block bits and boxed references count as build, where measured) against "
            "the fastest Embree mode's BVH build (rtcCommitScene, timed in C++) plus its trace of the same "
            "rays on all cores; above 1 means ours is done first. A dash where the run lacks the rows.",
        ),
    ]
    body += [t for t in (skip_table(ctx), slices_table(ctx)) if t]
    return section("variants", "Beyond the paper: build and trace speed", "\n".join(body))


def _skip_variants(d, s, layout: str) -> list[str]:
    """The layout's <layout>+skip<B> variants, by B: the paper's triangle and list forms only (a
    +indexed or +runs form is a point of the memory-speed section, not of this comparison)."""
    blocks = {v: v.removeprefix(f"{layout}+skip") for v in d.variants("render", s, "trace_s")}
    return sorted((v for v, b in blocks.items() if v != b and b.isdigit()), key=lambda v: int(blocks[v]))


def _slices_key(v: str, layout: str):
    """(rays per packet, block edge, cull) of a slice-walk variant
    <layout>+slices<P>[+skip<B>][+boxes|+bins], else None."""
    cull = next((c for c in BOXED_CULLS if v.endswith(f"+{c}")), "bounds")
    name = v.removesuffix(f"+{cull}")
    head, _, block = name.partition("+skip")
    packet = head.removeprefix(f"{layout}+slices")
    if head == packet or not packet.isdigit() or not (block or "0").isdigit():
        return None
    return int(packet), int(block or 0), cull


def _slices_variants(d, s, layout: str) -> list[str]:
    return sorted(
        (v for v in d.variants("render", s, "trace_s") if _slices_key(v, layout)), key=lambda v: _slices_key(v, layout)
    )


def _frame_and_bits(d, s, v):
    """A variant's frame plus the build of its block bits and boxed references (part of its
    structure; none without skipping or boxes)."""
    return sum_or_none(
        d.med("render", s, v, "frame_s"),
        d.med("render", s, v, "block_bits_s") or 0.0,
        d.med("render", s, v, "ref_boxes_s") or 0.0,
    )


def _best_frame(d, s, layout: str):
    """The fastest frame of the layout's skipping and slice-walk variants, block bits included."""
    return min(
        (
            f
            for v in _skip_variants(d, s, layout) + _slices_variants(d, s, layout)
            if (f := _frame_and_bits(d, s, v)) is not None
        ),
        default=None,
    )


def skip_table(ctx: Ctx) -> str | None:
    """Primary-ray speed with and without empty-space skipping, beside the fastest Embree."""
    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        skipped = dict.fromkeys(
            v.partition("+skip")[0] for v in d.variants("render", s, "trace_s") if "+skip" in v and "+slices" not in v
        )
        for layout in skipped:
            rays, plain = d.med("render", s, layout, "rays"), d.med("render", s, layout, "trace_s")
            for v in _skip_variants(d, s, layout):
                t = d.med("render", s, v, "trace_s")
                rows.append(
                    [
                        esc(paper.label(s)),
                        esc(layout),
                        esc(v.removeprefix(f"{layout}+skip")),
                        num(div_or_none(div_or_none(rays, plain), 1e6), 3, "M/s"),
                        num(div_or_none(div_or_none(rays, t), 1e6), 3, "M/s"),
                        ratio(div_or_none(plain, t)),
                        num(d.med("render", s, layout, "cells_per_ray"), 3),
                        num(d.med("render", s, v, "cells_per_ray"), 3),
                        ms(d.med("render", s, v, "block_bits_s")),
                        count(d.med("render", s, v, "bytes_block_bits")),
                        ratio(d.med("render", s, layout, "peer_ratio")),
                        ratio(d.med("render", s, v, "peer_ratio")),
                    ]
                )
    if not rows:
        return None
    return table(
        [
            "scene",
            "layout",
            "block edge (cells)",
            "primary rays, cell by cell",
            "with skipping",
            "speed-up",
            "cells looked up per ray",
            "with skipping",
            "block bits build",
            "block bits (B)",
            "cell by cell / fastest Embree",
            "skipping / fastest Embree",
        ],
        rows,
        f"Empty-space skipping on {ctx.device}: the same grid and rays; one extra bit per block "
        "of cells marks blocks with a non-empty cell, and the walk jumps through an empty block to its last "
        "cell on the ray instead of stepping and looking up every cell. Hits agree with Embree as the plain "
        "walk's do (agreement table). Mrays/s from the median trace time; ratios against Embree are "
        "speed against the scene's fastest Embree mode from paired frames, above 1 meaning faster.",
    )


def slices_table(ctx: Ctx) -> str | None:
    """Primary-ray speed of the slice walk beside the paper's walk, skipping and the fastest Embree."""
    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        walked = dict.fromkeys(v.partition("+slices")[0] for v in d.variants("render", s, "trace_s") if "+slices" in v)
        for layout in walked:
            rays, plain = d.med("render", s, layout, "rays"), d.med("render", s, layout, "trace_s")
            skips = [d.med("render", s, v, "trace_s") for v in _skip_variants(d, s, layout)]
            best_skip = min((t for t in skips if t is not None), default=None)
            for v in _slices_variants(d, s, layout):
                t = d.med("render", s, v, "trace_s")
                packet, block, cull = _slices_key(v, layout)
                rows.append(
                    [
                        esc(paper.label(s)),
                        esc(layout),
                        count(packet),
                        esc(str(block) if block else "none"),
                        esc(cull),
                        num(div_or_none(div_or_none(rays, plain), 1e6), 3, "M/s"),
                        num(div_or_none(div_or_none(rays, best_skip), 1e6), 3, "M/s"),
                        num(div_or_none(div_or_none(rays, t), 1e6), 3, "M/s"),
                        ratio(div_or_none(plain, t)),
                        num(d.med("render", s, layout, "tris_per_ray"), 3),
                        num(d.med("render", s, v, "tris_per_ray"), 3),
                        num(d.med("render", s, v, "cells_per_ray"), 3),
                        ms(d.med("render", s, v, "ref_boxes_s")),
                        count(d.med("render", s, v, "bytes_ref_boxes")),
                        ratio(d.med("render", s, v, "peer_ratio")),
                    ]
                )
    if not rows:
        return None
    return table(
        [
            "scene",
            "layout",
            "rays per packet",
            "skipping blocks",
            "cull",
            "primary rays, paper's walk",
            "best DDA with skipping",
            "slice walk",
            "speed-up over the paper's walk",
            "triangles tested per ray, paper's walk",
            "slice walk",
            "cells looked up per ray, slice walk",
            "boxed references build",
            "boxed references (B)",
            "slice walk / fastest Embree",
        ],
        rows,
        f"The slice walk on {ctx.device}: the same grid and rays; the 8 rays of a 4 x 2 pixel block (or the "
        "16 of a 4 x 4 block) walk the grid together, slice by slice along their dominant axis, and test "
        "every triangle of the cells their segments cross against all of them at once (a triangle whose "
        "bounds miss the slice's box around the segments is skipped; cull bounds loads each triangle for "
        "this, cull boxes reads its boxed reference instead: the triangle id and its bounds in the cell, "
        "16 steps per cell and axis, 8 B per reference, built once like the block bits; cull bins reads a "
        "binned reference beside the list: the same bounds in 5 steps per cell and axis, 2 B per reference). "
        "A ray's counts are "
        "the lookups and tests done while it was "
        "live, each shared by the packet's live rays (cells: often more than the one-ray walk's; tests: "
        "fewer where the bounds cull removes more than the packet adds). Hits agree with Embree (agreement table). "
        "Ratios against Embree are speed against the scene's fastest Embree mode from paired frames, "
        "above 1 meaning faster.",
    )
