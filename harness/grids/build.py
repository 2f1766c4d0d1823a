"""OpenCL grid builds: the paper's Algorithm 1 and the two uniform-grid baselines.

`build_grid(device, mesh, layout)` runs one build and returns the grid (read back into the
dataclasses of `harness.grids.layouts`) and the device time of every stage, from that stage's
own profiling events. The layout's `Layout.build` runs its stages (`build_compressed`,
`build_uniform`, `build_rank`) on a `BuildState`. Stage names are the timing keys everywhere (results, reports, perf):

    compressed:  compute_domain_bits, count_nonempty_cells, fill_offsets, compute_offsets,
                 compute_prefix_sum, insert_indices
    uniform:     compute_offsets (per-cell counts), compute_prefix_sum, insert_indices,
                 and for the uncompressed layout write_cell_ranges
    rank:        compute_domain_bits, count_block_bits, scan_block_bits, compute_offsets (per
                 dense index), compute_prefix_sum, insert_indices (no fill_offsets)

FILLOFFSETS starts with the paper's capacity of 2 * nonEmpty slots and doubles it (re-running
the stage, counted as extra launches) when first-fit needs more, so it never writes past its
buffer. Reference totals above 2^32 - 1, or beyond this machine's memory or the device's largest
allocation (harness.limits.check_references), are rejected before L is allocated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from harness.cl import Device, Kernels, StageTimes
from harness.errors import GridbenchError
from harness.grids.layouts import RANK_BLOCK_WORDS, CompressedGrid, Grid, RankGrid, UniformGrid, layout_of
from harness.grids.overlap import overlap_eps
from harness.grids.resolution import DEFAULT_RHO, GridGeometry
from harness.limits import check_references, warn_candidate_cost
from harness.options import OVERLAPS, ROW_ORDERS, check_choice
from harness.scenes.mesh import Mesh

TRI_WG = (
    64  # work-group of the per-triangle and scan kernels on PoCL (it vectorises at >= 8); per device: Tuning.tri_wg
)
# FILLOFFSETS work-group: candidate offsets tested in parallel per round. A GPU wants many; on a
# CPU device PoCL runs the group's work-items one after another, so every item beyond the one
# that finds the fit is wasted work. Buddha stand-in, PoCL CPU (median of 2): 8 items, 4 windows
# 375 ms; 64 items, 16 windows 647 ms.
FILL_SHAPE_CPU = (8, 4)  # (work-items, 64-offset windows per item and round)
FILL_SHAPE_GPU = (64, 16)
PREFIX_RUN_MAX = 8  # kernels/build_compressed.cl: longest first span told apart in a prefix key
CURSOR_SLOTS = 1 << 16  # entries of FILLOFFSETS's prefix-key table
SCAN_PARTS = 4096  # work-items of the chunked scan
POPCOUNT_PARTS = 1024
MAX_U32 = 2**32 - 1
MASK_POOL_MIN = 1 << 20  # words of the overlap-cache pool (kernels/common.h): at least 4 MB, one
MASK_POOL_MAX = 2**31 - 1  # word per triangle beyond (Fairy Forest needs 0.66), offsets < 2^31


def build_grid_params(geom: GridGeometry) -> np.ndarray:
    """The 12 floats `kernels/common.h` reads as GP_LO, GP_INV, GP_CELL, GP_EPS."""
    return np.concatenate([geom.lo, geom.inv_cell_size, geom.cell_size, overlap_eps(geom)]).astype(np.float32)


@dataclass(frozen=True, eq=False)
class BuildResult:
    grid: Grid
    stage_seconds: dict[str, float]
    launches: dict[str, int]

    @property
    def total_seconds(self) -> float:
        return sum(self.stage_seconds.values())


class DeviceMesh:
    """A mesh uploaded once, so that repeated builds time the stages and not the upload."""

    def __init__(self, device: Device, mesh: Mesh):
        self.device, self.mesh = device, mesh
        self.verts = device.buffer(mesh.vertices.reshape(-1), cl.mem_flags.READ_ONLY)
        self.faces = device.buffer(mesh.faces.reshape(-1), cl.mem_flags.READ_ONLY)


def fill_shape(device: Device) -> tuple[int, int]:
    tuning = getattr(device, "tuning", None)
    if tuning is not None:
        return tuple(tuning.fill_shape)
    return FILL_SHAPE_CPU if device.device.type & cl.device_type.CPU else FILL_SHAPE_GPU


def tri_wg(device: Device) -> int:
    """The work-group of the build's data-parallel kernels on this device (harness.cl.Tuning)."""
    return int(getattr(getattr(device, "tuning", None), "tri_wg", TRI_WG))


