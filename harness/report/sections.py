"""The report's table sections: header and testbed, differences from the paper, Tables 2 and 1,
agreement with Embree and the raw results. Each function returns a section's HTML, or None when
the run has none of its rows (the page then lists it as missing)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from harness.report import paper
from harness.report.data import (
    RunData,
    base_scene,
    device_per_triangle,
    fastest_peer,
    fps,
    paper_walk,
    smallest_of_ours,
    smallest_peer,
)
from harness.report.host_memory import phases_table
from harness.report.html import (
    MISSING,
    count,
    esc,
    exact,
    kv_table,
    mbytes,
    ms,
    note,
    num,
    paper_mb,
    pct,
    printed,
    ratio,
    section,
    small,
    table,
)


@dataclass
class Ctx:
    """What every section reads: the rows, the run's meta and where the report is being written."""

    data: RunData
    meta: dict
    run_id: str
    out: Path
    missing: list[str] = field(default_factory=list)

    @property
    def testbed(self) -> dict:
        tb = self.meta.get("testbed")
        return {str(k): v for k, v in (tb if isinstance(tb, dict) else self.meta).items()}

    @property
    def config(self) -> dict:
        """{path, hash, text} whether meta nests them under "config" or flattens them."""
        c, m = self.meta.get("config"), self.meta
        if isinstance(c, dict):
            return {"path": c.get("path", ""), "hash": c.get("hash", c.get("text_hash", "")), "text": c.get("text", "")}
        return {
            "path": c or m.get("config_path", ""),
            "hash": m.get("config_hash", ""),
            "text": m.get("config_text", ""),
        }

    @property
    def config_toml(self) -> dict:
        try:
            return tomllib.loads(self.config["text"] or "")
        except tomllib.TOMLDecodeError:
            return {}

    @property
    def device(self) -> str:
        return str(self.testbed.get("cl_device") or "the OpenCL device")


def _paper(text: str) -> str:
    return f'<span class="paper">{text}</span>'


def wall_summary(walls: dict) -> str:
    """'<total> min: render <m> min, accuracy <m> min, ...' from meta's wall_s (seconds per part,
    keyed 'measurement/scene'; 'scene/NAME' is a scene's generation or loading)."""
    if not walls:
        return "—"
    per: dict[str, float] = {}
    for key, seconds in walls.items():
        what = key.split("/", 1)[0]
        per[what] = per.get(what, 0.0) + float(seconds)
    parts = ", ".join(
        f"{'scenes' if k == 'scene' else k} {v / 60:.1f} min" for k, v in sorted(per.items(), key=lambda kv: -kv[1])
    )
    return f"{sum(per.values()) / 60:.1f} min: {parts}"


def absent_parts(meta: dict) -> list[dict]:
    """meta.json's `absent`: the optional parts (harness.optional) the run went without."""
    absent = meta.get("absent")
    return [a for a in absent if isinstance(a, dict)] if isinstance(absent, list) else []


def absent_note(ctx: Ctx) -> str:
    """A warning naming each optional part the run went without, why, and what it left out."""
    items = "".join(
        f"<li><b>{esc(a.get('part', '?'))}</b> ({esc(a.get('module', '?'))}: {esc(a.get('reason', ''))}): "
        f"left out {esc(a.get('left_out', ''))}.</li>"
        for a in absent_parts(ctx.meta)
    )
    return f'<div class="warn">This run went without optional parts:<ul>{items}</ul></div>' if items else ""


