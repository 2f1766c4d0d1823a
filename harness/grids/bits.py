"""Domain bits D: one bit per cell, set iff the cell holds a triangle, in little-endian uint32 words
(bit `c & 31` of word `c >> 5`), as the compressed, rank and two-level layouts store them and
kernels/common.h writes them."""

from __future__ import annotations

import numpy as np


def domain_bits(cells: int, cell_ids: np.ndarray) -> np.ndarray:
    """D of a grid of `cells` cells whose non-empty cells are `cell_ids` (any order, repeats allowed)."""
    bits = np.zeros(((cells + 31) // 32) * 32, np.uint8)
    bits[np.unique(cell_ids)] = 1
    return np.packbits(bits, bitorder="little").view(np.uint32).copy()


def set_cells(D: np.ndarray, cells: int) -> np.ndarray:
    """Ids of the cells whose bit is set, ascending (int64)."""
    bits = np.unpackbits(D.view(np.uint8), bitorder="little")[:cells]
    return np.flatnonzero(bits).astype(np.int64)
