"""The scale experiment in the report: speed, memory and build time against the model's size, and
the largest model each structure holds at a memory budget (harness.experiments.scale).

A structure is a traced variant of ours (its device bytes: every buffer its tracer holds), a
layout's build (`<layout>-build`: its grid's bytes) or an Embree build (`embree-<quality>[-compact]`:
Embree's own count, its speed that of its fastest packet width). The budget table fits bytes =
a + b * triangles through the two largest sizes a structure ran at and solves for the budget: on
the device (2 GiB, the paper's GTX 660 Ti, and 8 GiB) from its device bytes; on this machine
from the process's peak resident bytes over every step the structure needs (the scene, a
variant's build and its trace), the PoCL device's buffers being host memory.
"""

from __future__ import annotations

from harness.experiments.scale import build_name
from harness.report import figures
from harness.report.data import RunData
from harness.report.html import count, esc, figure, num, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant

EXPERIMENT = "scale"
DEVICE_BUDGETS = (("2 GiB (the paper's GTX 660 Ti)", 2 * 2**30), ("8 GiB", 8 * 2**30))


def sizes(d: RunData) -> list[tuple[str, float]]:
    """(point, triangles) of every size the run measured, smallest first."""
    out = [(p, n) for p in d.scenes(EXPERIMENT) if (n := d.med(EXPERIMENT, p, "scene", "triangles"))]
    return sorted(out, key=lambda x: x[1])


def structures(d: RunData) -> list[str]:
    """Traced variants, then layout builds, then Embree builds, each in the run's order."""
    found = [
        v
        for v in d.variants(EXPERIMENT)
        if v not in ("scene", "machine") and not is_peer_variant(v)  # an Embree mode's rows are its build's
    ]
    builds = [v for v in found if v.endswith("-build")]
    embree = [v for v in found if v.startswith("embree-")]
    return [v for v in found if v not in builds and v not in embree] + builds + embree


def label(structure: str) -> str:
    """A structure's name as the figure and tables show it."""
    if structure.endswith("-build"):
        return f"{structure.removesuffix('-build')} build"
    if structure.startswith("embree-"):
        parts = structure.removeprefix("embree-").split("-")
        kind = "compact" if "compact" in parts else "default"
        how = ", ".join(p for p in parts if p != "compact")
        return f"Embree {kind} BVH ({how})"
    return f"{structure} (the paper's walk)" if structure == "compressed" else structure


def layout_of_variant(variant: str) -> str:
    return variant.split("+", 1)[0]


def _series(d: RunData, structure: str, value) -> tuple[list, list]:
    xs, ys = [], []
    for p, n in sizes(d):
        y = value(p, n)
        if y is not None and y > 0:
            xs.append(n)
            ys.append(y)
    return xs, ys


def mrays(d: RunData, p: str, s: str) -> float | None:
    rays, t = d.med(EXPERIMENT, p, s, "rays"), d.med(EXPERIMENT, p, s, "trace_s")
    return rays / t / 1e6 if rays and t else None


def device_bytes(d: RunData, p: str, s: str) -> float | None:
    return d.med(EXPERIMENT, p, s, "bytes_device_total") or d.med(EXPERIMENT, p, s, "bytes_grid")


def host_need(d: RunData, p: str, s: str) -> float | None:
    """Peak resident bytes of the steps a structure needs at one size (the scene's included)."""
    steps = [s, "scene"]
    if not s.endswith("-build") and not s.startswith("embree-"):
        steps.append(build_name(layout_of_variant(s)))
    peaks = [d.med(EXPERIMENT, p, x, "host_peak_bytes") for x in steps]
    known = [x for x in peaks if x]
    return max(known) if len(known) == len(peaks) else None


def host_per_triangle(d: RunData, p: str, s: str, n: float) -> float | None:
    peak, start = d.med(EXPERIMENT, p, s, "host_peak_bytes"), d.med(EXPERIMENT, p, s, "host_start_bytes")
    return (peak - start) / n if peak and start else None


def ran_out(d: RunData, s: str) -> str | None:
    """The first size at which a structure's step would not fit, if any."""
    return next((p for p, _ in sizes(d) if d.med(EXPERIMENT, p, s, "does_not_fit")), None)


def largest_within(points: list[tuple[float, float]], budget: float) -> float | None:
    """Triangles at which bytes = a + b * triangles reaches `budget`, fitted through the two largest
    (triangles, bytes) points (through the origin with one point)."""
    pts = sorted(p for p in points if p[1])
    if not pts:
        return None
    (n1, b1), (n2, b2) = (pts[-2], pts[-1]) if len(pts) > 1 else ((0.0, 0.0), pts[-1])
    slope = (b2 - b1) / (n2 - n1) if n2 > n1 else b2 / n2
    if slope <= 0:
        return None
    return max(0.0, (budget - (b2 - slope * n2)) / slope)


