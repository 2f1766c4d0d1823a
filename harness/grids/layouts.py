"""The grid layouts as host-side data, and their canonical per-cell triangle lists.

All arrays are exactly what the kernels wrote (uint32; invariants in docs/ARCHITECTURE.md, section 2):
- `CompressedGrid`: D (ceil(M/32) words), O (My*Mz row offsets), H (NH+1 slot starts), L.
- `UniformGrid` with layout "uncompressed": KS09's (begin, end) pair per cell, plus L.
- `UniformGrid` with layout "compact": Lagae–Dutré's M+1 offsets, plus L.
- `RankGrid` (a variant, not the paper's): D, R (ceil(words / W) + 1 prefix
  counts of D's set bits per block of W words), C (nonEmpty + 1 dense cell starts), L.

`LAYOUTS` are the paper's three, which every table and figure shows; `VARIANT_LAYOUTS` are ours,
opted into where supported; `ALL_LAYOUTS` is both.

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
VARIANT_LAYOUTS = ("rank",)
ALL_LAYOUTS = LAYOUTS + VARIANT_LAYOUTS
RANK_BLOCK_WORDS = 8  # W of kernels/rank.h (RANK_W): 256 cells per prefix count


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


def _occupied(D: np.ndarray, cells: int) -> np.ndarray:
    bits = np.unpackbits(D.view(np.uint8), bitorder="little")[:cells]
    return np.flatnonzero(bits).astype(np.int64)


def block_prefix_counts(D: np.ndarray, block_words: int = RANK_BLOCK_WORDS) -> np.ndarray:
    """R: R[b] = set bits of D words [0, b * W), b = 0 .. ceil(len(D) / W) (R[-1] = nonEmpty)."""
    per_word = np.unpackbits(D.view(np.uint8)).reshape(-1, 32).sum(axis=1) if len(D) else np.zeros(0, np.int64)
    nblocks = -(-len(D) // block_words)
    padded = np.zeros(nblocks * block_words, np.int64)
    padded[:len(D)] = per_word
    return np.concatenate([[0], np.cumsum(padded.reshape(nblocks, block_words).sum(axis=1))]).astype(np.uint32)


@dataclass(frozen=True, eq=False)
class RankGrid:
    """No FILLOFFSETS: the non-empty cells in cell order own the dense indices 0 .. nonEmpty - 1,
    and the dense index of cell c is its rank among D's set bits (`dense_index`, as
    kernels/rank.h computes it); cell k's triangles are L[C[k] .. C[k + 1]), C[nonEmpty] = NL."""
    geometry: GridGeometry
    overlap: str
    D: np.ndarray
    R: np.ndarray
    C: np.ndarray
    L: np.ndarray
    block_words: int = RANK_BLOCK_WORDS
    layout: str = field(default="rank", init=False)

    @property
    def non_empty(self) -> int:
        return len(self.C) - 1

    @property
    def nl(self) -> int:
        return len(self.L)

    def occupied_cells(self) -> np.ndarray:
        """Ids of cells whose domain bit is set, ascending (int64)."""
        return _occupied(self.D, self.geometry.cells)

    def dense_index(self, cells: np.ndarray) -> np.ndarray:
        """R[block] + popcounts of the block's words before the cell's word + bits below it."""
        cells = np.asarray(cells, np.int64)
        w = cells >> 5
        per_word = np.unpackbits(self.D.view(np.uint8)).reshape(-1, 32).sum(axis=1).astype(np.int64)
        before_word = np.concatenate([[0], np.cumsum(per_word)])  # set bits of words [0, w)
        block0 = (w // self.block_words) * self.block_words
        in_block = before_word[w] - before_word[block0]
        below = self.D[w].astype(np.int64) & ((np.int64(1) << (cells & 31)) - 1)
        below_bits = np.unpackbits(below.astype("<u4").view(np.uint8)).reshape(-1, 32).sum(axis=1).astype(np.int64)
        return self.R[w // self.block_words].astype(np.int64) + in_block + below_bits

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """(begin, end) per dense cell."""
        return self.C[:-1], self.C[1:]

    def cell_lists(self) -> CellLists:
        """Through the stored R, as the tracer looks cells up (so a wrong R shows here too)."""
        cells = self.occupied_cells()
        k = self.dense_index(cells)
        return _lists_from_ranges(cells, self.C[k], self.C[k + 1], self.L)


def export_npz(grid, path: Path) -> None:
    """Write bbox, resolution and the layout's arrays with their dtypes (see README, "Grid files")."""
    g = grid.geometry
    arrays = {"lo": g.lo, "hi": g.hi, "res": np.asarray(g.res, np.int64),
              "layout": np.array(grid.layout), "overlap": np.array(grid.overlap)}
    if isinstance(grid, CompressedGrid):
        arrays.update(D=grid.D, O=grid.O, H=grid.H, L=grid.L)
    elif isinstance(grid, RankGrid):
        arrays.update(D=grid.D, R=grid.R, C=grid.C, L=grid.L, block_words=np.int64(grid.block_words))
    else:
        arrays.update(cells=grid.cells, L=grid.L)
    from harness.outputs import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: savez would append .npz to a name without it
            np.savez(fh, **arrays)
    atomic_write(path, write, "grid export")
