"""The report's accuracy section: each variant's error against the float64 reference and its cost.

Per scene, a table of every variant of the "accuracy" experiment (intersection-walk-overlap, and
Embree robust/fast): median trace time per frame, its ratio to the paper's variant
(mt-dda-exact), references, bytes, the share of rays whose hit/miss or triangle differs from the
reference, and the largest and mean relative t error; a table of what the watertight and float64
tests cost against Moller-Trumbore on each walk; the crack test's miss shares on closed meshes
(near and far origins); a sentence that names the variant to pick for speed, for no cracks and
for float64 hits; and a plot of error against time per scene (colour: test, marker: walk, hollow:
bbox overlap) with only the Pareto front (no other variant both faster and at most as wrong)
labelled. A sentence states what each safeguard costs, from medians.
"""

from __future__ import annotations

import numpy as np

from harness.report import paper
from harness.report.html import MISSING, count, esc, figure, mbytes, ms, note, num, pct, section, small, table
from harness.report.sections import Ctx

EXP = "accuracy"
PAPER_VARIANT = "mt-dda-exact"
SAFEGUARDS = (
    ("watertight test", "watertight-dda-exact"),
    ("robust DDA", "mt-robust-exact"),
    ("float64 MT", "mt64-dda-exact"),
    ("exact overlap (vs bbox)", None),
)


def pareto(points: list[tuple]) -> list[bool]:
    """True for points no other point dominates (at most as slow and as wrong on every axis,
    strictly better on one); a point is (time, error measures...)."""

    def dominates(a, b):
        return all(x <= y for x, y in zip(a, b, strict=False)) and any(x < y for x, y in zip(a, b, strict=False))

    return [not any(dominates(q, p) for j, q in enumerate(points) if j != i) for i, p in enumerate(points)]


FLOOR = 1e-10  # where exact agreement (the reference itself) is drawn on the log axis


TEST_COLOURS = {"mt": "#4c72b0", "watertight": "#55a868", "mt64": "#c44e52", "embree": "#8172b2"}
WALK_MARKERS = {
    "dda": "o",
    "robust": "s",
    "packet": "D",
    "slices": "^",
    "slices+boxes": "v",
    "slices16": "<",
    "slices16+boxes": ">",
    "slices+bins": "p",
    "slices16+bins": "h",
    "robust(embree)": "P",
    "fast(embree)": "X",
}


def split_variant(v: str) -> tuple[str, str, str]:
    """(test, walk, overlap) of an accuracy variant name; Embree's are ("embree", "robust(embree)", "")."""
    parts = v.split("-")
    if parts[0] == "embree":
        return "embree", f"{parts[1] if len(parts) > 1 else ''}(embree)", ""
    return parts[0], parts[1] if len(parts) > 1 else "", parts[2] if len(parts) > 2 else ""


def _plot(path, scenes: dict[str, list[tuple[str, float, float, float]]]) -> str:
    """Per scene: mean relative t error against time; colour: test, marker: walk, hollow: bbox
    overlap; only the Pareto front outlined, joined and labelled."""
    from matplotlib.lines import Line2D

    from harness.report.figures import DPI, plt

    cols = min(2, len(scenes))
    rows = (len(scenes) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 4.6 * rows), squeeze=False)
    for ax in axes.ravel()[len(scenes) :]:
        ax.axis("off")
    tests, walks = set(), set()
    for ax, (scene, pts) in zip(axes.ravel(), scenes.items(), strict=False):
        front = pareto([(p[1], p[2], p[3]) for p in pts])
        for (name, secs, _differ, err), on in zip(pts, front, strict=False):
            test, walk, overlap = split_variant(name)
            tests.add(test)
            walks.add(walk)
            c = TEST_COLOURS.get(test, "#777777")
            ax.scatter(
                [secs * 1e3],
                [max(err, FLOOR)],
                marker=WALK_MARKERS.get(walk, "*"),
                s=48 if on else 30,
                facecolors="none" if overlap == "bbox" else c,
                edgecolors="k" if on else c,
                linewidths=1.2 if on else 0.8,
                zorder=3 if on else 2,
            )
        fr = sorted((p[1] * 1e3, max(p[3], FLOOR), p[0]) for p, on in zip(pts, front, strict=False) if on)
        ax.plot([f[0] for f in fr], [f[1] for f in fr], color="k", lw=0.6, ls=":", zorder=1)
        for k, (x, y, name) in enumerate(fr):
            ax.annotate(name, (x, y), fontsize=6.5, xytext=(5, 5 if k % 2 else -10), textcoords="offset points")
        ax.set_yscale("log")
        ax.set_xlabel("trace time per frame (ms)")
        ax.set_ylabel(f"mean relative t error ({FLOOR:g} = exact)")
        ax.set_title(paper.label(scene), fontsize=9)
    handles = [
        Line2D([], [], ls="", marker="o", color=TEST_COLOURS[t], label=f"test: {t}") for t in TEST_COLOURS if t in tests
    ]
    handles += [
        Line2D([], [], ls="", marker=WALK_MARKERS[w], color="#444444", mfc="none", label=f"walk: {w}")
        for w in WALK_MARKERS
        if w in walks
    ]
    handles += [
        Line2D([], [], ls="", marker="o", mfc="none", color="#444444", label="hollow: bbox overlap"),
        Line2D([], [], ls=":", marker="o", color="k", mfc="w", label="Pareto front (labelled)"),
    ]
    fig.tight_layout()
    fig.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=min(3 * cols, len(handles)),
        fontsize=7,
        frameon=False,
    )
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # bbox "tight" keeps the legend below the panels
    plt.close(fig)
    return path.name


