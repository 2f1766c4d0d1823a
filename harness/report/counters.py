"""Report section "Where the time goes": the per-ray counters of every traced variant.

One row per scene and render variant (every layout, walk and packet of the run): its primary-ray
speed, ours against the fastest Embree mode (paired frames), and the means per ray of the cells it
looked up in the top (or only) grid and in a two-level grid's sub-grids, the reference entries it
read, the triangles it loaded and those it tested (kernels/hit_record.h and
`harness.experiments.frames.loaded_triangles` say what each counts). A walk is as fast as these
are small: a lookup is a few dependent loads, an entry one load, a triangle three and a test about
thirty operations.
"""

from __future__ import annotations

from harness.report import paper
from harness.report.data import div_or_none, fastest_peer
from harness.report.html import esc, num, pct, ratio, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant

COUNTERS = ("cells_per_ray", "leaf_cells_per_ray", "entries_per_ray", "loaded_per_ray", "tris_per_ray")


def _top(d, s, v):
    cells, leaves = d.med("render", s, v, "cells_per_ray"), d.med("render", s, v, "leaf_cells_per_ray")
    return None if cells is None or leaves is None else cells - leaves


def cost_table(ctx: Ctx) -> str:
    """The cost ladder's split of each variant that has one (render.costs): ns per ray per step."""
    from harness.trace.costs import TERMS, metric

    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        fastest = fastest_peer(d, s)
        embree = d.med("render", s, fastest, "trace_s") if fastest else None
        for v in d.variants("render", s, "cost_full_s"):
            rays = d.med("render", s, v, "rays")
            if not rays:
                continue
            ns = [d.med("render", s, v, metric(t)) for t in TERMS]
            rows.append(
                [
                    esc(paper.label(s)),
                    esc(v),
                    num(div_or_none(d.med("render", s, v, "cost_full_s"), rays / 1e9), 3),
                    *(num(div_or_none(x, rays / 1e9), 3) for x in ns),
                    pct(d.med("render", s, v, "cost_unaccounted")),
                    num(div_or_none(embree, rays / 1e9), 3),
                ]
            )
    if not rows:
        return ""
    return "<h3>The cost ladder: each step of the walk taken out in turn</h3>" + table(
        ["scene", "variant", "trace", *TERMS, "unaccounted", "fastest Embree"],
        rows,
        "Nanoseconds per primary ray (harness/trace/costs.py): the walk compiled with one more step left "
        "out at each level (no triangle tests, then no triangle loads, no entry reads, no cell lookups), "
        "on the rays clipped at their hit distance so every level walks the cells the full trace walked; "
        "each step is the time between two levels, the walk what remains (stepping, empty-space skips, "
        "ray set-up and packet bookkeeping). They sum to the clipped trace; unaccounted is the real "
        "trace's share beyond it. Medians of interleaved rounds of device time; Embree: its fastest mode's "
        "median trace on the same rays (C++ wall time).",
    )


def counters(ctx: Ctx) -> str | None:
    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        for v in d.variants("render", s, "leaf_cells_per_ray"):
            if is_peer_variant(v):
                continue
            rays, t = d.med("render", s, v, "rays"), d.med("render", s, v, "trace_s")
            rows.append(
                [
                    esc(paper.label(s)),
                    esc(v),
                    num(div_or_none(div_or_none(rays, t), 1e6), 3, "M/s"),
                    ratio(d.med("render", s, v, "peer_ratio")),
                    num(_top(d, s, v), 3),
                    *(num(d.med("render", s, v, m), 3) for m in COUNTERS[1:]),
                ]
            )
    if not rows:
        return None
    return section(
        "counters",
        "Where the time goes: counters per ray",
        table(
            [
                "scene",
                "variant",
                "primary rays",
                "ours / fastest Embree",
                "top cells looked up",
                "leaf cells looked up",
                "entries read",
                "triangles loaded",
                "triangles tested",
            ],
            rows,
            f"Means per primary ray of the warm-up frame on {ctx.device}. Top cells: the cells of the grid "
            "(of a two-level grid, its top grid) looked up; leaf cells: a two-level grid's sub-grid cells "
            "looked up (0 on the one-level grids); entries: references read from L; triangles loaded: "
            "every entry's triangle on the DDA walks and the slice walk's bounds cull, only the kept ones "
            "on its boxed cull; tested: ray-triangle tests. A packet's lookups, reads and tests serve all "
            "its live rays at once and each of them counts them. Ours / fastest Embree: the median of the "
            "paired per-frame ratios, above 1 meaning faster.",
        )
        + cost_table(ctx),
    )
