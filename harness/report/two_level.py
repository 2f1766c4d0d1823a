"""Report section "Beyond the paper: the two-level grid" (layout two_level, harness.grids.two_level).

Shown when the run built and traced the opt-in layout beside the paper's grids (`render.layouts`
names it). Three tables from the same run's rows: the structure and its memory by component
against the paper's compressed grid; its OpenCL build, stage by stage, against the compressed
grid's; its primary-ray speed against the paper's walk, our fastest one-level variant and the
fastest Embree mode (paired frames). The counters section has its cells, entries and tests.
"""

from __future__ import annotations

from harness.report import paper
from harness.report.data import div_or_none, fastest_peer
from harness.report.data import paper_walk as paper_walk_of
from harness.report.html import count, esc, mbytes, ms, num, ratio, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant

LAYOUT = "two_level"
PARTS = ("bits", "offsets", "cells", "references")


def _mrays(d, s, v):
    return div_or_none(div_or_none(d.med("render", s, v, "rays"), d.med("render", s, v, "trace_s")), 1e6)


def _structure_row(d, s) -> list[str]:
    tris = d.med("build", s, "compressed", "triangles")
    mem, comp = d.med("build", s, LAYOUT, "bytes_total"), d.med("build", s, "compressed", "bytes_total")
    res = [d.med("build", s, LAYOUT, f"m{a}") for a in "xyz"]
    t2, t1 = d.med("build", s, LAYOUT, "build_total_s"), d.med("build", s, "compressed", "build_total_s")
    return [
        esc(paper.label(s)),
        count(tris),
        esc(" x ".join(str(int(m)) for m in res) if all(m is not None for m in res) else "—"),
        count(d.med("build", s, LAYOUT, "top_non_empty")),
        count(d.med("build", s, LAYOUT, "leaf_cells")),
        count(d.med("build", s, LAYOUT, "leaf_non_empty")),
        num(div_or_none(d.med("build", s, LAYOUT, "references"), tris), 3),
        num(d.med("build", s, "compressed", "references_per_triangle"), 3),
        *(mbytes(d.med("build", s, LAYOUT, f"bytes_{p}")) for p in PARTS),
        mbytes(mem),
        num(div_or_none(mem, tris), 3, "B"),
        mbytes(comp),
        ratio(div_or_none(mem, comp)),
        ms(t2),
        num(div_or_none(div_or_none(tris, t2), 1e6), 3, "M/s"),
        ms(t1),
        ratio(div_or_none(t2, t1)),
    ]


def _best_one_level(d, s) -> tuple[str | None, float | None]:
    """Our fastest one-level variant on the scene (lowest median trace time)."""
    timed = [
        (t, v)
        for v in d.variants("render", s, "trace_s")
        if not is_peer_variant(v) and not v.startswith(LAYOUT) and (t := d.med("render", s, v, "trace_s"))
    ]
    if not timed:
        return None, None
    t, v = min(timed)
    return v, _mrays(d, s, v)


def _trace_rows(d, s) -> list[list[str]]:
    rows = []
    paper_walk = _mrays(d, s, paper_walk_of(d, s))
    best, best_mrays = _best_one_level(d, s)
    peer = fastest_peer(d, s)
    for v in (v for v in d.variants("render", s, "trace_s") if v == LAYOUT or v.startswith(LAYOUT + "+")):
        m = _mrays(d, s, v)
        rows.append(
            [
                esc(paper.label(s)),
                esc(v),
                num(m, 3, "M/s"),
                num(paper_walk, 3, "M/s"),
                ratio(div_or_none(m, paper_walk)),
                esc(best or "—"),
                num(best_mrays, 3, "M/s"),
                ratio(div_or_none(m, best_mrays)),
                ratio(d.med("render", s, v, "peer_ratio")),
                esc(peer.removeprefix("embree-") if peer else "—"),
            ]
        )
    return rows


def two_level(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = [s for s in d.scenes("build") if d.med("build", s, LAYOUT, "build_total_s") is not None]
    if not scenes:
        return None
    stages = d.stages(scenes[0], LAYOUT)
    stage_rows = [
        [esc(paper.label(s)), *(ms(d.med("build", s, LAYOUT, f"stage_{st}_s")) for st in stages)] for s in scenes
    ]
    trace_rows = [r for s in scenes for r in _trace_rows(d, s)]
    body = [
        table(
            [
                "scene",
                "triangles",
                "top grid",
                "sub-grids",
                "leaf cells",
                "non-empty leaves",
                "references per triangle",
                "compressed grid's",
                *(f"memory: {p}" for p in PARTS),
                "two-level grid",
                "per triangle",
                "compressed grid",
                "two-level / compressed",
                "build",
                "triangles per second",
                "compressed build",
                "two-level / compressed",
            ],
            [_structure_row(d, s) for s in scenes],
            "A variant beyond the paper: a coarse top grid whose non-empty cells each hold a sub-grid sized "
            "from its own triangle count, both levels rank-stored (bits, a prefix count per 256 cells, one "
            "word per non-empty cell, and for a top cell its sub-grid's first leaf and resolution); memory "
            "as allocated, 1 MB = 2^20 B; build times are medians of the timed OpenCL builds (device time).",
        ),
        table(
            ["scene", *stages],
            stage_rows,
            f"The two-level build's stages on {ctx.device} (medians): the top grid as the rank build, then "
            "each sub-grid's resolution, the scans that place the sub-grids' cells, the top cells' "
            "references gathered, and the rank build's stages over all leaves at once.",
        ),
    ]
    if trace_rows:
        body.append(
            table(
                [
                    "scene",
                    "variant",
                    "primary rays",
                    "paper's walk (compressed)",
                    "speed-up",
                    "our fastest one-level variant",
                    "its speed",
                    "two-level / it",
                    "two-level / fastest Embree",
                    "Embree mode",
                ],
                trace_rows,
                "The same rays and frames as every variant of the run; the ratio to Embree is the median of "
                "the paired per-frame ratios, above 1 meaning faster. The counters section has the cells, "
                "entries and triangles behind each speed.",
            )
        )
    return section(LAYOUT, "Beyond the paper: the two-level grid", "\n".join(body))