def walk_costs(d, scenes: list[str]) -> list[list[str]]:
    """Rows of the cost-of-accuracy table: per walk (exact overlap), Moller-Trumbore's median time per
    frame and the watertight and float64 tests' time as a multiple of it, median over scenes."""
    walks = []
    for s in scenes:
        for v in d.variants(EXP, s, "frame_s"):
            test, walk, overlap = split_variant(v)
            if test != "embree" and overlap == "exact" and walk not in walks:
                walks.append(walk)
    rows = []
    for w in walks:
        base = [d.med(EXP, s, f"mt-{w}-exact", "frame_s") for s in scenes]
        cells = [ms(float(np.median([b for b in base if b]))) if any(base) else MISSING]
        for test in ("watertight", "mt64"):
            r = [
                d.med(EXP, s, f"{test}-{w}-exact", "frame_s") / b
                for s, b in zip(scenes, base, strict=False)
                if b and d.med(EXP, s, f"{test}-{w}-exact", "frame_s")
            ]
            cells.append(f"{num(float(np.median(r)), 3)}× ({num(min(r), 3)}–{num(max(r), 3)})" if r else MISSING)
        p = [
            d.med(EXP, s, PAPER_VARIANT, "frame_s") / b
            for s, b in zip(scenes, base, strict=False)
            if b and d.med(EXP, s, PAPER_VARIANT, "frame_s")
        ]
        cells.append(f"{num(float(np.median(p)), 3)}×" if p else MISSING)
        rows.append([f"<code>{esc(w)}</code>", *cells])
    return rows


def picks(d, scenes: list[str], crack: list[str]) -> str:
    """Which variant to pick for speed, for no cracks, and for float64 hits: the fastest (median over
    scenes of its time over the paper variant's) of the grid variants that qualify."""
    rel: dict[str, list[float]] = {}
    exact: dict[str, bool] = {}
    for s in scenes:
        base = d.med(EXP, s, PAPER_VARIANT, "frame_s")
        for v in d.variants(EXP, s, "frame_s"):
            f = d.med(EXP, s, v, "frame_s")
            if base and f and not v.startswith("embree"):
                rel.setdefault(v, []).append(f / base)
                ok = (d.med(EXP, s, v, "differ_share") or 0) == 0 and (d.med(EXP, s, v, "t_rel_max") or 0) <= 1e-6
                exact[v] = exact.get(v, True) and ok
    if not rel:
        return ""
    speed = {v: float(np.median(r)) for v, r in rel.items()}

    def no_cracks(v):
        m = [d.med(EXP, c, v, k) for c in crack for k in ("crack_miss_all", "crack_far_miss_all")]
        m = [x for x in m if x is not None]
        return bool(m) and max(m) == 0

    out = []
    for purpose, ok in (
        ("speed", lambda v: True),
        ("no cracks (no crack ray missed, near or far)", no_cracks),
        ("float64 hits (no ray differs from the reference, t within 1e-6)", lambda v: exact[v]),
    ):
        good = [v for v in speed if ok(v)]
        if good:
            v = min(good, key=speed.__getitem__)
            out.append(f"for {purpose}: <code>{esc(v)}</code> ({num(speed[v], 3)}× the paper variant's time)")
    return "Pick, " + "; ".join(out) + "." if out else ""


