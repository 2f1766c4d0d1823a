"""The report's performance-history section: the trend of the main metrics across the runs that
`python -m harness history append` recorded (harness.perf.history) on this run's testbed.

Only entries with the same testbed key and the same config file name are drawn, so that times
from another machine and scenes at another scale never share a line; the run being reported is
the last point even when it was not appended. The section is always present: without history it
says how to start one.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from harness.perf import history as perf_history
from harness.report import paper
from harness.report.figures import _log as readable_log
from harness.report.html import MISSING, esc, figure, mbytes, ms, note, num, section, table
from harness.testbed import testbed_key

# (experiment, variant, metric, title, formatter): what a change to a kernel moves first.
MAIN = (
    ("build", "compressed", "bytes_total", "compressed grid memory", mbytes),
    ("build", "compressed", "build_total_s", "compressed build time (median)", ms),
    ("render", "compressed", "frame_s", "frame time, compressed (median)", ms),
    ("render", "compressed", "cells_per_ray", "cells visited per ray", lambda x: num(x, 4)),
)
UNIT_SCALE = {"B": (2**-20, "MB"), "s": (1e3, "ms")}
SHOWN = 30  # newest entries drawn


def _entries(ctx, run_dir: Path) -> list[dict]:
    key, name = testbed_key(ctx.testbed), Path(ctx.config["path"] or "").name
    entries = [
        e
        for e in perf_history.for_testbed(perf_history.load(perf_history.history_path(run_dir)), key)
        if Path(e.get("config_path") or "").name == name
    ]
    this = perf_history.entry(run_dir)
    if not any(e.get("run_id") == this["run_id"] for e in entries):
        entries.append(this)
    return entries[-SHOWN:]


def _metric(e: dict, exp: str, scene: str, variant: str, metric: str) -> dict | None:
    """An entry's record of a metric; a render row of the paper's walk also under its `+indexed`
    name (a run with `render.paper_walk_triangles = ["indexed"]`, report.data.paper_walk)."""
    names = (variant, f"{variant}+indexed") if exp == "render" else (variant,)
    return next((e["metrics"][k] for v in names if (k := f"{exp}/{scene}/{v}/{metric}") in e["metrics"]), None)


def _label(e: dict) -> str:
    commit = (e.get("git_commit") or "?")[:7]
    return commit + ("+" if str(e.get("git_dirty")) == "True" else "")


def _plot(path: Path, entries: list[dict], scenes: list[str]) -> str:
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True)
    x = list(range(len(entries)))
    for ax, (exp, var, metric, title, _) in zip(axes.flat, MAIN, strict=False):
        unit = ""
        for s in scenes:
            points = [(i, m) for i, e in enumerate(entries) if (m := _metric(e, exp, s, var, metric)) is not None]
            if points:
                unit = points[0][1]["unit"]
                scale = UNIT_SCALE.get(unit, (1.0, unit))[0]
                ax.plot(
                    [i for i, _ in points],
                    [p["median"] * scale for _, p in points],
                    marker="o",
                    ms=3,
                    label=paper.label(s),
                )
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(UNIT_SCALE.get(unit, (1.0, unit))[1])
        values = [y for line in ax.lines for y in line.get_ydata()]
        if values and min(values) > 0:
            readable_log(ax, "y", values)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xticks(x, [_label(e) for e in entries], rotation=60, fontsize=7)
    axes[0, 0].legend(fontsize=7.5, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def history(ctx, run_dir: Path) -> str:
    entries = _entries(ctx, Path(run_dir))
    where = esc(perf_history.history_path(run_dir))
    scenes = list(dict.fromkeys(k.split("/")[1] for k in entries[-1]["metrics"] if k.startswith("build/")))
    if len(entries) < 2:
        return section(
            "history",
            "Performance history",
            note(
                f"No earlier run on this testbed with this config in {where}; <code>python -m harness history append "
                f"RUN_DIR</code> (or <code>make perf-check</code>) records one, and the trend appears here."
            ),
        )
    png = _plot(ctx.out / "history.png", entries, scenes)
    prev, last = entries[-2], entries[-1]
    rows = []
    for exp, var, metric, title, fmt in MAIN:
        for s in scenes:
            a, b = ((_metric(e, exp, s, var, metric) or {}).get("median") for e in (prev, last))
            if a is None and b is None:
                continue
            change = esc(f"{b / a - 1:+.1%}") if a and b is not None else MISSING
            rows.append(
                [
                    esc(title),
                    esc(paper.label(s)),
                    fmt(a) if a is not None else MISSING,
                    fmt(b) if b is not None else MISSING,
                    change,
                ]
            )
    body = [
        figure(
            png,
            "trend of memory, build time, frame time and cells per ray across runs",
            f"The last {len(entries)} runs of this config on this testbed ({esc(ctx.device)}), oldest left, "
            f"labelled by commit (+: dirty working tree); medians over each run's repeats, from {where}. "
            "Times on a shared machine are noisy: a trend is a hint, an A/B run (make perf-ab) is the test.",
        ),
        table(["metric", "scene", f"previous ({_label(prev)})", f"this run ({_label(last)})", "change"], rows),
    ]
    return section("history", "Performance history", "\n".join(body))
