"""The compressed (row displacement) grid, the paper's layout: its arrays, its OpenCL build
(Algorithm 1), its numpy reference and its memory.

Arrays (uint32): D (ceil(M/32) domain-bit words), O (My*Mz row offsets), H (NH+1 slot starts), L.
The device build's stages, in order: compute_domain_bits, count_nonempty_cells, fill_offsets,
compute_offsets, compute_prefix_sum, insert_indices. FILLOFFSETS starts with the paper's capacity of
2 * nonEmpty slots and doubles it (re-running the stage, counted as extra launches) when first-fit
needs more, so it never writes past its buffer.

The numpy reference is the straightforward one on purpose: D from the (triangle, cell) pairs of
`harness.grids.overlap`, FILLOFFSETS the textbook first-fit loop, the lists from sorting the
pairs; use it on small grids (tests, a few thousand rows). The device stages import pyopencl and
`harness.grids.stages` when they run (see `harness.grids.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from harness.errors import GridbenchError
from harness.grids.bits import domain_bits, set_cells
from harness.grids.cell_lists import CellLists, lists_from_ranges
from harness.grids.layout import U32, Layout
from harness.grids.overlap import triangle_cell_pairs
from harness.grids.resolution import GridGeometry

if TYPE_CHECKING:
    from harness.cl import Device, Kernels, StageTimes
    from harness.grids.stages import BuildState

POPCOUNT_PARTS = 1024  # work-items of count_nonempty_cells


@dataclass(frozen=True, eq=False)
class CompressedGrid:
    geometry: GridGeometry
    overlap: str
    row_order: str
    D: np.ndarray
    O: np.ndarray
    H: np.ndarray
    L: np.ndarray
    non_empty: int
    capacity: int  # H slots FILLOFFSETS was allowed to use (grown from 2 * non_empty if needed)
    layout: str = field(default="compressed", init=False)

    @property
    def nh(self) -> int:
        return len(self.H) - 1

    @property
    def nl(self) -> int:
        return len(self.L)

    def occupied_cells(self) -> np.ndarray:
        """Ids of cells whose domain bit is set, ascending (int64)."""
        return set_cells(self.D, self.geometry.cells)

    def slots(self, cells: np.ndarray) -> np.ndarray:
        mx = self.geometry.res[0]
        return self.O[cells // mx].astype(np.int64) + cells % mx

    def cell_lists(self) -> CellLists:
        cells = self.occupied_cells()
        s = self.slots(cells)
        return lists_from_ranges(cells, self.H[s], self.H[s + 1], self.L)


class CompressedLayout(Layout):
    name = "compressed"
    array_names = ("D", "O", "H")
    list_starts_arg = 2

    def build(self, state, row_order: str) -> CompressedGrid:
        return build_compressed_on_device(state, row_order)

    def reference(self, geom, tris, overlap, row_order) -> CompressedGrid:
        return build_compressed(geom, tris, overlap, row_order)

    def device_arrays(self, grid):
        return grid.D, grid.O, grid.H

    def memory(self, grid):
        return {"bits": grid.D.nbytes, "offsets": grid.O.nbytes, "cells": grid.H.nbytes, "references": grid.L.nbytes}

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=None):
        if nh is None:
            raise GridbenchError("the compressed layout's memory needs NH")
        return {
            "bits": U32 * ((geom.cells + 31) // 32),
            "offsets": U32 * geom.rows,
            "cells": U32 * (nh + 1),
            "references": U32 * nl,
        }

    def list_ranges(self, grid):
        return grid.H[:-1], grid.H[1:]

    def defining_arrays(self, grid):
        return grid.D, grid.O, grid.H

    def export_arrays(self, grid):
        return {"D": grid.D, "O": grid.O, "H": grid.H, "L": grid.L}


LAYOUT = CompressedLayout()


# -- the numpy reference ---------------------------------------------------------------------------


def row_masks(D: np.ndarray, res: tuple[int, int, int]) -> np.ndarray:
    """(rows, Mx) bool occupancy, row r = y + My * z."""
    mx, my, mz = res
    bits = np.unpackbits(D.view(np.uint8), bitorder="little")[: mx * my * mz]
    return bits.reshape(my * mz, mx).astype(bool)


def row_order(masks: np.ndarray, order: str) -> np.ndarray:
    if order == "increasing":
        return np.arange(len(masks))
    if order == "decreasing":  # first-fit-decreasing: most non-empty cells first, ties by row
        return np.lexsort((np.arange(len(masks)), -masks.sum(axis=1)))
    raise ValueError(f"unknown row order {order!r}")


def row_order_permutation(D: np.ndarray, res: tuple[int, int, int], order: str) -> np.ndarray | None:
    """None for the paper's increasing order, else the row permutation (first-fit-decreasing)."""
    if order == "increasing":
        return None
    return row_order(row_masks(D, res), order).astype(np.uint32)


