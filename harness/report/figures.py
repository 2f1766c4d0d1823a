"""The report's PNG figures, drawn with matplotlib's Agg backend (no display, no device).

Each function takes plain numbers (already selected from the run by the sections), writes one PNG
and closes its figure, so the report's memory does not grow with the number of figures.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import ticker

DPI = 110
STAGE_COLOURS = ("#4c72b0", "#55a868", "#c44e52", "#8172b2", "#ccb974", "#64b5cd", "#8c8c8c", "#e17c05")


def _short(v: float, _pos=None) -> str:
    for div, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "K")):
        if v >= div:
            return f"{v / div:g}{suffix}"
    return f"{v:g}"


def _log(ax, axis: str = "y", values=None) -> None:
    """Log scale with short plain labels (no 3x10^1, 20K not 20,000): 1-2-5 steps over short
    ranges so they still get labels, decades only over long ones so labels do not collide."""
    getattr(ax, f"set_{axis}scale")("log")
    a = getattr(ax, f"{axis}axis")
    v = np.asarray([x for x in (values if values is not None else []) if x and x > 0], dtype=float)
    decades = np.log10(v.max() / v.min()) if v.size > 1 else 1.0
    a.set_major_locator(ticker.LogLocator(subs=(1.0,) if decades > 3 else (1.0, 2.0, 5.0)))
    a.set_major_formatter(ticker.FuncFormatter(_short))
    a.set_minor_locator(ticker.NullLocator())


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path.name


def figure3(path: Path, scenes: list[str], stages: list[str], shares: np.ndarray) -> str:
    """Stacked horizontal bars: each scene's share of compressed build time per stage (rows of
    `shares` sum to 1), top to bottom in the given scene order, like the paper's Figure 3."""
    fig, ax = plt.subplots(figsize=(9, 0.55 * len(scenes) + 1.6))
    y = np.arange(len(scenes))[::-1]
    left = np.zeros(len(scenes))
    for j, stage in enumerate(stages):
        ax.barh(
            y,
            shares[:, j],
            left=left,
            color=STAGE_COLOURS[j % len(STAGE_COLOURS)],
            label=stage.replace("_", " "),
            edgecolor="white",
            linewidth=0.5,
        )
        for i, s in enumerate(shares[:, j]):
            if s >= 0.07:
                ax.text(left[i] + s / 2, y[i], f"{100 * s:.0f}%", ha="center", va="center", fontsize=8, color="white")
        left += shares[:, j]
    ax.set_yticks(y, scenes)
    ax.set_xlim(0, 1)
    ax.set_xticks(np.linspace(0, 1, 6), [f"{p}%" for p in range(0, 101, 20)])
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3, frameon=False, fontsize=8.5)
    ax.set_title("Share of compressed grid build time per stage", fontsize=10)
    return _save(fig, path)


def _grouped(ax, labels: list[str], series: dict[str, list], log: bool, ylabel: str):
    n = max(1, len(series))
    width = 0.8 / n
    x = np.arange(len(labels))
    for k, (name, vals) in enumerate(series.items()):
        v = np.array([np.nan if a is None else a for a in vals], dtype=float)
        ax.bar(x + (k - (n - 1) / 2) * width, v, width, label=name)
    ax.set_xticks(x, labels, rotation=15 if len(labels) > 4 else 0)
    if log:
        _log(ax, "y", [a for vals in series.values() for a in vals if a is not None])
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)


def figure4a(
    path: Path, labels: list[str], ours: dict[str, list], paper: tuple[list[str], dict[str, list]] | None
) -> str:
    """Scene + grid memory (MB) per scene, with and without compression; the paper's (labels, series) beside ours."""
    panels = 2 if paper else 1
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 4), squeeze=False)
    _grouped(axes[0, 0], labels, ours, True, "scene + grid memory (MB, log)")
    axes[0, 0].set_title("This run", fontsize=10)
    if paper:
        plabels, pseries = paper
        _grouped(axes[0, 1], plabels, pseries, True, "scene + grid memory (MB, log)")
        axes[0, 1].set_title("Paper, Table 2 (GTX 660 Ti)", fontsize=10)
    return _save(fig, path)


def figure4b(path: Path, labels: list[str], series: dict[str, list], paper: list | None, device: str) -> str:
    """Frame rates per scene per layout (and Embree), with the paper's compressed-grid fps as markers."""
    fig, ax = plt.subplots(figsize=(9, 4))
    _grouped(ax, labels, series, True, "frames per second (log)")
    if paper and any(p is not None for p in paper):
        x = np.arange(len(labels))
        ax.scatter(
            x,
            [np.nan if p is None else p for p in paper],
            marker="D",
            color="black",
            zorder=5,
            label="paper, compressed (GTX 660 Ti)",
        )
        ax.legend(fontsize=8)
    ax.set_title(f"Frame rates on {device}", fontsize=10)
    return _save(fig, path)


