"""Timed repeated builds and the FILLOFFSETS stage alone: warm up, repeat, check that every
repeat built the same grid.

A measurement repeats `repeats` times, or fewer where a repeat budget is set (`run.repeat_budget_s`,
`more_repeats`): once its runs have taken that long it stops, after one run at least, since runs
of tens of seconds already average the machine's short-term noise and the further repeats of
Lucy's slowest stages were minutes of `make reproduce` that bought no precision.

PoCL compiles each (kernel, local size) pair at its first launch, so the first build of a layout
with given options on a device is a warm-up and is not reported; later scenes launch the same
kernels, already compiled, so they are timed from their first build (`Device.needs_warmup`;
the median of the repeats is what the tables show). Every repeat must reproduce the first
build's D, O, NH and per-cell list heads and per-list triangle-id sums (L's order inside a cell
may differ between runs: atomics), compared as digests (`grid_digest`); a difference is a bug
and raises rather than being timed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from harness.cl import Device, StageTimes
from harness.errors import GridbenchError
from harness.grids import compressed
from harness.grids.build import BuildResult, build_grid
from harness.grids.compressed import CompressedGrid, row_order_permutation
from harness.grids.layouts import layout_of
from harness.grids.stages import DeviceMesh, program
from harness.scenes.mesh import Mesh


def more_repeats(done: int, spent_s: float, repeats: int, budget_s: float = 0.0) -> bool:
    """Whether a timed measurement runs again after `done` runs that took `spent_s` seconds: up to
    `repeats`, at least once, and (with `budget_s` > 0) only while the runs so far took less."""
    return done < max(1, repeats) and (done == 0 or budget_s <= 0 or spent_s < budget_s)


def stats(values) -> dict[str, float]:
    """Median, min and max of repeated timings: what every report shows."""
    return {"median": float(np.median(values)), "min": float(np.min(values)), "max": float(np.max(values))}


@dataclass(frozen=True, eq=False)
class TimedBuild:
    result: BuildResult  # the last repeat
    stage_runs: list[dict[str, float]]  # per repeat: stage -> seconds

    @property
    def grid(self):
        return self.result.grid

    def stage_stats(self) -> dict[str, dict[str, float]]:
        """stage -> {median, min, max} seconds over the repeats, plus the 'total' row."""
        rows = {s: [run[s] for run in self.stage_runs] for s in self.stage_runs[0]}
        rows["total"] = [sum(run.values()) for run in self.stage_runs]
        return {s: stats(v) for s, v in rows.items()}


def grid_digest(grid) -> tuple:
    """What every repeat of a build must reproduce, in a few bytes: the layout, NL, a hash of the
    defining arrays (D, O, list heads, ...) and one of the triangle-id sum of every non-empty list
    (L's order inside a list may differ between runs). A digest, not the grid, is what a timed
    build keeps of its first run, so that a scan's grid is never held twice while it is rebuilt."""
    import hashlib

    layout = layout_of(grid)
    h = hashlib.blake2b(digest_size=16)
    for a in layout.defining_arrays(grid):
        a = np.asarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).data.cast("B"))  # the bytes in place, no copy
    begin, end = layout.list_ranges(grid)
    full = np.flatnonzero(end > begin)
    cumulative = np.zeros(grid.nl + 1, np.int64)
    np.cumsum(grid.L, dtype=np.int64, out=cumulative[1:])
    sums = cumulative[end[full]] - cumulative[begin[full]]
    del cumulative
    h.update(full.astype(np.int64).data.cast("B"))
    h.update(sums.data.cast("B"))
    return grid.layout, grid.nl, h.hexdigest()


def timed_build(
    device: Device,
    mesh: Mesh | DeviceMesh,
    layout: str = "compressed",
    repeats: int = 5,
    budget_s: float = 0.0,
    **options,
) -> TimedBuild:
    dmesh = mesh if isinstance(mesh, DeviceMesh) else DeviceMesh(device, mesh)
    reference = None  # the first build's grid_digest
    if device.needs_warmup(("build", layout, tuple(sorted(options.items())))):
        reference = grid_digest(build_grid(device, dmesh, layout, **options).grid)  # kernel compilation per local size
    runs: list[dict[str, float]] = []
    last = None
    while more_repeats(len(runs), sum(float(sum(r.values())) for r in runs), repeats, budget_s):
        last = None  # the previous repeat's grid goes before the next is built
        last = build_grid(device, dmesh, layout, **options)  # one at least, so `last` is a build
        digest = grid_digest(last.grid)
        if reference is not None and digest != reference:
            raise RuntimeError(f"{dmesh.mesh.name}: repeated {layout} builds differ (non-deterministic kernel)")
        reference = digest
        runs.append(last.stage_seconds)
    assert last is not None
    return TimedBuild(last, runs)


def time_fill_offsets(
    dev: Device, grid: CompressedGrid, repeats: int, row_order: str | None = None, budget_s: float = 0.0
) -> tuple[np.ndarray, int, list[float]]:
    """FILLOFFSETS alone on a built grid's D, in the grid's row order or another one:
    (O, NH, device seconds per repeat, after one warm-up the first time on this device; fewer
    repeats once they took `budget_s`, `more_repeats`). Every
    repeat must give the same O and NH, and in the grid's own order they must be the grid's (the
    figure 5 sweep and the row order variant time only this stage)."""
    if repeats < 1:
        raise GridbenchError(f"FILLOFFSETS timing needs at least one repeat, got {repeats}")
    order_name = row_order or grid.row_order
    prog = program(dev, "build_compressed.cl", grid.overlap)
    D = dev.buffer(grid.D, cl.mem_flags.READ_ONLY)
    order = row_order_permutation(grid.D, grid.geometry.res, order_name)
    expect = (grid.O, grid.nh) if order_name == grid.row_order else None

    def run_once() -> float:
        nonlocal expect
        times = StageTimes()
        O_buf, nh, _ = compressed.fill_offsets_on_device(dev, prog, D, grid.geometry.res, grid.non_empty, order, times)
        O = dev.read(O_buf, grid.geometry.rows)
        if expect is not None and (nh != expect[1] or not np.array_equal(O, expect[0])):
            raise RuntimeError("FILLOFFSETS repeat differs from the build's O/NH")
        expect = (O, nh)
        return times.seconds()["fill_offsets"]

    if dev.needs_warmup(("fill_offsets", grid.overlap)):
        run_once()
    out: list[float] = []
    while more_repeats(len(out), sum(out), repeats, budget_s):
        out.append(run_once())
    assert expect is not None  # set by run_once, which ran at least once
    return expect[0], expect[1], out
