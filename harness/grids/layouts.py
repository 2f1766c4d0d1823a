"""The three grid layouts as host-side data, and their canonical per-cell triangle lists.

All arrays are exactly what the kernels wrote (uint32, see DESIGN.md's invariants):
- `CompressedGrid`: D (ceil(M/32) words), O (My*Mz row offsets), H (NH+1 slot starts), L.
- `UniformGrid` with layout "uncompressed": KS09's (begin, end) pair per cell, plus L.
- `UniformGrid` with layout "compact": Lagae–Dutré's M+1 offsets, plus L.

`cell_lists()` turns any of them into the same canonical form (non-empty cell ids ascending, CSR
offsets, triangle ids sorted inside each cell), so that layouts and references compare with
`np.array_equal`. `export_npz` writes the documented arrays for checking with numpy alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.grids.resolution import GridGeometry

LAYOUTS = ("compressed", "uncompressed", "compact")


@dataclass(frozen=True, eq=False)
class CellLists:
    cells: np.ndarray  # (K,) int64 non-empty cell ids, ascending
    starts: np.ndarray  # (K+1,) int64 CSR offsets into tris
    tris: np.ndarray  # (NL,) int64, sorted within each cell

    @classmethod
    def from_pairs(cls, tri_ids: np.ndarray, cell_ids: np.ndarray) -> "CellLists":
        order = np.lexsort((tri_ids, cell_ids))
        c, t = cell_ids[order], tri_ids[order]
        cells, first = np.unique(c, return_index=True)
        return cls(cells.astype(np.int64), np.append(first, len(c)).astype(np.int64), t.astype(np.int64))

    def equals(self, other: "CellLists") -> bool:
        return (np.array_equal(self.cells, other.cells) and np.array_equal(self.starts, other.starts)
                and np.array_equal(self.tris, other.tris))

    def of_cell(self, cell: int) -> np.ndarray:
        i = np.searchsorted(self.cells, cell)
        if i == len(self.cells) or self.cells[i] != cell:
            return self.tris[:0]
        return self.tris[self.starts[i]:self.starts[i + 1]]


def _lists_from_ranges(cells: np.ndarray, begin: np.ndarray, end: np.ndarray, L: np.ndarray) -> CellLists:
    counts = (end - begin).astype(np.int64)
    cell_ids = np.repeat(cells.astype(np.int64), counts)
    pos = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(begin.astype(np.int64), counts)
    return CellLists.from_pairs(L[pos].astype(np.int64), cell_ids)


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
        bits = np.unpackbits(self.D.view(np.uint8), bitorder="little")[: self.geometry.cells]
        return np.flatnonzero(bits).astype(np.int64)

    def slots(self, cells: np.ndarray) -> np.ndarray:
        mx = self.geometry.res[0]
        return self.O[cells // mx].astype(np.int64) + cells % mx

    def cell_lists(self) -> CellLists:
        cells = self.occupied_cells()
        s = self.slots(cells)
        return _lists_from_ranges(cells, self.H[s], self.H[s + 1], self.L)


@dataclass(frozen=True, eq=False)
class UniformGrid:
    geometry: GridGeometry
    overlap: str
    layout: str  # "uncompressed": cells is (M, 2) begin/end; "compact": cells is (M+1,) offsets
    cells: np.ndarray
    L: np.ndarray

    @property
    def nl(self) -> int:
        return len(self.L)

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        if self.layout == "uncompressed":
            return self.cells[:, 0], self.cells[:, 1]
        return self.cells[:-1], self.cells[1:]

    def cell_lists(self) -> CellLists:
        begin, end = self.ranges()
        nz = np.flatnonzero(end > begin)
        return _lists_from_ranges(nz, begin[nz], end[nz], self.L)


def export_npz(grid, path: Path) -> None:
    """Write bbox, resolution and the layout's arrays with their dtypes (see README, "Grid files")."""
    g = grid.geometry
    arrays = {"lo": g.lo, "hi": g.hi, "res": np.asarray(g.res, np.int64),
              "layout": np.array(grid.layout), "overlap": np.array(grid.overlap)}
    if isinstance(grid, CompressedGrid):
        arrays.update(D=grid.D, O=grid.O, H=grid.H, L=grid.L)
    else:
        arrays.update(cells=grid.cells, L=grid.L)
    path = Path(path)
    tmp = path.with_name(path.name + ".partial.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