def figure5(path: Path, mx, tris, opencl_s, cpp_s, crossings, device: str) -> str:
    """FILLOFFSETS time against Mx and against triangles (log-log), OpenCL vs C++, crossovers marked."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, x, xlabel, key in (
        (axes[0], mx, "grid row size Mx (cells)", "mx"),
        (axes[1], tris, "triangles", "triangles"),
    ):
        order = np.argsort(x)
        xs = np.asarray(x, dtype=float)[order]
        ax.plot(xs, np.asarray(opencl_s)[order] * 1e3, "o-", label=f"OpenCL ({device})")
        ax.plot(xs, np.asarray(cpp_s)[order] * 1e3, "s-", label="C++ single thread")
        for c in crossings:
            at = getattr(c, key)
            ax.axvline(at, color="grey", linestyle="--", linewidth=1)
            ax.text(
                at,
                0.03,
                f" crossover\n {'Mx' if key == 'mx' else key} ≈ {_short(float(f'{at:.3g}'))}",
                transform=ax.get_xaxis_transform(),
                fontsize=8,
                color="dimgrey",
                va="bottom",
            )
        _log(ax, "x", xs)
        _log(ax, "y", list(np.asarray(opencl_s) * 1e3) + list(np.asarray(cpp_s) * 1e3))
        ax.set_xlabel(xlabel)
        ax.set_ylabel("FILLOFFSETS time (ms)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Time to fill the offset table: OpenCL vs C++ (the paper's Figure 5)", fontsize=10)
    return _save(fig, path)


def memory_speed(path: Path, scene: str, points, front, paper_walk: str, device: str) -> str:
    """Device bytes per triangle (x) against Mrays/s (y): ours as circles, Embree's modes as
    squares, the Pareto front as a step line, the paper's walk as a star."""
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    for embree, marker, colour, label in ((False, "o", "#4c72b0", "ours"), (True, "s", "#c44e52", "Embree")):
        sel = [p for p in points if p.embree == embree]
        if sel:
            ax.scatter(
                [p.bytes_per_triangle for p in sel],
                [p.mrays_per_s for p in sel],
                marker=marker,
                color=colour,
                label=label,
                zorder=3,
            )
    if front:
        ax.step(
            [p.bytes_per_triangle for p in front],
            [p.mrays_per_s for p in front],
            where="post",
            color="grey",
            linewidth=1,
            label="Pareto front",
            zorder=2,
        )
        for p in front:
            ax.annotate(p.variant.removeprefix("embree-"), (p.bytes_per_triangle, p.mrays_per_s), fontsize=7)
    walk = [p for p in points if p.variant == paper_walk]
    if walk:
        ax.scatter(
            [walk[0].bytes_per_triangle],
            [walk[0].mrays_per_s],
            marker="*",
            s=180,
            color="#ccb974",
            edgecolor="black",
            label="the paper's walk",
            zorder=4,
        )
    ax.set_xlabel("device memory per triangle (B)")
    ax.set_ylabel("primary rays (M/s)")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    ax.set_title(f"{scene}: memory against speed ({device})", fontsize=10)
    return _save(fig, path)


def scale(path: Path, panels: dict[str, dict[str, tuple[list, list]]], ended: set[str], title: str) -> str:
    """Log-log panels over triangles (x), one line per structure in each (Embree's, named
    "Embree ...", dashed): `panels`
    maps a panel's y label to {structure: (triangles, values)}; a structure in `ended` did not fit
    at a larger size, and its line ends in an X."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    names = list(dict.fromkeys(s for series in panels.values() for s in series))
    colours = {s: STAGE_COLOURS[i % len(STAGE_COLOURS)] for i, s in enumerate(names)}
    for ax, (ylabel, series) in zip(axes.flat, panels.items(), strict=False):
        xs, ys = [], []
        for s, (x, y) in series.items():
            style = "--" if s.startswith("Embree") else "-"
            ax.plot(x, y, style, marker="o", markersize=3, color=colours[s], label=s)
            if s in ended and x:
                ax.plot([x[-1]], [y[-1]], marker="X", markersize=9, color=colours[s])
            xs += list(x)
            ys += list(y)
        if xs:
            _log(ax, "x", xs)
            _log(ax, "y", ys)
        ax.set_xlabel("triangles")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    legend: dict[str, object] = {}
    for ax in axes.flat:
        handles, labels = ax.get_legend_handles_labels()
        legend.update(zip(labels, handles, strict=True))
    fig.legend(handles=list(legend.values()), labels=list(legend), loc="lower center", ncol=3, fontsize=8)
    fig.suptitle(title + (" (X: the last size that fitted)" if ended else ""), fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 0.96))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path.name
