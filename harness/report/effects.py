"""The report's effects section: what each declared effect costs per frame, on each walk.

For every scene of the render experiment whose frames simulate more than diffuse shading (a
[[scenes]] entry's `effects`), one row per traced variant (layout, skipping, slice walk): the
median device time per frame of the primary trace, of each effect's stages (shadows: generating
the shadow rays and their any-hit walk; AO: the same for its rays) and of the shading, with the
effect's share of the frame and its secondary rays per second; beside them, Embree's occlusion
queries (C++, the fastest of rtcOccluded1 and rtcOccluded4/8/16 incoherent or coherent for that ray
kind, in the run's fastest Embree scene) on the same frame's same rays, paired per frame. A scene
that declares no effect has no rows here, and no effect code ran for it.
"""

from __future__ import annotations

from harness.report import paper
from harness.report.html import MISSING, esc, ms, num, section, table
from harness.report.sections import Ctx

EXP = "render"
KINDS = (("shadow", "shadows", ("make_shadow_rays", "trace_shadow")), ("ao", "AO", ("make_ao_rays", "trace_ao")))


def _stage(d, s, v, stages) -> float | None:
    parts = [d.med(EXP, s, v, f"stage_{st}_s") for st in stages]
    return sum(parts) if all(p is not None for p in parts) else None


def _fastest(d, s, kind: str) -> str:
    """The Embree occlusion mode with the lowest median time on the scene's rays of this kind."""
    timed = [
        (t, v)
        for v in d.variants(EXP, s, f"occluded_{kind}_s")
        if (t := d.med(EXP, s, v, f"occluded_{kind}_s")) is not None
    ]
    return min(timed)[1].removeprefix("embree-") if timed else "mode not recorded"


def effects(ctx: Ctx) -> str | None:
    d = ctx.data
    rows = []
    for s in d.scenes(EXP):
        kinds = [k for k in KINDS if d.variants(EXP, s, f"stage_{k[2][1]}_s")]
        if not kinds:
            continue
        for j, v in enumerate(d.variants(EXP, s, "stage_trace_primary_s")):
            frame = d.med(EXP, s, v, "frame_s")
            cells = [
                esc(paper.label(s)) if j == 0 else "",
                f"<code>{esc(v)}</code>",
                ms(frame),
                ms(d.med(EXP, s, v, "stage_trace_primary_s")),
            ]
            for kind, _, stages in KINDS:
                if (kind, _, stages) not in kinds:
                    cells += [MISSING] * 4
                    continue
                cost, n = _stage(d, s, v, stages), d.med(EXP, s, v, f"rays_{kind}")
                trace = d.med(EXP, s, v, f"stage_{stages[1]}_s")
                peer = d.med(EXP, s, v, f"peer_occluded_{kind}_s")
                cells += [
                    ms(cost),
                    num(cost / frame * 100, 3, "%") if cost and frame else MISSING,
                    num(n / trace / 1e6, 3) if n and trace else MISSING,
                    f"{ms(peer)} ({num(n / peer / 1e6, 3)}, {esc(_fastest(d, s, kind))})" if peer and n else MISSING,
                ]
            cells.append(ms(d.med(EXP, s, v, "stage_shade_diffuse_s")))
            rows.append(cells)
    if not rows:
        return None
    head = ["scene", "variant", "frame", "primary trace"]
    for _, label, _ in KINDS:
        head += [f"{label}", f"{label} share", f"{label} Mrays/s", "fastest Embree occlusion (Mrays/s, mode)"]
    head.append("shading")
    return section(
        "effects",
        "Effects: what shadows and ambient occlusion cost per frame",
        table(
            head,
            rows,
            f"Median device time per frame on {esc(ctx.device)} of each declared effect's stages "
            "(ray generation and the any-hit walk of the grid, one ray per work-item on every variant: secondary rays "
            "are not coherent enough for the packet walks), its share of the frame and its secondary rays per second; "
            "Embree: C++ wall time on all cores of its fastest occlusion mode for that ray kind (rtcOccluded1, or "
            "rtcOccluded4, 8 or 16 with the incoherent or the coherent flag, measured on the first frame's rays) in "
            "the run's fastest Embree scene, on the same frame's same rays, timed right after each frame. Scenes "
            "declare their effects in the config's [[scenes]] entries; the paper's "
            "scenes are diffuse only.",
            "text2",
        ),
    )
