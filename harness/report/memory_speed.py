"""Memory against speed per scene: every traced variant of ours and every Embree mode as a point.

A point is a render variant's device memory per triangle (ours: `bytes_device_total`, every buffer
its tracer holds, harness.experiments.frames; Embree: its own count, `bytes_total`) against its
primary-ray rate (rays / median trace time). The Pareto front is the points no other point beats
on both axes (no more memory and no less speed, one of them strictly); the paper's walk is the
render variant of the compressed grid with the paper's DDA walk (`data.paper_walk`).
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.report import figures, paper
from harness.report.data import RunData, device_per_triangle, fastest_peer, paper_walk, smallest_peer
from harness.report.html import esc, figure, num, section, table
from harness.report.sections import Ctx
from harness.trace.peer import is_peer_variant

NEAR = 1.05  # `least_memory` takes the fastest of ours within this factor of the least memory


@dataclass(frozen=True)
class Point:
    variant: str
    bytes_per_triangle: float
    mrays_per_s: float

    @property
    def embree(self) -> bool:
        return is_peer_variant(self.variant)


def points(d: RunData, scene: str) -> list[Point]:
    rays = d.med("render", scene, paper_walk(d, scene), "rays") or next(
        (r for v in d.variants("render", scene, "rays") if (r := d.med("render", scene, v, "rays"))), None
    )
    out = []
    for v in d.variants("render", scene, "trace_s"):
        b, t = device_per_triangle(d, scene, v), d.med("render", scene, v, "trace_s")
        if b and t and rays:
            out.append(Point(v, b, rays / t / 1e6))
    return out


def pareto(pts: list[Point]) -> list[Point]:
    """The points no other point dominates, by memory ascending."""

    def beaten(p: Point) -> bool:
        return any(
            q.bytes_per_triangle <= p.bytes_per_triangle
            and q.mrays_per_s >= p.mrays_per_s
            and (q.bytes_per_triangle < p.bytes_per_triangle or q.mrays_per_s > p.mrays_per_s)
            for q in pts
        )

    return sorted((p for p in pts if not beaten(p)), key=lambda p: p.bytes_per_triangle)


def least_memory(pts: list[Point], smallest_embree: str | None) -> str:
    """The scene's answer in words: which of ours holds it in the least memory (the fastest within
    NEAR of the least), what that costs in speed against our fastest, and how it stands against
    Embree's smallest mode (`smallest_embree`, data.smallest_peer; from the points' median rates,
    not paired frames)."""
    ours = [p for p in pts if not p.embree]
    least = min(p.bytes_per_triangle for p in ours)
    # the fastest within NEAR of the least memory: a few words of block bits more than the smallest
    # variant buy a walk several times faster, and the reader asks for that point
    small = max((p for p in ours if p.bytes_per_triangle <= NEAR * least), key=lambda p: p.mrays_per_s)
    fast = max(ours, key=lambda p: p.mrays_per_s)
    out = (
        f"Least memory of ours (the fastest within {num(100 * (NEAR - 1), 2)} % of the least, "
        f"{num(least, 3, 'B')}): {esc(small.variant)}, {num(small.bytes_per_triangle, 3, 'B')} per triangle "
        f"at {num(small.mrays_per_s, 3, 'M/s')}, {num(small.mrays_per_s / fast.mrays_per_s, 2)}x the speed of "
        f"our fastest ({esc(fast.variant)}, {num(fast.bytes_per_triangle, 3, 'B')})."
    )
    e = next((p for p in pts if p.variant == smallest_embree), None)
    if e is not None:
        out += (
            f" Embree's smallest, {esc(e.variant.removeprefix('embree-'))}: {num(e.bytes_per_triangle, 3, 'B')} at "
            f"{num(e.mrays_per_s, 3, 'M/s')}; ours holds {num(small.bytes_per_triangle / e.bytes_per_triangle, 2)}x "
            f"its memory at {num(small.mrays_per_s / e.mrays_per_s, 2)}x its speed."
        )
    return out


def memory_speed(ctx: Ctx) -> str | None:
    d = ctx.data
    body = []
    for s in d.scenes("render"):
        pts = points(d, s)
        if not any(not p.embree for p in pts):
            continue  # runs before the footprint rows: nothing of ours to place
        front = pareto(pts)
        slug = "".join(c if c.isalnum() else "_" for c in s)
        png = figures.memory_speed(
            ctx.out / f"memory_speed_{slug}.png", paper.label(s), pts, front, paper_walk(d, s), ctx.device
        )
        best, small = fastest_peer(d, s), smallest_peer(d, s)
        on_front = {p.variant for p in front}
        rows = [
            [
                esc(p.variant.removeprefix("embree-") + (" (Embree)" if p.embree else "")),
                num(p.bytes_per_triangle, 3, "B"),
                num(p.mrays_per_s, 3, "M/s"),
                esc(
                    ", ".join(
                        w
                        for w, yes in (
                            ("Pareto front", p.variant in on_front),
                            ("the paper's walk", p.variant == paper_walk(d, s)),
                            ("fastest Embree", p.variant == best),
                            ("smallest Embree", p.variant == small),
                        )
                        if yes
                    )
                ),
            ]
            for p in sorted(pts, key=lambda p: p.bytes_per_triangle)
        ]
        body += [
            f"<h3>{esc(paper.label(s))}</h3>",
            f"<p>{least_memory(pts, small)}</p>",
            figure(
                png, f"device memory against speed, {s}", "Device bytes per triangle against primary rays per second."
            ),
            table(["variant", "device memory per triangle", "primary rays", ""], rows),
        ]
    if not body:
        return None
    return section(
        "memory_speed",
        "Memory against speed",
        "<p>Every traced variant of ours (device bytes per triangle: every buffer its tracer holds to trace, "
        "the triangles included, counted from the allocated buffers whether or not the run shares them between "
        "variants) and every Embree mode (its own count of geometry plus BVH), against primary rays per second "
        f"(rays / median trace time) on {esc(ctx.device)} and Embree from C++ on all cores. The line is the "
        "Pareto front: the points that no other point beats on both memory and speed.</p>" + "\n".join(body),
    )