def header(ctx: Ctx) -> str:
    tb, cfg, m = ctx.testbed, ctx.config, ctx.meta
    run = kv_table(
        [
            ("run id", esc(ctx.run_id)),
            ("config", esc(cfg["path"] or "—")),
            ("config hash", esc(cfg["hash"] or "—")),
            ("started", esc(m.get("started", "—"))),
            ("finished", esc(m.get("finished", "—"))),
            ("status", esc(m.get("status", "—"))),
            ("artefacts requested", esc(", ".join(m.get("artefacts", [])) or "—")),
            ("wall time by measurement", esc(wall_summary(m.get("wall_s") or {}))),
            ("optional parts absent", esc(", ".join(a.get("part", "?") for a in absent_parts(m)) or "none")),
        ]
    )
    pocl = tb.get("version_pocl-binary-distribution") or (
        tb.get("cl_platform_version", "") if "pocl" in str(tb.get("cl_platform_version", "")).lower() else ""
    )
    libs = ", ".join(f"{k[len('version_') :]} {v}" for k, v in sorted(tb.items()) if k.startswith("version_") and v)
    dirty = str(tb.get("git_dirty", "")).lower() == "true"
    commit = esc(tb.get("git_commit", "") or "unknown") + (
        ' <span class="bad">(dirty working tree)</span>' if dirty else " (clean)"
    )
    rows = [
        ("CPU", tb.get("cpu")),
        ("cores", tb.get("cpu_cores")),
        ("memory", f"{tb['memory_gib']} GiB" if tb.get("memory_gib") else None),
        ("OS", tb.get("os")),
        ("Python", tb.get("python")),
        ("OpenCL platform", " ".join(str(tb.get(k, "")) for k in ("cl_platform", "cl_platform_version")).strip()),
        ("OpenCL device", " ".join(str(tb.get(k, "")) for k in ("cl_device", "cl_device_version")).strip()),
        ("OpenCL driver", tb.get("cl_driver_version")),
        ("compute units", tb.get("cl_compute_units")),
        (
            "our kernels' ISA",
            f"{tb['cl_native_float_lanes']} float lanes native to the device; tuning "
            f"{tb.get('cl_tuning', '?')}: {tb.get('cl_tuning_fields', '?')}"
            if tb.get("cl_native_float_lanes")
            else None,
        ),
        (
            "Embree's ISA",
            f"peer {tb.get('embree_isa_target') or '?'} ({tb.get('embree_device_config') or 'native'}; native "
            f"packets {tb.get('embree_native_packets') or '?'}), oracle {tb.get('embree_oracle_isa_target') or '?'}"
            if tb.get("embree_isa_target")
            else None,
        ),
        ("PoCL version", pocl),
        ("POCL_*/PYOPENCL_* settings", tb.get("pocl_settings") or "none"),
        ("libraries", libs),
    ]
    testbed = kv_table([(k, esc(v) if v else MISSING) for k, v in rows] + [("git commit", commit)])
    return section("run", "Run", run + phases_table(m)) + "\n" + section("testbed", "Testbed", testbed)


def differences(ctx: Ctx) -> str:
    tb, ref = ctx.testbed, paper.reference()
    cfg = ctx.config_toml
    platform = str(tb.get("cl_platform", "OpenCL"))
    kind = (
        "PoCL: OpenCL on the CPU"
        if "portable computing" in platform.lower() or "pocl" in platform.lower()
        else platform
    )
    items = [
        f"<li><b>Device.</b> This run: {esc(ctx.device)} ({esc(kind)}) on {esc(tb.get('cpu', 'an unknown CPU'))}. "
        f"Paper: a {esc(ref['testbed']['gpu'])} GPU ({esc(ref['testbed']['gpu_memory'])}) in a "
        f"{esc(ref['testbed']['cpu'])} machine. Absolute times are not comparable; ratios measured in "
        f"the same run (OpenCL vs C++, grid vs Embree) are.</li>",
        "<li><b>Scenes.</b> Procedural stand-ins generated to the paper's triangle counts, not the real "
        "scans (Fairy Forest, Conference, Stanford Buddha, Thai Statue, Lucy).</li>",
    ]
    scales = {str(s.get("name")): float(s.get("scale", 1.0)) for s in cfg.get("scenes", []) if isinstance(s, dict)}
    render, grid = cfg.get("render", {}), cfg.get("grid", {})
    if render.get("size") and int(render["size"]) != 1024:
        items.append(f"<li><b>Image size.</b> {int(render['size'])}² pixels instead of the paper's 1024².</li>")
    if grid.get("rho") and float(grid["rho"]) != ref["paper"]["rho"]:
        items.append(f"<li><b>Grid density.</b> ρ = {esc(grid['rho'])} instead of the paper's 5.</li>")
    small = {k: v for k, v in scales.items() if v < 1}
    if small:
        items.append(
            "<li><b>Scale.</b> "
            + esc(", ".join(f"{paper.label(k)} at {v:g}" for k, v in small.items()))
            + " of the paper's triangle count: a smaller grid, so times and ratios move.</li>"
        )
    rows = []
    for s in ctx.data.scenes("build"):
        ours, theirs = ctx.data.med("build", s, "compressed", "triangles"), paper.table2(base_scene(s)).get("triangles")
        rows.append(
            [
                esc(paper.label(s)),
                count(ours),
                _paper(count(theirs)),
                pct(ours / theirs, 2) if ours and theirs else MISSING,
                esc(f"{scales[s]:g}") if s in scales else MISSING,
            ]
        )
    tbl = (
        table(["scene", "triangles (ours)", "triangles (paper)", "ours / paper", "configured scale"], rows)
        if rows
        else ""
    )
    return section("differences", "How this run differs from the paper", f"<ul>{''.join(items)}</ul>{tbl}")