def _program(device: Device, filename: str, overlap: str, **extra) -> Kernels:
    defines: dict[str, object] = {"OVERLAP_EXACT": True} if overlap == "exact" else {}
    wg, windows = fill_shape(device)
    defines.update(FILL_WG=wg, FILL_WINDOWS=windows, PREFIX_RUN_MAX=PREFIX_RUN_MAX, CURSOR_SLOTS=CURSOR_SLOTS, **extra)
    return device.program(filename, defines)


class BuildState:
    """State of one build: device, uploaded mesh, geometry and the stage timer; a layout's build
    (`harness.grids.layouts.Layout.build`) runs its stages on it."""

    def __init__(self, dmesh: DeviceMesh, geom: GridGeometry, overlap: str):
        self.dev, self.dmesh, self.geom, self.overlap = dmesh.device, dmesh, geom, overlap
        self.times = StageTimes()
        self.gp = self.dev.buffer(build_grid_params(geom), cl.mem_flags.READ_ONLY)
        self.res = tuple(np.uint32(m) for m in geom.res)
        self.ntri = np.uint32(dmesh.mesh.n_triangles)
        # The exact test's per-triangle cache (kernels/common.h MASK_ARGS): 4 B per triangle and a
        # pool for the bits of large triangles, build-time scratch, not part of any grid's memory.
        # The pool is not cleared (the first stage writes what later stages read); a triangle
        # that does not fit is tested again, so its size changes the time, never the grid.
        exact = overlap == "exact"
        self.masks = self.dev.zeros(dmesh.mesh.n_triangles if exact else 1)
        self.pool_words = min(MASK_POOL_MAX, max(MASK_POOL_MIN, int(self.ntri))) if exact else 1
        self.pool = self.dev.buffer(4 * self.pool_words)
        self.pool_used = self.dev.zeros(1)

    def per_triangle(self, kernel: cl.Kernel, stage: str, *extra) -> None:
        self.dev.launch(
            self.times,
            stage,
            kernel,
            int(self.ntri),
            tri_wg(self.dev),
            self.dmesh.verts,
            self.dmesh.faces,
            self.ntri,
            self.gp,
            *self.res,
            *extra,
            self.masks,
            self.pool,
            self.pool_used,
            np.uint32(self.pool_words),
        )

    def prefix_sum(
        self, prog: Kernels, data: cl.Buffer, n: int, stage: str = "compute_prefix_sum", overflow: str | None = None
    ) -> int:
        """Inclusive scan of n uint32 in place; returns the total (checked against uint32; `overflow`
        is the error for a larger total, by default the one for too many references)."""
        parts = max(1, min(SCAN_PARTS, n))
        chunk = (n + parts - 1) // parts
        partial = self.dev.buffer(8 * (parts + 1))
        args = (data, np.uint64(n), np.uint64(chunk), np.uint32(parts))
        self.dev.launch(self.times, stage, prog.scan_reduce_chunks, parts, tri_wg(self.dev), *args, partial)
        self.dev.launch(self.times, stage, prog.scan_partials, 1, None, partial, np.uint32(parts))
        total = int(self.dev.read(partial, parts + 1, np.uint64)[-1])
        if total > MAX_U32:
            raise GridbenchError(
                f"{self.dmesh.mesh.name}: {total} "
                + (
                    overflow
                    or "triangle references exceed the uint32 index range of L; lower rho or use a smaller scene"
                )
            )
        self.dev.launch(self.times, stage, prog.scan_apply_chunks, parts, tri_wg(self.dev), *args, partial)
        return total

    def counts_scan_insert(self, prog: Kernels, O: cl.Buffer | tuple, slots: int) -> tuple[cl.Buffer, cl.Buffer, int]:
        """COMPUTEOFFSETS, the inclusive scan and INSERTINDICES over `slots` list heads; O is the
        buffer (or tuple of buffers) the program's SLOT_OF reads."""
        slot_args = O if isinstance(O, tuple) else (O,)
        starts = self.dev.zeros(slots + 1)
        self.per_triangle(prog.compute_offsets, "compute_offsets", *slot_args, starts)
        nl = self.prefix_sum(prog, starts, slots + 1)
        check_references(self.dmesh.mesh.name, nl, self.dev)  # before L: a blow-up is refused, not swapped
        L = self.dev.buffer(4 * nl)
        self.per_triangle(prog.insert_indices, "insert_indices", *slot_args, starts, L)
        return starts, L, nl


def _initial_capacity(non_empty: int) -> int:
    return max(1, 2 * non_empty)  # the paper's NbH