def _first_free_offset(occupied: np.ndarray, xs: np.ndarray, o: int) -> tuple[int, np.ndarray]:
    """The least offset >= o at which no cell of xs lands on an occupied slot, and `occupied` (grown
    when the candidates reach past its end). Candidates are tried in windows that double, so a row
    that fits at once costs one test and a crowded front is crossed in a few; the answer is the
    one-by-one first fit's."""
    width = 8
    while True:
        need = o + width + int(xs[-1]) + 1
        if need > len(occupied):
            occupied = np.concatenate([occupied, np.zeros(need, bool)])
        clash = occupied[np.arange(o, o + width)[:, None] + xs].any(axis=1)
        if not clash.all():
            return o + int(np.argmin(clash)), occupied
        o, width = o + width, min(2 * width, 4096)


def fill_offsets(D: np.ndarray, res: tuple[int, int, int], order: str = "increasing") -> tuple[np.ndarray, int]:
    """Deterministic first-fit: (O, NH). Empty rows get 0; NH = 1 + max(o + x) (0 if no cell)."""
    masks = row_masks(D, res)
    occupied = np.zeros(2 * int(masks.sum()) + res[0] + 1, bool)
    O = np.zeros(len(masks), np.uint32)
    nh = 0
    lowest_free = 0  # no row is placed below the first free slot
    for r in row_order(masks, order):
        xs = np.flatnonzero(masks[r])
        if len(xs) == 0:
            continue
        o, occupied = _first_free_offset(occupied, xs, max(0, lowest_free - int(xs[0])))
        occupied[o + xs] = True
        O[r] = o
        nh = max(nh, o + int(xs[-1]) + 1)
        if occupied[lowest_free]:  # some slot past it is free: occupied holds more slots than cells
            lowest_free += int(np.argmin(occupied[lowest_free:]))
    return O, nh


def build_compressed(
    geom: GridGeometry, tris: np.ndarray, overlap: str = "exact", order: str = "increasing"
) -> CompressedGrid:
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    D = domain_bits(geom.cells, cell_ids)
    O, nh = fill_offsets(D, geom.res, order)
    mx = geom.res[0]
    slots = O[cell_ids // mx].astype(np.int64) + cell_ids % mx
    counts = np.bincount(slots, minlength=nh + 1).astype(np.uint32)
    H = np.concatenate([[0], np.cumsum(counts[:nh])]).astype(np.uint32)  # exclusive starts, H[NH] = NL
    order_ = np.argsort(slots, kind="stable")
    L = tri_ids[order_].astype(np.uint32)
    non_empty = len(np.unique(cell_ids))
    return CompressedGrid(geom, overlap, order, D, O, H, L, non_empty, 2 * non_empty)


# -- the OpenCL build ------------------------------------------------------------------------------


def _initial_capacity(non_empty: int) -> int:
    return max(1, 2 * non_empty)  # the paper's NbH


def fill_offsets_on_device(
    dev: Device,
    prog: Kernels,
    D,
    res: tuple[int, int, int],
    non_empty: int,
    order: np.ndarray | None,
    times: StageTimes | None,
):
    """FILLOFFSETS on the device for domain bits already there: (O buffer, NH, final capacity)."""
    import pyopencl as cl

    from harness.grids.stages import CURSOR_SLOTS, MAX_U32, fill_shape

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


def build_compressed_on_device(b: BuildState, row_order: str) -> CompressedGrid:
    """The paper's Algorithm 1: domain bits, their count, FILLOFFSETS, then the shared list stages."""
    from harness.grids.stages import program, tri_wg

    geom, dev = b.geom, b.dev
    prog = program(dev, "build_compressed.cl", b.overlap)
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
    O, nh, capacity = fill_offsets_on_device(dev, prog, D, geom.res, non_empty, order, b.times)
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