def _mem(ctx, s, variant):
    return ctx.data.med("build", s, variant, "bytes_total")


DEVICE_HEADERS = (
    "device memory per triangle, paper's walk",
    "our smallest variant",
    "per triangle",
    "fastest Embree, per triangle",
    "smallest Embree",
    "per triangle",
)
DEVICE_CAPTION = (
    "Device memory per triangle is everything a traced variant holds on the device to trace (the "
    "triangles, every grid array, block bits, boxed references: the render rows bytes_device_*), "
    "beside Embree's own count for its fastest and its smallest mode."
)


def device_columns(d: RunData, s: str, fastest: str | None) -> list[str]:
    """The `DEVICE_HEADERS` cells of a scene: device bytes per triangle of the paper's walk, of our
    smallest variant, of the fastest and of the smallest Embree mode."""
    ours, small = smallest_of_ours(d, s), smallest_peer(d, s)
    return [
        num(device_per_triangle(d, s, paper_walk(d, s)), 3, "B"),
        esc(ours) if ours else MISSING,
        num(device_per_triangle(d, s, ours), 3, "B"),
        num(device_per_triangle(d, s, fastest), 3, "B"),
        esc(small.removeprefix("embree-")) if small else MISSING,
        num(device_per_triangle(d, s, small), 3, "B"),
    ]


