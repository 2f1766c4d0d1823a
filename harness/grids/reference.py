"""Straightforward numpy builds of every layout: the oracle the OpenCL build is tested against.

Nothing here is fast or clever on purpose: D comes from the (triangle, cell) pairs of
`harness.grids.overlap`, FILLOFFSETS is the textbook first-fit loop, and the lists come from
sorting the pairs. Use it on small grids (tests, a few thousand rows).
"""

from __future__ import annotations

import numpy as np

from harness.grids.layouts import (
    RANK_BLOCK_WORDS,
    CellLists,
    CompressedGrid,
    RankGrid,
    UniformGrid,
    block_prefix_counts,
)
from harness.grids.overlap import triangle_cell_pairs
from harness.grids.resolution import GridGeometry


def domain_bits(cells: int, cell_ids: np.ndarray) -> np.ndarray:
    bits = np.zeros(((cells + 31) // 32) * 32, np.uint8)
    bits[np.unique(cell_ids)] = 1
    return np.packbits(bits, bitorder="little").view(np.uint32).copy()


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


def fill_offsets(D: np.ndarray, res: tuple[int, int, int], order: str = "increasing") -> tuple[np.ndarray, int]:
    """Deterministic first-fit: (O, NH). Empty rows get 0; NH = 1 + max(o + x) (0 if no cell)."""
    masks = row_masks(D, res)
    occupied = np.zeros(2 * int(masks.sum()) + res[0] + 1, bool)
    O = np.zeros(len(masks), np.uint32)
    nh = 0
    lowest_free = 0
    for r in row_order(masks, order):
        xs = np.flatnonzero(masks[r])
        if len(xs) == 0:
            continue
        o = max(0, lowest_free - int(xs[0]))
        while True:
            if o + res[0] >= len(occupied):  # grow before testing: never index past the end
                occupied = np.concatenate([occupied, np.zeros(len(occupied) + res[0], bool)])
            if not occupied[o + xs].any():
                break
            o += 1
        occupied[o + xs] = True
        O[r] = o
        nh = max(nh, o + int(xs[-1]) + 1)
        while occupied[lowest_free]:
            lowest_free += 1
    return O, nh


def build_reference_lists(geom: GridGeometry, tris: np.ndarray, overlap: str) -> CellLists:
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    return CellLists.from_pairs(tri_ids, cell_ids)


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


def build_uniform(geom: GridGeometry, tris: np.ndarray, layout: str, overlap: str = "exact") -> UniformGrid:
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    counts = np.bincount(cell_ids, minlength=geom.cells)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    L = tri_ids.astype(np.uint32)  # pairs are sorted by cell already
    if layout == "compact":
        return UniformGrid(geom, overlap, layout, offsets, L)
    pairs = np.stack([offsets[:-1], offsets[1:]], axis=1)
    return UniformGrid(geom, overlap, "uncompressed", np.ascontiguousarray(pairs), L)


def build_rank(
    geom: GridGeometry, tris: np.ndarray, overlap: str = "exact", block_words: int = RANK_BLOCK_WORDS
) -> RankGrid:
    """The rank variant: dense index = position of the cell among the non-empty cells, found
    here by np.unique rather than by popcounts, so that it checks the kernels' rank."""
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    D = domain_bits(geom.cells, cell_ids)
    cells, dense = np.unique(cell_ids, return_inverse=True)
    counts = np.bincount(dense, minlength=len(cells))
    C = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    L = tri_ids[np.argsort(dense, kind="stable")].astype(np.uint32)
    return RankGrid(geom, overlap, D, block_prefix_counts(D, block_words), C, L, block_words)