def _cell(n: float | None, largest: float) -> str:
    if n is None:
        return "–"
    return count(round(n)) + (" (projected)" if n > largest * 1.001 else "")


def scale(ctx: Ctx) -> str | None:
    d = ctx.data
    pts = sizes(d)
    if not pts:
        return None
    names = structures(d)
    ours = [s for s in names if not s.endswith("-build")]
    panels = {
        "primary rays (M/s)": {s: _series(d, s, lambda p, n, s=s: mrays(d, p, s)) for s in ours},
        "device memory (MiB)": {
            s: _series(d, s, lambda p, n, s=s: (device_bytes(d, p, s) or 0) / 2**20) for s in names
        },
        "build time (s)": {s: _series(d, s, lambda p, n, s=s: d.med(EXPERIMENT, p, s, "build_s")) for s in names},
        "host peak over the size's start (B per triangle)": {
            s: _series(d, s, lambda p, n, s=s: host_per_triangle(d, p, s, n)) for s in names
        },
    }
    panels = {k: {label(s): xy for s, xy in v.items() if xy[0]} for k, v in panels.items()}
    ended = {label(s) for s in names if ran_out(d, s)}
    scene = pts[0][0].rsplit("@", 1)[0]
    png = figures.scale(ctx.out / "scale.png", panels, ended, f"{scene} at every size ({ctx.device})")
    head = ["triangles", *(esc(label(s)) for s in names)]

    def wide(value) -> list[list[str]]:
        return [[count(round(n)), *(value(p, n, s) for s in names)] for p, n in pts]

    def fits_or(p, s, text):
        return "does not fit" if d.med(EXPERIMENT, p, s, "does_not_fit") else text

    speed = wide(lambda p, n, s: fits_or(p, s, num(mrays(d, p, s), 3)))
    memory = wide(
        lambda p, n, s: fits_or(
            p, s, f"{num((device_bytes(d, p, s) or 0) / n, 3)} / {num(host_per_triangle(d, p, s, n), 3)}"
        )
    )
    build = wide(lambda p, n, s: fits_or(p, s, num(d.med(EXPERIMENT, p, s, "build_s"), 3)))
    machine = d.med(EXPERIMENT, pts[-1][0], "machine", "memory_bytes")
    budget_rows = []
    for s in names:
        dev = [(n, b) for p, n in pts if (b := device_bytes(d, p, s))]
        host = [(n, b) for p, n in pts if (b := host_need(d, p, s))]
        largest = max((n for n, _ in dev), default=0.0)
        row = [esc(label(s)), num(dev[-1][1] / dev[-1][0], 3) if dev else "–"]
        row += [_cell(largest_within(dev, b), largest) for _, b in DEVICE_BUDGETS]
        row.append(_cell(largest_within(host, machine), largest) if machine else "–")
        row.append(esc(ran_out(d, s) or ""))
        budget_rows.append(row)
    mgib = f"{machine / 2**30:.1f} GiB" if machine else "this machine's memory"
    return section(
        "scale",
        "Scale: from 1 M triangles to what fits",
        "<p>One stand-in at every size, each structure built, traced and released before the next, "
        f"{esc(ctx.device)} and Embree from C++ on all cores. Primary rays per second: the median "
        "trace (device time for ours, C++ wall time for Embree in its fastest coherent packet width). "
        "Device memory: every buffer our tracer holds (for a build: its grid), Embree's own count. Host "
        "peak: the process's resident bytes at the step's peak over its resident bytes before the size's "
        "scene was made or loaded (on PoCL the device's buffers are host memory too).</p>"
        + figure(png, "scale", "Speed, device memory, build time and host peak against triangles, log-log.")
        + table(head, speed, "Primary rays (M/s)")
        + table(head, memory, "Device bytes per triangle / host peak bytes per triangle")
        + table(head, build, "Build time (s; ours device time of every stage, Embree's C++ wall time)")
        + "<h3>At a memory budget</h3>"
        + table(
            [
                "structure",
                "device B/tri (largest size)",
                *(f"largest model in {esc(b)} of device memory" for b, _ in DEVICE_BUDGETS),
                f"largest model in {esc(mgib)} (this machine, whole step)",
                "first size that did not fit",
            ],
            budget_rows,
            "From bytes = a + b × triangles through the two largest sizes each structure ran at; "
            "“projected” beyond the largest size measured.",
        ),
    )