def table2(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = d.scenes("build")
    if not scenes:
        return None
    mem, other, speed = [], [], []
    with_two = any(_mem(ctx, s, "two_level") for s in scenes)  # the opt-in layout, where the run built it
    for s in scenes:
        p = paper.table2(base_scene(s))
        unc, comp = _mem(ctx, s, "uncompressed"), _mem(ctx, s, "compressed")
        p_ratio = p["uncompressed_grid_memory_mb"] / p["compressed_grid_memory_mb"] if p else None
        peer = fastest_peer(d, s)
        embree, compact = d.med("render", s, peer, "bytes_total") if peer else None, _mem(ctx, s, "compact")
        rank, two = _mem(ctx, s, "rank"), _mem(ctx, s, "two_level")
        mem.append(
            [
                esc(paper.label(s)),
                count(d.med("build", s, "compressed", "triangles")),
                _paper(count(p.get("triangles"))),
                mbytes(_mem(ctx, s, "scene")),
                _paper(paper_mb(p.get("scene_memory_mb"))),
                mbytes(unc),
                _paper(paper_mb(p.get("uncompressed_grid_memory_mb"))),
                mbytes(comp),
                _paper(paper_mb(p.get("compressed_grid_memory_mb"))),
                ratio(unc / comp if unc and comp else None),
                _paper(ratio(p_ratio)),
            ]
        )
        other.append(
            [
                esc(paper.label(s)),
                mbytes(comp),
                mbytes(compact),
                ratio(compact / comp if compact and comp else None),
                mbytes(rank),
                ratio(rank / comp if rank and comp else None),
                *([mbytes(two), ratio(two / comp if two and comp else None)] if with_two else []),
                mbytes(embree),
                ratio(embree / comp if embree and comp else None),
                esc(peer.removeprefix("embree-")) if peer else MISSING,
                *device_columns(d, s, peer),
            ]
        )
        frame = d.med("render", s, paper_walk(d, s), "frame_s")
        speed.append(
            [
                esc(paper.label(s)),
                ms(d.med("build", s, "compressed", "build_total_s")),
                _paper(printed(p.get("build_time_ms"), "ms", 2)),
                ms(d.med("build", s, "rank", "build_total_s")),
                num(fps(frame), 3, "fps"),
                _paper(printed(p.get("frame_rate_fps"), "fps", 2)),
                num(fps(d.med("render", s, paper_walk(d, s, "rank"), "frame_s")), 3, "fps"),
            ]
        )
    body = [
        table(
            [
                "scene",
                "triangles",
                "paper",
                "scene memory",
                "paper",
                "uncompressed grid",
                "paper",
                "compressed grid",
                "paper",
                "uncompressed / compressed",
                "paper",
            ],
            mem,
            "Memory. Ours: bytes of the arrays actually allocated, 1 MB = 2^20 B. Uncompressed = KS09 "
            "(8 B per cell + L); compressed = D + O + H + L. Paper columns in brown (GTX 660 Ti).",
        ),
        table(
            [
                "scene",
                "compressed grid",
                "compact grid [LD08]",
                "compact / compressed",
                "rank grid (ours)",
                "rank / compressed",
                *(["two-level grid (ours)", "two-level / compressed"] if with_two else []),
                "Embree BVH + geometry",
                "Embree / compressed",
                "Embree mode",
                *DEVICE_HEADERS,
            ],
            other,
            "Other structures of this run: the compact grid is 4 (M + 1) + L; the rank grid, our variant "
            "with no FILLOFFSETS, is D + R (a prefix count per 256 cells) + C (nonEmpty + 1) + L; "
            + (
                "the two-level grid (a variant beyond the paper) is both levels' D + R + C and its L; "
                if with_two
                else ""
            )
            + "Embree's is its own count (device memory monitor) of geometry plus BVH for the fastest mode "
            "(the paper gives none of them). " + DEVICE_CAPTION,
        ),
    ]
    body.append(
        table(
            [
                "scene",
                "build time, compressed",
                "paper (GTX 660 Ti)",
                "build time, rank",
                "frame rate, compressed",
                "paper (GTX 660 Ti)",
                "frame rate, rank",
            ],
            speed,
            f"Ours on {ctx.device}. Build time: median of the build's total over the repeats "
            "(compressed: FILLOFFSETS on OpenCL; rank: no FILLOFFSETS, a popcount scan instead). "
            "Frame rate: 1 / median frame time, the same traversal for both.",
        )
    )
    if not d.has("render", "frame_s"):
        body.append(note("Frame rates are missing: this run has no render rows (experiment “render”).", "warn"))
    return section("table2", "Table 2: scene statistics, memory and performance", "\n".join(body))


def _with_cpp_fill(total: float | None, gpu_fill: float | None, cpp_fill: float | None) -> float | None:
    """The build's total with its FILLOFFSETS stage swapped for the C++ one's, where all three are known."""
    if total is None or gpu_fill is None or cpp_fill is None:
        return None
    return total - gpu_fill + cpp_fill


def table1(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = [s for s in d.scenes("build") if d.med("build", s, "compressed", "build_total_s") is not None]
    if not scenes:
        return None
    rows, peers = [], []
    for s in scenes:
        p = paper.table1(base_scene(s))
        total = d.med("build", s, "compressed", "build_total_s")
        gpu_fill, cpp_fill = (
            d.med("build", s, "compressed", "stage_fill_offsets_s"),
            d.med("build", s, "cpp", "fill_offsets_s"),
        )
        cpp_total = _with_cpp_fill(total, gpu_fill, cpp_fill)
        rows.append(
            [
                esc(paper.label(s)),
                ms(total),
                _paper(printed(p.get("compressed_build_fill_gpu_ms"), "ms")),
                ms(cpp_total),
                _paper(printed(p.get("compressed_build_fill_cpu_ms"), "ms")),
                ratio(total / cpp_total if total is not None and cpp_total else None),
                _paper(
                    ratio(p["compressed_build_fill_gpu_ms"] / p["compressed_build_fill_cpu_ms"])
                    if "compressed_build_fill_cpu_ms" in p
                    else MISSING
                ),
                num(fps(d.med("render", s, paper_walk(d, s), "frame_s")), 3, "fps"),
                _paper(printed(p.get("compressed_fps"), "fps")),
            ]
        )
        if p:
            peers.append(
                [
                    esc(paper.label(s)),
                    _paper(printed(p.get("grid_build_ms"), "ms")),
                    _paper(printed(p.get("grid_fps"), "fps")),
                    _paper(printed(p.get("two_level_build_ms"), "ms")),
                    _paper(printed(p.get("two_level_fps"), "fps")),
                ]
            )
    body = [
        table(
            [
                "scene",
                "build, FILLOFFSETS on OpenCL",
                "paper, on GPU",
                "build, FILLOFFSETS in C++",
                "paper, on CPU",
                "OpenCL / C++ build",
                "paper GPU / CPU",
                "frame rate",
                "paper",
            ],
            rows,
            f"Ours on {ctx.device}: compressed build total (median); the C++ column replaces the OpenCL "
            "FILLOFFSETS median by the single-threaded C++ median. Paper: GTX 660 Ti.",
        )
    ]
    if peers:
        body.append("<h3>The paper's peers, as it quotes them</h3>")
        body.append(
            table(
                ["scene", "Grid [KS09] build (GTX 280)", "fps", "2lvl Grid [KBS11] build (GTX 470)", "fps"],
                peers,
                "Not measured here; the Thai Statue frame rates were not specified in those articles.",
            )
        )
    if not d.has("build", "fill_offsets_s"):
        body.append(note("The C++ FILLOFFSETS rows (variant “cpp”) are missing, so the C++ column is empty.", "warn"))
    if not d.has("render", "frame_s"):
        body.append(note("Frame rates are missing: this run has no render rows.", "warn"))
    return section("table1", "Table 1: build time with FILLOFFSETS on OpenCL and in C++, frame rate", "\n".join(body))


def agreement(ctx: Ctx) -> str | None:
    d = ctx.data
    rows = []
    for s in d.scenes("render"):
        for v in d.variants("render", s, "agreement"):
            a = d.med("render", s, v, "agreement")
            cell = pct(a, 3)
            rows.append(
                [
                    esc(paper.label(s)),
                    esc(v),
                    f'<span class="bad">{cell}</span>' if a is not None and a < 0.999 else cell,
                    small(d.med("render", s, v, "max_t_diff_rel")),
                    exact(d.med("render", s, v, "rays")),
                    num(d.med("render", s, v, "cells_per_ray"), 3),
                    num(d.med("render", s, v, "tris_per_ray"), 3),
                ]
            )
    if not rows:
        return None
    return section(
        "agreement",
        "Agreement with Embree",
        table(
            [
                "scene",
                "layout",
                "rays agreeing with Embree",
                "max |t − t_embree| / diagonal",
                "rays",
                "cells per ray",
                "triangles per ray",
            ],
            rows,
            "A ray agrees when its hit/miss and triangle id equal Embree's on the same ray buffer; "
            "below 99.9 % is flagged. The t difference is over rays whose ids differ.",
            "text2",
        ),
    )


def raw(ctx: Ctx, files: list[str]) -> str:
    links = "".join(f'<li><a href="{esc(f)}">{esc(f)}</a></li>' for f in files)
    text = ctx.config["text"]
    cfg = f"<h3>Config text</h3><pre>{esc(text)}</pre>" if text else note("The run recorded no config text.")
    return section("raw", "Raw results", f"<ul>{links}</ul>{cfg}")
