"""The report's accuracy section: each variant's error against the float64 reference and its cost.

Per scene, a table of every variant of the "accuracy" experiment (intersection-traversal-overlap,
and Embree robust/fast): median trace time per frame, its ratio to the paper's variant
(mt-dda-exact), references, bytes, the share of rays whose hit/miss or triangle differs from the
reference, and the largest and mean relative t error; then the crack test's miss shares on closed
meshes, and a plot of error against time per scene with the Pareto front (no other variant both
faster and at most as wrong) marked. A sentence states what each safeguard costs, from medians.
"""

from __future__ import annotations

import numpy as np

from harness.report import paper
from harness.report.html import MISSING, count, esc, figure, mbytes, ms, note, num, pct, section, small, table
from harness.report.sections import Ctx

EXP = "accuracy"
PAPER_VARIANT = "mt-dda-exact"
SAFEGUARDS = (("watertight test", "watertight-dda-exact"), ("robust DDA", "mt-robust-exact"),
              ("float64 MT", "mt64-dda-exact"), ("exact overlap (vs bbox)", None))


def pareto(points: list[tuple]) -> list[bool]:
    """True for points no other point dominates (at most as slow and as wrong on every axis,
    strictly better on one); a point is (time, error measures...)."""
    def dominates(a, b):
        return all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))
    return [not any(dominates(q, p) for j, q in enumerate(points) if j != i) for i, p in enumerate(points)]


FLOOR = 1e-10  # where exact agreement (the reference itself) is drawn on the log axis


def _plot(path, scenes: dict[str, list[tuple[str, float, float, float]]]) -> str:
    """Per scene: mean relative t error against time; red: Pareto front, ringed: rays differ."""
    from harness.report.figures import _save, plt
    cols = min(3, len(scenes))
    rows = (len(scenes) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
    for ax in axes.ravel()[len(scenes):]:
        ax.axis("off")
    for ax, (scene, pts) in zip(axes.ravel(), scenes.items()):
        t = np.array([p[1] * 1e3 for p in pts])
        e = np.array([max(p[3], FLOOR) for p in pts])
        bad = np.array([p[2] > 0 for p in pts])
        front = np.array(pareto([(p[1], p[2], p[3]) for p in pts]))
        ax.scatter(t[~front], e[~front], c="#8c8c8c", s=16, label="variant")
        ax.scatter(t[front], e[front], c="#c44e52", s=26, label="Pareto front")
        if bad.any():
            ax.scatter(t[bad], e[bad], facecolors="none", edgecolors="k", s=60, label="some rays differ")
        for (name, *_), x, y in zip(pts, t, e):
            ax.annotate(name, (x, y), fontsize=5, xytext=(2, 2), textcoords="offset points")
        ax.set_yscale("log")
        ax.set_xlabel("trace time per frame (ms)")
        ax.set_ylabel(f"mean relative t error ({FLOOR:g} = exact)")
        ax.set_title(paper.label(scene), fontsize=9)
        ax.legend(fontsize=6)
    return _save(fig, path)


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
            rows.append([esc(paper.label(s)) if j == 0 else "", f"<code>{esc(v)}</code>", ms(f) if f is not None else MISSING,
                         num(f / base, 3) if base and f is not None else MISSING, count(d.med(EXP, s, v, "references")),
                         mbytes(d.med(EXP, s, v, "bytes_total")), pct(err, 4) if err is not None else MISSING,
                         count(d.med(EXP, s, v, "hit_miss_differ")), count(d.med(EXP, s, v, "prim_differ")),
                         small(d.med(EXP, s, v, "t_rel_max")), small(d.med(EXP, s, v, "t_rel_mean"))])
        front = pareto([(p[1], p[2], p[3]) for p in pts])
        rows[-len(pts):] = [r[:1] + [r[1] + (" ★" if f else "")] + r[2:] for r, f in zip(rows[-len(pts):], front)]
        plot[s] = pts
        for label, v in SAFEGUARDS:
            num_v, den_v = (v, PAPER_VARIANT) if v else (PAPER_VARIANT, "mt-dda-bbox")
            a, b = d.med(EXP, s, num_v, "frame_s"), d.med(EXP, s, den_v, "frame_s")
            if a and b:
                costs.setdefault(label, []).append(a / b)
        a, b = d.med(EXP, s, "embree-robust", "frame_s"), d.med(EXP, s, "embree-fast", "frame_s")
        if a and b:
            costs.setdefault("Embree robust mode (vs off)", []).append(a / b)
    if scenes:
        png = _plot(ctx.out / "accuracy.png", plot)
        words = "; ".join(f"{k}: {num(float(np.median(v)), 3)}× the time (median over {len(v)} scenes, "
                          f"{num(min(v), 3)}–{num(max(v), 3)})" for k, v in costs.items())
        body += [note(f"What each safeguard costs against the paper's variant (Möller–Trumbore in float32, incremental "
                      f"DDA, exact overlap), trace time per frame on {esc(ctx.device)}: {esc(words)}. Errors are "
                      "against Möller–Trumbore in float64 with the robust DDA on the exact-overlap grid, traced on "
                      "the same rays in the same run. ★ marks the Pareto front over (time, rays differing, mean relative t error): no other variant is at least as fast and as accurate on both measures."),
                 figure(png, "error against time per variant", "Mean relative t error against the float64 reference "
                        "against trace time per frame; red: Pareto front; ringed: some rays' hit or triangle differ."),
                 table(["scene", "variant", "trace / frame", "× paper's", "references", "grid", "rays differing",
                        "hit/miss", "triangle", "max rel. t err", "mean rel. t err"], rows,
                       "Median device trace time per frame (primary rays) over the timed repeats, every variant on "
                       "the one-ray kernel so that the ratio is the cost of the test and walk themselves (the 8-ray "
                       "packet kernel of the render experiment exists for mt + dda only); Embree: C++ wall time of its "
                       "16-ray coherent packets on all cores. Errors from the warm-up frame's hits.", "text2")]
    if crack:
        crows = []
        for s in crack:
            for j, v in enumerate(d.variants(EXP, s, "crack_rays")):
                crows.append([esc(s) if j == 0 else "", f"<code>{esc(v)}</code>", count(d.med(EXP, s, v, "crack_rays")),
                              *(pct(d.med(EXP, s, v, f"crack_miss_{k}"), 4) for k in ("all", "vertex", "edge", "near"))])
        body.append(table(["closed mesh", "variant", "rays", "missed", "at vertices", "at edges", "a few ulps away"],
                          crows, "Crack test: rays from outside aimed exactly at shared vertices and edges (and 1–4 "
                          "ulps away) within 60° of the inward normal; on a closed mesh every one must hit."))
    return section("accuracy", "Accuracy: error against float64 and the cost of safeguards", "\n".join(body))