def accuracy(ctx: Ctx) -> str | None:
    d = ctx.data
    scenes = [s for s in d.scenes(EXP) if d.variants(EXP, s, "frame_s")]
    crack = [s for s in d.scenes(EXP) if d.variants(EXP, s, "crack_rays")]
    if not scenes and not crack:
        return None
    body, rows, plot = [], [], {}
    costs: dict[str, list[float]] = {}
    for s in scenes:
        base = d.med(EXP, s, PAPER_VARIANT, "frame_s")
        pts = []
        for j, v in enumerate(d.variants(EXP, s, "frame_s")):
            f = d.med(EXP, s, v, "frame_s")  # None when its rows hold no number (NaN)
            err = d.med(EXP, s, v, "differ_share")
            pts.append((v, f if f is not None else np.nan, err or 0.0, d.med(EXP, s, v, "t_rel_mean") or 0.0))
            rows.append(
                [
                    esc(paper.label(s)) if j == 0 else "",
                    f"<code>{esc(v)}</code>",
                    ms(f) if f is not None else MISSING,
                    num(f / base, 3) if base and f is not None else MISSING,
                    count(d.med(EXP, s, v, "references")),
                    mbytes(d.med(EXP, s, v, "bytes_total")),
                    pct(err, 4) if err is not None else MISSING,
                    count(d.med(EXP, s, v, "hit_miss_differ")),
                    count(d.med(EXP, s, v, "prim_differ")),
                    small(d.med(EXP, s, v, "t_rel_max")),
                    small(d.med(EXP, s, v, "t_rel_mean")),
                ]
            )
        front = pareto([(p[1], p[2], p[3]) for p in pts])
        marked = zip(rows[-len(pts) :], front, strict=True)
        rows[-len(pts) :] = [[*r[:1], r[1] + (" ★" if f else ""), *r[2:]] for r, f in marked]
        plot[s] = pts
        for label, guarded in SAFEGUARDS:
            num_v, den_v = (guarded, PAPER_VARIANT) if guarded else (PAPER_VARIANT, "mt-dda-bbox")
            a, b = d.med(EXP, s, num_v, "frame_s"), d.med(EXP, s, den_v, "frame_s")
            if a and b:
                costs.setdefault(label, []).append(a / b)
        a, b = d.med(EXP, s, "embree-robust", "frame_s"), d.med(EXP, s, "embree-fast", "frame_s")
        if a and b:
            costs.setdefault("Embree robust mode (vs off)", []).append(a / b)
    if scenes:
        png = _plot(ctx.out / "accuracy.png", plot)
        pick = picks(d, scenes, crack)
        words = "; ".join(
            f"{k}: {num(float(np.median(v)), 3)}× the time (median over {len(v)} scenes, "
            f"{num(min(v), 3)}–{num(max(v), 3)})"
            for k, v in costs.items()
        )
        body += [
            note(
                f"What each safeguard costs against the paper's variant (Möller–Trumbore in float32, incremental "
                f"DDA, exact overlap), trace time per frame on {esc(ctx.device)}: {esc(words)}. Errors are "
                "against Möller–Trumbore in float64 with the robust DDA on the exact-overlap grid, traced on "
                "the same rays in the same run. ★ marks the Pareto front over (time, rays differing, mean relative t "
                "error): no other variant is at least as fast and as accurate on both measures."
            ),
            note(pick) if pick else "",
            figure(
                png,
                "error against time per variant",
                "Mean relative t error against the float64 reference "
                "against trace time per frame; colour: intersection test, marker: walk, hollow: bbox overlap; "
                "the Pareto front is outlined, joined and labelled.",
            ),
            table(
                ["walk", "mt / frame", "watertight", "float64 MT", "paper's (mt-dda) / mt on this walk"],
                walk_costs(d, scenes),
                "What accuracy costs on each walk (exact overlap): Möller–Trumbore's "
                "median trace time per frame, and the watertight and float64 tests' time as a multiple of it "
                "on the same walk, median (min–max) over scenes; timed alternately in one process.",
                "text1",
            ),
            table(
                [
                    "scene",
                    "variant",
                    "trace / frame",
                    "× paper's",
                    "references",
                    "grid",
                    "rays differing",
                    "hit/miss",
                    "triangle",
                    "max rel. t err",
                    "mean rel. t err",
                ],
                rows,
                "Median device trace time per frame (primary rays) over the timed repeats, taken in rounds "
                "that trace every variant in turn; walks: dda and robust one ray per work-item, packet the "
                "8-ray DDA packet kernel (the dda hits bit for bit), slices the 8- or 16-ray slice walk with "
                "its bounds or boxed cull; Embree: C++ wall time of its "
                "16-ray coherent packets on all cores. Errors from the warm-up frame's hits.",
                "text2",
            ),
        ]
    if crack:
        crows = []
        for s in crack:
            for j, v in enumerate(d.variants(EXP, s, "crack_rays")):
                crows.append(
                    [
                        esc(s) if j == 0 else "",
                        f"<code>{esc(v)}</code>",
                        count(d.med(EXP, s, v, "crack_rays")),
                        *(pct(d.med(EXP, s, v, f"crack_miss_{k}"), 4) for k in ("all", "vertex", "edge", "near")),
                        pct(d.med(EXP, s, v, "crack_far_miss_all"), 4),
                    ]
                )
        body.append(
            table(
                [
                    "closed mesh",
                    "variant",
                    "rays",
                    "missed",
                    "at vertices",
                    "at edges",
                    "a few ulps away",
                    "missed from 1e4 sizes away",
                ],
                crows,
                "Crack test: rays from outside (2 box diagonals away; last column: the same targets "
                "from 10⁴ diagonals away) aimed exactly at shared vertices and edges (and 1–4 ulps away) "
                "within 60° of the inward normal; on a closed mesh every one must hit.",
            )
        )
    return section("accuracy", "Accuracy: error against float64 and the cost of safeguards", "\n".join(body))
