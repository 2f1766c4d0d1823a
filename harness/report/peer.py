"""Report sections about the speed peer: the headline that opens the report, and the Embree modes.

Every speed ratio in the report is against the fastest Embree mode of the scene (`fastest_peer`:
the C++ peer's lowest median trace time among the modes the run measured, `render.embree_modes` and the
coherent packets of every width for each BVH it built), and ours / Embree
comes from paired frames (each of our frames followed by a trace of that mode, `peer_ratio`), so
above 1 means faster than Embree at its best in this run.
"""

from __future__ import annotations

from harness.report import paper
from harness.report.accuracy import PAPER_VARIANT
from harness.report.data import (
    RunData,
    base_scene,
    device_per_triangle,
    fastest_peer,
    fps,
    paper_walk,
    peer_variants,
    smallest_peer,
)
from harness.report.html import MISSING, count, esc, mbytes, ms, num, pct, ratio, section, table
from harness.report.sections import Ctx, _paper


def mode_name(variant: str | None) -> str:
    """An Embree variant's mode as HTML (the missing mark where a run has no peer rows)."""
    return esc(variant.removeprefix("embree-")) if variant else MISSING


def best_of_ours(d: RunData, scene: str) -> str | None:
    """Our variant with the highest paired ratio against the fastest Embree."""
    rated = [
        (r, v)
        for v in d.variants("render", scene, "peer_ratio")
        if (r := d.med("render", scene, v, "peer_ratio")) is not None
    ]
    return max(rated)[1] if rated else None


def peer_caption(ctx: Ctx) -> str:
    tb = ctx.testbed
    targets = str(tb.get("embree_targets") or "").replace("(supported)", "").split()
    isa = tb.get("embree_isa_target") or (targets[-1] if targets else "?")
    config = tb.get("embree_device_config") or ""
    capped = f", capped by {config}" if config and config != "(native)" else ""
    return (
        f"Embree {tb.get('embree_version') or '?'} from C++ ({tb.get('embree_library') or 'libembree4'}; "
        f"ISA {isa}{capped}; native packets {tb.get('embree_native_packets') or '?'}; "
        f"{tb.get('embree_flags') or 'flags not recorded'}); ours: {tb.get('cl_native_float_lanes') or '?'} "
        f"float lanes native to the OpenCL device, tuning {tb.get('cl_tuning_fields') or tb.get('cl_tuning') or '?'}"
    )


def headline(ctx: Ctx) -> str | None:
    """Per stand-in, at a glance: memory against the paper's, build and frame, ours against Embree, agreement."""
    d = ctx.data
    scenes = d.scenes("build") or d.scenes("render")
    if not scenes:
        return None
    rows = []
    for s in scenes:
        p = paper.table2(base_scene(s))
        unc, comp = d.med("build", s, "uncompressed", "bytes_total"), d.med("build", s, "compressed", "bytes_total")
        p_ratio = p["uncompressed_grid_memory_mb"] / p["compressed_grid_memory_mb"] if p else None
        best = best_of_ours(d, s)
        agree = [
            a for v in d.variants("render", s, "agreement") if (a := d.med("render", s, v, "agreement")) is not None
        ]
        rows.append(
            [
                esc(paper.label(s)),
                count(d.med("build", s, "compressed", "triangles")),
                mbytes(comp),
                ratio(unc / comp if unc and comp else None),
                _paper(ratio(p_ratio)),
                ms(d.med("build", s, "compressed", "build_total_s")),
                num(fps(d.med("render", s, paper_walk(d, s), "frame_s")), 3, "fps"),
                ratio(d.med("render", s, paper_walk(d, s), "peer_ratio")),
                esc(best) if best else MISSING,
                ratio(d.med("render", s, best, "peer_ratio") if best else None),
                num(device_per_triangle(d, s, best), 3, "B"),
                mode_name(fastest_peer(d, s)),
                num(device_per_triangle(d, s, fastest_peer(d, s)), 3, "B"),
                mode_name(smallest_peer(d, s)),
                num(device_per_triangle(d, s, smallest_peer(d, s)), 3, "B"),
                pct(min(agree), 3) if agree else MISSING,
                pct(d.med("accuracy", s, PAPER_VARIANT, "differ_share"), 4),
            ]
        )
    return section(
        "headline",
        "At a glance",
        table(
            [
                "scene",
                "triangles",
                "compressed grid",
                "uncompressed / compressed",
                "paper",
                "build (compressed)",
                "frame rate (paper's walk)",
                "paper's walk / fastest Embree",
                "our fastest variant",
                "it / fastest Embree",
                "its device memory per triangle",
                "fastest Embree mode",
                "its memory per triangle",
                "smallest Embree mode",
                "its memory per triangle",
                "rays agreeing with Embree (worst variant)",
                "paper's test: rays differing from float64",
            ],
            rows,
            f"Ours on {ctx.device}; ratios are speed against the fastest Embree mode of each scene in this run "
            f"({peer_caption(ctx)}), from paired frames: above 1 means faster than Embree at its best. "
            "Device memory per triangle: everything the variant holds on the device to trace (triangles, grid, "
            "block bits, boxed references), against Embree's own count of geometry plus BVH. "
            "Paper columns in brown (GTX 660 Ti). The last column is the accuracy experiment's share of rays "
            "whose hit differs from the float64 reference with the paper's Moller-Trumbore and walk (a dash when "
            "the run has no accuracy rows). Details in the sections below.",
        ),
    )


def peer_section(ctx: Ctx) -> str | None:
    """Every Embree mode of the run per scene: Mrays/s, its BVH build and memory, the fastest marked."""
    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        best = fastest_peer(d, s)
        rays = d.med("render", s, paper_walk(d, s), "rays") or next(
            (r for v in d.variants("render", s, "rays") if (r := d.med("render", s, v, "rays"))), None
        )
        tris = d.med("build", s, "compressed", "triangles")
        for v in peer_variants(d, s):
            t, nbytes = d.med("render", s, v, "trace_s"), d.med("render", s, v, "bytes_total")
            rows.append(
                [
                    esc(paper.label(s)),
                    mode_name(v) + (" (fastest)" if v == best else ""),
                    num(rays / t / 1e6 if rays and t else None, 3, "M/s"),
                    ms(d.med("render", s, v, "bvh_build_s")),
                    mbytes(nbytes),
                    num(nbytes / tris if nbytes and tris else None, 3, "B"),
                ]
            )
    if not rows:
        return None
    return section(
        "peer",
        "The speed peer: Embree from C++",
        table(
            ["scene", "mode", "primary rays", "BVH build", "Embree memory", "per triangle"],
            rows,
            f"{peer_caption(ctx)}, on the run's primary rays in tile order (16 consecutive rays are a 4 x 4 pixel "
            "block). A mode is <packet><c|i>-<robust|fast>-<quality>[-compact]: rays per "
            "call (rtcIntersect1/4/8/16), coherent or incoherent query flag, robust mode on or off, BVH build "
            "quality, Embree's compact BVH layout. Times are C++ steady_clock wall time on all cores (median of the "
            "frames), the build is rtcCommitScene; memory is Embree's own count (device memory monitor): geometry "
            "plus BVH. Embree's documentation recommends coherent packets of the CPU's native width for primary "
            "rays; every run measures the coherent fast 4, 8 and 16-ray packets of each BVH it builds beside the "
            "configured modes, and the fastest mode is the peer of every ratio in this report.",
        ),
    )
