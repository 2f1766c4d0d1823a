"""The report's figure sections (Figures 3, 4, 5 and 1): each draws its PNG into the report folder
and returns the section's HTML with a table of the plotted numbers, or None without its rows."""

from __future__ import annotations

import html
import shutil

import numpy as np

from harness.report import figures, paper
from harness.report.data import base_scene, crossovers, fastest_peer, fps
from harness.report.html import MB, MISSING, count, esc, figure, mbytes, ms, note, num, pct, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant


def figure3(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = [s for s in d.scenes("build") if d.stages(s)]
    if not scenes:
        return None
    stages = list(dict.fromkeys(st for s in scenes for st in d.stages(s)))
    med = np.array([[d.med("build", s, "compressed", f"stage_{st}_s") or 0.0 for st in stages] for s in scenes])
    shares = med / np.maximum(med.sum(axis=1, keepdims=True), 1e-300)
    png = figures.figure3(ctx.out / "figure3.png", [paper.label(s) for s in scenes], stages, shares)
    rows, top = [], []
    for i, s in enumerate(scenes):
        for j, st in enumerate(stages):
            stat = d.stat("build", s, "compressed", f"stage_{st}_s")
            if stat:
                rows.append(
                    [
                        esc(paper.label(s)) if j == 0 else "",
                        f"<code>{esc(st)}</code>",
                        ms(stat.median),
                        ms(stat.min),
                        ms(stat.max),
                        pct(shares[i, j]),
                        esc(stat.n),
                    ]
                )
        top.append((paper.label(s), stages[int(np.argmax(shares[i]))]))
    fill = [lab for lab, st in top if st == "fill_offsets"]
    words = (
        f"FILLOFFSETS is the largest stage in {len(fill)} of {len(top)} scenes"
        + (f" ({', '.join(fill)})" if fill else "")
        + ". Elsewhere the largest: "
        + (", ".join(f"{lab}: {st}" for lab, st in top if st != "fill_offsets") or "none")
        + "."
    )
    claim = paper.reference()["figures"]["figure3"]["claim"]
    body = [
        figure(
            png,
            "stacked bars of build time share per stage",
            f"Share of the compressed build's time per stage (medians over repeats) on {esc(ctx.device)}.",
        ),
        note(f"Paper (GTX 660 Ti): “{esc(claim)}” This run: {esc(words)}"),
        table(
            ["scene", "stage", "median", "min", "max", "share of total", "repeats"],
            rows,
            "Per-stage device time from OpenCL profiling events; share = stage median / sum of stage medians.",
            "text2",
        ),
    ]
    return section("figure3", "Figure 3: time per build stage", "\n".join(body))


def figure4(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = d.scenes("build")
    has_mem = any(d.med("build", s, "compressed", "bytes_total") for s in scenes)
    render = d.scenes("render")
    if not has_mem and not render:
        return None
    body = []
    if has_mem:
        labels = [paper.label(s) for s in scenes]
        scene_b = [d.med("build", s, "scene", "bytes_total") or 0.0 for s in scenes]
        totals = {
            v: [scene_b[i] + b if (b := d.med("build", s, v, "bytes_total")) else None for i, s in enumerate(scenes)]
            for v in ("uncompressed", "compressed")
        }
        ours = {f"scene + {v} grid": [t / MB if t else None for t in ts] for v, ts in totals.items()}
        pscenes = [k for k in paper.SCENES if paper.table2(k)]
        pref = (
            [paper.label(k) for k in pscenes],
            {
                f"scene + {v} grid": [
                    paper.table2(k)["scene_memory_mb"] + paper.table2(k)[f"{v}_grid_memory_mb"] for k in pscenes
                ]
                for v in ("uncompressed", "compressed")
            },
        )
        png = figures.figure4a(ctx.out / "figure4a.png", labels, ours, pref)
        rows = [
            [
                esc(labels[i]),
                mbytes(scene_b[i]),
                mbytes(totals["uncompressed"][i]),
                mbytes(totals["compressed"][i]),
                _reduction(totals["uncompressed"][i], totals["compressed"][i]),
            ]
            for i in range(len(scenes))
        ]
        body += [
            "<h3>(a) Memory</h3>",
            figure(
                png,
                "memory with and without compression",
                "Scene + grid memory with and without compression; left this run, right the paper's Table 2.",
            ),
            table(["scene", "scene memory", "scene + uncompressed grid", "scene + compressed grid", "reduction"], rows),
        ]
    else:
        body.append(note("Memory rows (experiment “build”, bytes_total) are missing.", "warn"))
    series: dict[str, dict[str, float | None]] = {}
    for s in render:  # ours per variant, and Embree in its fastest mode on the scene
        peer = fastest_peer(d, s)
        for v in d.variants("render", s, "frame_s"):
            if v == peer or not is_peer_variant(v):
                series.setdefault("Embree, fastest mode" if v == peer else v, {})[s] = fps(
                    d.med("render", s, v, "frame_s")
                )
    if series:
        labels = [paper.label(s) for s in render]
        plotted = {v: [vals.get(s) for s in render] for v, vals in series.items()}
        png = figures.figure4b(
            ctx.out / "figure4b.png",
            labels,
            plotted,
            [paper.table2(base_scene(s)).get("frame_rate_fps") for s in render],
            ctx.device,
        )
        rows = [[esc(labels[i])] + [num(plotted[v][i], 3, "fps") for v in plotted] for i in range(len(render))]
        body += [
            "<h3>(b) Frame rates</h3>",
            figure(
                png,
                "frame rates per scene and layout",
                f"Frames per second (1 / median frame time) per layout on {esc(ctx.device)}; Embree from C++ "
                "on all cores in the scene's fastest mode (section “The speed peer”); diamonds: the paper's "
                "compressed grid on a GTX 660 Ti.",
            ),
            table(["scene", *list(plotted)], rows),
        ]
    else:
        body.append(note("Frame rates are missing: this run has no render rows (experiment “render”).", "warn"))
    return section("figure4", "Figure 4: memory and frame rates", "\n".join(body))


def _reduction(uncompressed: float | None, compressed: float | None) -> str:
    """The memory reduction uncompressed / compressed, or MISSING where either total is."""
    return num(uncompressed / compressed, 3, "×") if uncompressed and compressed else MISSING


def figure5_points(d) -> list[tuple]:
    pts = []
    for s in d.scenes("figure5"):
        g, c = d.med("figure5", s, "opencl", "fill_offsets_s"), d.med("figure5", s, "cpp", "fill_offsets_s")
        mx, tris = d.med("figure5", s, "grid", "mx"), d.med("figure5", s, "grid", "triangles")
        if None not in (g, c, mx, tris) and g > 0 and c > 0:
            pts.append((mx, tris, g, c, s))
    return sorted(pts)


def crossover_words(pts, crossings) -> str:
    if not crossings:
        wins = (
            "OpenCL" if all(g < c for _, _, g, c, _ in pts) else "C++" if all(g > c for _, _, g, c, _ in pts) else None
        )
        side = f"{wins} is faster at every measured size" if wins else "the two are equal at every measured size"
        return (
            f"No crossover: {side} (Mx {pts[0][0]:,.0f} to {pts[-1][0]:,.0f}, "
            f"{html.unescape(count(pts[0][1]))} to {html.unescape(count(pts[-1][1]))} triangles)."
        )
    parts = []
    for c in crossings:
        small, large = ("C++", "OpenCL") if c.cpp_wins_below else ("OpenCL", "C++")
        parts.append(
            f"{small} is faster below and {large} above Mx ≈ {c.mx:,.0f} (between measured Mx "
            f"{c.between[0]:,.0f} and {c.between[1]:,.0f}; about {html.unescape(count(c.triangles))} triangles)"
        )
    return "Crossover: " + "; ".join(parts) + "."


def figure5(ctx: Ctx) -> str | None:
    pts = figure5_points(ctx.data)
    if len(pts) < 1:
        return None
    mx, tris, g, c, _names = (list(x) for x in zip(*pts, strict=False))
    cross = crossovers(mx, tris, g, c)
    png = figures.figure5(ctx.out / "figure5.png", mx, tris, g, c, cross, ctx.device)
    words = crossover_words(pts, cross)
    claim = paper.reference()["figures"]["figure5"]["claim"]
    rows = [[esc(n), count(t), esc(f"{m:,.0f}"), ms(a), ms(b), num(a / b, 3, "×")] for m, t, a, b, n in pts]
    body = [
        figure(
            png,
            "FILLOFFSETS time against Mx and triangles",
            f"FILLOFFSETS median time, OpenCL on {esc(ctx.device)} vs single-threaded C++; dashed: crossover.",
        ),
        note(f"<b>{esc(words)}</b>"),
        note(f"Paper (GTX 660 Ti vs AMD FX 8350): “{esc(claim)}”"),
        table(["sweep point", "triangles", "Mx", "OpenCL", "C++", "OpenCL / C++"], rows),
    ]
    return section("figure5", "Figure 5: FILLOFFSETS on OpenCL vs C++", "\n".join(body))


def figure1(ctx: Ctx, run_dir) -> str | None:
    """Every `files/figure1_<scene>.png` of the run, captioned with its grid's two memory figures
    (the figure1 rows of that scene, or the only figure1 rows there are)."""
    d = ctx.data
    row_scenes = d.scenes("figure1")
    shown = []
    for src in sorted((run_dir / "files").glob("figure1_*.png")):
        s = src.stem[len("figure1_") :]
        rows_of = s if s in row_scenes else row_scenes[0] if len(row_scenes) == 1 else s
        shutil.copyfile(src, ctx.out / src.name)
        comp, unc = (d.med("figure1", rows_of, v, "bytes_total") for v in ("compressed", "uncompressed"))
        tris = d.med("build", s, "compressed", "triangles")
        ref = paper.reference()["figures"]["figure1"]
        cap = (
            f"{esc(paper.label(s))}"
            + (f" ({count(tris)} triangles)" if tris else "")
            + f" rendered on {esc(ctx.device)}. The grid is compressed to {mbytes(comp)}; an uncompressed uniform "
            f"grid of the same dimensions uses {mbytes(unc)}"
            + (f" ({unc / comp:.2f}×)" if comp and unc else "")
            + f". Paper (Lucy, 28 Mtri, GTX 660 Ti): {ref['compressed_grid_memory_mb']} MB vs "
            f"{ref['uncompressed_grid_memory_mb']} MB "
            f"({ref['uncompressed_grid_memory_mb'] / ref['compressed_grid_memory_mb']:.2f}×)."
        )
        shown.append(figure(src.name, f"rendering of {s}", cap))
    if not shown:
        return (
            None
            if not row_scenes
            else section(
                "figure1", "Figure 1: rendering", note("The figure1 rows exist but the image file is missing.", "warn")
            )
        )
    return section("figure1", "Figure 1: rendering", "\n".join(shown))
