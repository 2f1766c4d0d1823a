"""The canonical form of a grid's per-cell triangle lists, the one in which every layout and the
references compare: non-empty cell ids ascending, CSR offsets, triangle ids sorted inside each
cell, so that two grids hold the same lists iff their `CellLists` are `np.array_equal`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.grids.overlap import triangle_cell_pairs
from harness.grids.resolution import GridGeometry


@dataclass(frozen=True, eq=False)
class CellLists:
    cells: np.ndarray  # (K,) int64 non-empty cell ids, ascending
    starts: np.ndarray  # (K+1,) int64 CSR offsets into tris
    tris: np.ndarray  # (NL,) int64, sorted within each cell

    @classmethod
    def from_pairs(cls, tri_ids: np.ndarray, cell_ids: np.ndarray) -> CellLists:
        order = np.lexsort((tri_ids, cell_ids))
        c, t = cell_ids[order], tri_ids[order]
        cells, first = np.unique(c, return_index=True)
        return cls(cells.astype(np.int64), np.append(first, len(c)).astype(np.int64), t.astype(np.int64))

    def equals(self, other: CellLists) -> bool:
        return (
            np.array_equal(self.cells, other.cells)
            and np.array_equal(self.starts, other.starts)
            and np.array_equal(self.tris, other.tris)
        )

    def of_cell(self, cell: int) -> np.ndarray:
        i = np.searchsorted(self.cells, cell)
        if i == len(self.cells) or self.cells[i] != cell:
            return self.tris[:0]
        return self.tris[self.starts[i] : self.starts[i + 1]]


def lists_from_ranges(cells: np.ndarray, begin: np.ndarray, end: np.ndarray, L: np.ndarray) -> CellLists:
    """The lists of cells `cells` whose triangles are L[begin[i] .. end[i])."""
    counts = (end - begin).astype(np.int64)
    cell_ids = np.repeat(cells.astype(np.int64), counts)
    pos = (
        np.arange(counts.sum())
        - np.repeat(np.cumsum(counts) - counts, counts)
        + np.repeat(begin.astype(np.int64), counts)
    )
    return CellLists.from_pairs(L[pos].astype(np.int64), cell_ids)


def build_reference_lists(geom: GridGeometry, tris: np.ndarray, overlap: str) -> CellLists:
    """The lists straight from the overlap test's (triangle, cell) pairs: what every layout must hold."""
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    return CellLists.from_pairs(tri_ids, cell_ids)