def fill_offsets(
    dev: Device,
    prog: Kernels,
    D: cl.Buffer,
    res: tuple[int, int, int],
    non_empty: int,
    order: np.ndarray | None,
    times: StageTimes | None,
) -> tuple[cl.Buffer, int, int]:
    """FILLOFFSETS on the device for domain bits already there: (O buffer, NH, final capacity)."""
    mx, rows = res[0], res[1] * res[2]
    O = dev.buffer(4 * rows)
    status = dev.zeros(2)
    order_buf = dev.buffer(order if order is not None else np.zeros(1, np.uint32), cl.mem_flags.READ_ONLY)
    capacity = _initial_capacity(non_empty)
    while True:
        if capacity > MAX_U32:
            raise GridbenchError(f"FILLOFFSETS needs more than {MAX_U32} slots")
        occ = dev.zeros((capacity + 63) // 64, np.uint64)
        keys, vals = dev.zeros(CURSOR_SLOTS, np.uint64), dev.zeros(CURSOR_SLOTS)
        wg = fill_shape(dev)[0]
        dev.launch(
            times,
            "fill_offsets",
            prog.fill_offsets,
            wg,
            wg,
            D,
            np.uint32(mx),
            np.uint32(rows),
            order_buf,
            np.uint32(order is not None),
            occ,
            np.uint32(capacity),
            keys,
            vals,
            O,
            status,
        )
        nh, overflow = dev.read(status, 2)
        if not overflow:
            return O, int(nh), capacity
        capacity *= 2


def time_fill_offsets(
    dev: Device, grid: CompressedGrid, repeats: int, row_order: str | None = None, budget_s: float = 0.0
) -> tuple[np.ndarray, int, list[float]]:
    """FILLOFFSETS alone on a built grid's D, in the grid's row order or another one:
    (O, NH, device seconds per repeat, after one warm-up the first time on this device; fewer
    repeats once they took `budget_s`, `timing.more_repeats`). Every
    repeat must give the same O and NH, and in the grid's own order they must be the grid's (the
    figure 5 sweep and the row order variant time only this stage)."""
    if repeats < 1:
        raise GridbenchError(f"FILLOFFSETS timing needs at least one repeat, got {repeats}")
    order_name = row_order or grid.row_order
    prog = _program(dev, "build_compressed.cl", grid.overlap)
    D = dev.buffer(grid.D, cl.mem_flags.READ_ONLY)
    order = row_order_permutation(grid.D, grid.geometry.res, order_name)
    expect = (grid.O, grid.nh) if order_name == grid.row_order else None
    from harness.grids.timing import more_repeats  # timing imports this module

    def run_once() -> float:
        nonlocal expect
        times = StageTimes()
        O_buf, nh, _ = fill_offsets(dev, prog, D, grid.geometry.res, grid.non_empty, order, times)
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


def row_order_permutation(D: np.ndarray, res: tuple[int, int, int], order: str) -> np.ndarray | None:
    """None for the paper's increasing order, else the row permutation (first-fit-decreasing)."""
    if order == "increasing":
        return None
    from harness.grids.reference import row_masks, row_order

    return row_order(row_masks(D, res), order).astype(np.uint32)


def build_compressed(b: BuildState, row_order: str) -> CompressedGrid:
    """The paper's Algorithm 1: domain bits, their count, FILLOFFSETS, then the shared list stages."""
    geom, dev = b.geom, b.dev
    prog = _program(dev, "build_compressed.cl", b.overlap)
    nwords = (geom.cells + 31) // 32
    D = dev.zeros(nwords)
    b.per_triangle(prog.compute_domain_bits, "compute_domain_bits", D)
    total = dev.zeros(1)
    parts = max(1, min(POPCOUNT_PARTS, nwords))
    chunk = (nwords + parts - 1) // parts
    dev.launch(
        b.times,
        "count_nonempty_cells",
        prog.count_nonempty_cells,
        parts,
        tri_wg(dev),
        D,
        np.uint32(nwords),
        np.uint32(chunk),
        total,
    )
    non_empty = int(dev.read(total, 1)[0])
    D_host = dev.read(D, nwords)
    order = row_order_permutation(D_host, geom.res, row_order)
    O, nh, capacity = fill_offsets(dev, prog, D, geom.res, non_empty, order, b.times)
    H, L, nl = b.counts_scan_insert(prog, O, nh)
    return CompressedGrid(
        geom,
        b.overlap,
        row_order,
        D_host,
        dev.read(O, geom.rows),
        dev.read(H, nh + 1),
        dev.read(L, nl),
        non_empty,
        capacity,
    )


def build_uniform(b: BuildState, layout: str) -> UniformGrid:
    """Per-cell counts, their scan into M + 1 offsets and the lists; uncompressed writes them as pairs."""
    geom, dev = b.geom, b.dev
    prog = _program(dev, "build_uniform.cl", b.overlap)
    dummy_O = dev.zeros(1)
    offsets, L, nl = b.counts_scan_insert(prog, dummy_O, geom.cells)
    if layout == "compact":
        return UniformGrid(geom, b.overlap, layout, dev.read(offsets, geom.cells + 1), dev.read(L, nl))
    ranges = dev.buffer(8 * geom.cells)
    dev.launch(
        b.times,
        "write_cell_ranges",
        prog.write_cell_ranges,
        geom.cells,
        tri_wg(dev),
        offsets,
        np.uint32(geom.cells),
        ranges,
    )
    offsets.release()
    cells = dev.read(ranges, 2 * geom.cells).reshape(-1, 2)
    return UniformGrid(geom, b.overlap, layout, cells, dev.read(L, nl))


@dataclass(frozen=True, eq=False)
class RankBuffers:
    """A rank build's arrays still on the device (the two-level build goes on from its top level)."""

    prog: Kernels  # build_rank.cl with this build's RANK_W
    D: cl.Buffer
    R: cl.Buffer
    C: cl.Buffer
    L: cl.Buffer
    nwords: int
    nblocks: int
    non_empty: int
    nl: int


def rank_stages(b: BuildState, block_words: int = RANK_BLOCK_WORDS) -> RankBuffers:
    """The rank build's stages on `b`'s geometry, its arrays left on the device."""
    geom, dev = b.geom, b.dev
    if geom.cells > MAX_U32:
        raise GridbenchError(f"{b.dmesh.mesh.name}: {geom.cells} cells exceed the uint32 cell ids of the rank layout")
    bits_prog = _program(dev, "build_compressed.cl", b.overlap)
    prog = _program(dev, "build_rank.cl", b.overlap, RANK_W=block_words)
    nwords = (geom.cells + 31) // 32
    nblocks = (nwords + block_words - 1) // block_words
    D = dev.zeros(nwords)
    b.per_triangle(bits_prog.compute_domain_bits, "compute_domain_bits", D)
    R = dev.buffer(4 * (nblocks + 1))
    dev.launch(
        b.times,
        "count_block_bits",
        prog.count_block_bits,
        max(1, nblocks),
        tri_wg(dev),
        D,
        np.uint32(nwords),
        np.uint32(nblocks),
        R,
    )
    non_empty = b.prefix_sum(prog, R, nblocks + 1, "scan_block_bits")
    C, L, nl = b.counts_scan_insert(prog, (D, R), non_empty)
    return RankBuffers(prog, D, R, C, L, nwords, nblocks, non_empty, nl)


def build_rank(b: BuildState, block_words: int = RANK_BLOCK_WORDS) -> RankGrid:
    """The rank variant: DOMAINBITS (the compressed build's kernel), a popcount per block of
    `block_words` D words and their scan into the prefix counts R, then the shared COMPUTEOFFSETS,
    scan and INSERTINDICES over nonEmpty dense indices. No FILLOFFSETS and no capacity to grow:
    the dense indices fill 0 .. nonEmpty - 1 exactly."""
    r, dev = rank_stages(b, block_words), b.dev
    return RankGrid(
        b.geom,
        b.overlap,
        dev.read(r.D, r.nwords),
        dev.read(r.R, r.nblocks + 1),
        dev.read(r.C, r.non_empty + 1),
        dev.read(r.L, r.nl),
        block_words,
    )


def build_grid(
    device: Device,
    mesh: Mesh | DeviceMesh,
    layout: str = "compressed",
    *,
    rho: float = DEFAULT_RHO,
    overlap: str = "exact",
    row_order: str = "increasing",
    geometry: GridGeometry | None = None,
) -> BuildResult:
    """Build one grid on the device; the stage times are device time from profiling events."""
    kind = layout_of(layout)
    check_choice("overlap", overlap, OVERLAPS)
    check_choice("row order", row_order, ROW_ORDERS)
    dmesh = mesh if isinstance(mesh, DeviceMesh) else DeviceMesh(device, mesh)
    geom = geometry or kind.geometry(dmesh.mesh.vertices, dmesh.mesh.n_triangles, rho)
    warn_candidate_cost(dmesh.mesh, geom, id(dmesh))
    state = BuildState(dmesh, geom, overlap)
    grid = kind.build(state, row_order)
    return BuildResult(grid, state.times.seconds(), state.times.launches())
