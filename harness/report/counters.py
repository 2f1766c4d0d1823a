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
from harness.report.data import div_or_none
from harness.report.html import esc, num, ratio, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant

COUNTERS = ("cells_per_ray", "leaf_cells_per_ray", "entries_per_ray", "loaded_per_ray", "tris_per_ray")


def _top(d, s, v):
    cells, leaves = d.med("render", s, v, "cells_per_ray"), d.med("render", s, v, "leaf_cells_per_ray")
    return None if cells is None or leaves is None else cells - leaves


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
        ),
    )
