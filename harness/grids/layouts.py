"""The grid layouts: their host-side data, their canonical per-cell triangle lists, and the one
interface (`Layout`) through which the build, the tracer, the memory table and the export use them.

All arrays are exactly what the kernels wrote (uint32; invariants in docs/ARCHITECTURE.md, section 2):
- `CompressedGrid`: D (ceil(M/32) words), O (My*Mz row offsets), H (NH+1 slot starts), L.
- `UniformGrid` with layout "uncompressed": KS09's (begin, end) pair per cell, plus L.
- `UniformGrid` with layout "compact": Lagae–Dutré's M+1 offsets, plus L.
- `RankGrid` (a variant, not the paper's): D, R (ceil(words / W) + 1 prefix
  counts of D's set bits per block of W words), C (nonEmpty + 1 dense cell starts), L.
- `TwoLevelGrid` (a variant, `harness.grids.two_level`): both levels rank-stored, TD, TR, TS, LD, LR, LC, L.

`LAYOUTS` are the paper's three, which every table and figure shows; `VARIANT_LAYOUTS` are ours,
opted into where supported; `ALL_LAYOUTS` is both (names from `harness.options`).

`cell_lists()` turns any of them into the same canonical form (non-empty cell ids ascending, CSR
offsets, triangle ids sorted inside each cell), so that layouts and references compare with
`np.array_equal`. `layout_of(name or grid)` gives the layout's `Layout` object: its device build
and numpy reference build, its arrays for the tracer, its memory by component, its list ranges and
the arrays that define it (for the determinism check), and its export. No other module dispatches
on a layout's name or type. `export_npz` writes the documented arrays for checking with numpy alone.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError
from harness.grids.resolution import GridGeometry
from harness.options import ALL_LAYOUTS, LAYOUTS, VARIANT_LAYOUTS  # noqa: F401 (re-exported)

RANK_BLOCK_WORDS = 8  # W of kernels/rank.h (RANK_W): 256 cells per prefix count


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


def _lists_from_ranges(cells: np.ndarray, begin: np.ndarray, end: np.ndarray, L: np.ndarray) -> CellLists:
    counts = (end - begin).astype(np.int64)
    cell_ids = np.repeat(cells.astype(np.int64), counts)
    pos = (
        np.arange(counts.sum())
        - np.repeat(np.cumsum(counts) - counts, counts)
        + np.repeat(begin.astype(np.int64), counts)
    )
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
    padded[: len(D)] = per_word
    return np.concatenate([[0], np.cumsum(padded.reshape(nblocks, block_words).sum(axis=1))]).astype(np.uint32)


def rank_index(D: np.ndarray, R: np.ndarray, cells: np.ndarray, block_words: int = RANK_BLOCK_WORDS) -> np.ndarray:
    """The rank of each cell among D's set bits, as kernels/rank.h computes it: R[block] + popcounts
    of the block's words before the cell's word + bits below it in its word."""
    cells = np.asarray(cells, np.int64)
    w = cells >> 5
    per_word = np.unpackbits(D.view(np.uint8)).reshape(-1, 32).sum(axis=1).astype(np.int64)
    before_word = np.concatenate([[0], np.cumsum(per_word)])  # set bits of words [0, w)
    block0 = (w // block_words) * block_words
    in_block = before_word[w] - before_word[block0]
    below = D[w].astype(np.int64) & ((np.int64(1) << (cells & 31)) - 1)
    below_bits = np.unpackbits(below.astype("<u4").view(np.uint8)).reshape(-1, 32).sum(axis=1).astype(np.int64)
    return R[w // block_words].astype(np.int64) + in_block + below_bits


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
        return rank_index(self.D, self.R, cells, self.block_words)

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """(begin, end) per dense cell."""
        return self.C[:-1], self.C[1:]

    def cell_lists(self) -> CellLists:
        """Through the stored R, as the tracer looks cells up (so a wrong R shows here too)."""
        cells = self.occupied_cells()
        k = self.dense_index(cells)
        return _lists_from_ranges(cells, self.C[k], self.C[k + 1], self.L)


U32 = 4  # bytes per stored uint32
Grid = CompressedGrid | UniformGrid | RankGrid
NO_ARRAY = np.zeros(1, np.uint32)  # a bound but unread grid argument of the tracer


class Layout(ABC):
    """One grid layout as the harness uses it; a subclass per layout, registered by name.

    The methods that take a grid read only the stored arrays (as the kernels do), so a wrong array
    shows in every check. `build` runs on the device (harness.grids.build's `BuildState`) and
    `reference` in numpy (harness.grids.reference); both are imported when called, so that this
    module, which the configs and the report read, needs no OpenCL."""

    name: str = ""
    paper: bool = True  # one of the paper's layouts (every table shows it), not a variant
    sized_by_cells: bool = False  # its memory follows from M and NL alone (no build needed)
    one_level: bool = True  # its geometry is the scene's grid at rho (not a grid of grids)
    # names of the tracer's grid arguments g0, g1, g2 (`device_arrays`) in its device footprint
    array_names: tuple[str, str, str] = ("g0", "g1", "g2")

    def geometry(self, vertices: np.ndarray, n_triangles: int, rho: float) -> GridGeometry:
        """The grid's geometry (a two-level grid's: its top grid's) for a mesh at density `rho`."""
        from harness.grids.resolution import grid_geometry

        return grid_geometry(vertices, n_triangles, rho)

    def memory_counts(self, grid) -> dict[str, object]:
        """The counts of a built grid that `memory_from_counts` takes beside its geometry and NL."""
        return {"nh": getattr(grid, "nh", None), "non_empty": getattr(grid, "non_empty", None)}

    @abstractmethod
    def build(self, state, row_order: str) -> Grid:
        """The OpenCL build's stages on `state` (mesh on the device, geometry, stage timer)."""

    @abstractmethod
    def reference(self, geom: GridGeometry, tris: np.ndarray, overlap: str, row_order: str) -> Grid:
        """The independent numpy build of the same grid (tests compare the two)."""

    @abstractmethod
    def device_arrays(self, grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracer's grid arguments g0, g1, g2 (L is bound after them)."""

    def trace_defines(self, grid) -> dict[str, object]:
        """The tracer program's layout defines (kernels/trace_grid.h `tr_cell_range`)."""
        return {f"LAYOUT_{self.name.upper()}": True}

    def trace_options(self, options, defines: dict[str, object]):
        """The `harness.options.TraceOptions` this layout's tracer runs for `options` and the extra
        program `defines` (effects), or a GridbenchError for what its kernels lack."""
        return options

    def trace_block_bits(self, grid, options) -> np.ndarray | None:
        """Block bits the layout's walk for `options` reads as `mb` without the skip option (uint32
        words, made on the host), or None: the one-level layouts' come from the kernel block_bits."""
        return None

    @abstractmethod
    def memory(self, grid) -> dict[str, int]:
        """Bytes per component (bits, offsets, cells, references) of the arrays the build allocated."""

    @abstractmethod
    def memory_from_counts(
        self,
        geom: GridGeometry,
        nl: int,
        nh: int | None = None,
        non_empty: int | None = None,
        block_words: int = RANK_BLOCK_WORDS,
    ) -> dict[str, int]:
        """`memory` from the counts alone, without a build (tests check it equals `memory`)."""

    @abstractmethod
    def list_ranges(self, grid) -> tuple[np.ndarray, np.ndarray]:
        """(begin, end) in L of every stored list head, empty lists included."""

    @abstractmethod
    def defining_arrays(self, grid) -> tuple[np.ndarray, ...]:
        """The arrays a repeated build must reproduce exactly (L's order inside a list may differ)."""

    @abstractmethod
    def export_arrays(self, grid) -> dict[str, np.ndarray]:
        """The layout's arrays in a grid export (README, "Grid files")."""


class CompressedLayout(Layout):
    name = "compressed"
    array_names = ("D", "O", "H")

    def build(self, state, row_order: str) -> CompressedGrid:
        from harness.grids.build import build_compressed

        return build_compressed(state, row_order)

    def reference(self, geom, tris, overlap, row_order) -> CompressedGrid:
        from harness.grids.reference import build_compressed

        return build_compressed(geom, tris, overlap, row_order)

    def device_arrays(self, grid):
        return grid.D, grid.O, grid.H

    def memory(self, grid):
        return {"bits": grid.D.nbytes, "offsets": grid.O.nbytes, "cells": grid.H.nbytes, "references": grid.L.nbytes}

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS):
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


class UniformLayout(Layout):
    """The two uniform-grid baselines, one build (kernels/build_uniform.cl) and one dataclass."""

    sized_by_cells = True
    array_names = ("cells", "g1_unused", "g2_unused")  # g1, g2: one-word dummies (NO_ARRAY)

    def build(self, state, row_order: str) -> UniformGrid:
        from harness.grids.build import build_uniform

        return build_uniform(state, self.name)

    def reference(self, geom, tris, overlap, row_order) -> UniformGrid:
        from harness.grids.reference import build_uniform

        return build_uniform(geom, tris, self.name, overlap)

    def device_arrays(self, grid):
        return grid.cells, NO_ARRAY, NO_ARRAY

    def memory(self, grid):
        return {"cells": grid.cells.nbytes, "references": grid.L.nbytes}

    def list_ranges(self, grid):
        return grid.ranges()

    def defining_arrays(self, grid):
        return (grid.cells,)

    def export_arrays(self, grid):
        return {"cells": grid.cells, "L": grid.L}


class UncompressedLayout(UniformLayout):
    name = "uncompressed"  # KS09: a (begin, end) pair per cell

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS):
        return {"cells": 2 * U32 * geom.cells, "references": U32 * nl}


class CompactLayout(UniformLayout):
    name = "compact"  # Lagae and Dutré: M + 1 offsets

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS):
        return {"cells": U32 * (geom.cells + 1), "references": U32 * nl}


class RankLayout(Layout):
    name = "rank"
    paper = False
    array_names = ("D", "R", "C")

    def build(self, state, row_order: str) -> RankGrid:
        from harness.grids.build import build_rank

        return build_rank(state)

    def reference(self, geom, tris, overlap, row_order) -> RankGrid:
        from harness.grids.reference import build_rank

        return build_rank(geom, tris, overlap)

    def device_arrays(self, grid):
        return grid.D, grid.R, grid.C

    def trace_defines(self, grid):
        return {**super().trace_defines(grid), "RANK_W": grid.block_words}

    def memory(self, grid):
        return {"bits": grid.D.nbytes, "offsets": grid.R.nbytes, "cells": grid.C.nbytes, "references": grid.L.nbytes}

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS):
        if non_empty is None:
            raise GridbenchError("the rank layout's memory needs the non-empty cell count")
        words = (geom.cells + 31) // 32
        return {
            "bits": U32 * words,
            "offsets": U32 * (-(-words // block_words) + 1),
            "cells": U32 * (non_empty + 1),
            "references": U32 * nl,
        }

    def list_ranges(self, grid):
        return grid.ranges()

    def defining_arrays(self, grid):
        return grid.D, grid.R, grid.C

    def export_arrays(self, grid):
        return {"D": grid.D, "R": grid.R, "C": grid.C, "L": grid.L, "block_words": np.int64(grid.block_words)}


class TwoLevelLayout(Layout):
    """The two-level grid (harness.grids.two_level): a rank-stored top grid at its own density
    `DEFAULT_RHO_TOP`, whatever the one-level grids' rho, and a rank-stored sub-grid per non-empty
    top cell at `DEFAULT_RHO_LEAF`. Its lists are keyed by leaf index."""

    name = "two_level"
    paper = False
    one_level = False
    array_names = ("TD_LD", "TR_LR", "TS_LC")  # each pair one array (`device_arrays`)

    def geometry(self, vertices: np.ndarray, n_triangles: int, rho: float) -> GridGeometry:
        from harness.grids.resolution import grid_geometry
        from harness.grids.two_level import DEFAULT_RHO_TOP

        return grid_geometry(vertices, n_triangles, DEFAULT_RHO_TOP)

    def build(self, state, row_order: str):
        from harness.grids.two_level import DEFAULT_RHO_LEAF
        from harness.grids.two_level_build import build_two_level

        return build_two_level(state, DEFAULT_RHO_LEAF)

    def reference(self, geom, tris, overlap, row_order):
        from harness.grids.two_level import DEFAULT_RHO_LEAF, build_two_level_on

        return build_two_level_on(geom, tris, overlap, DEFAULT_RHO_LEAF)

    def device_arrays(self, grid):
        """(TD, LD), (TR, LR), (TS, LC), each pair one array whose word 0 is where its leaf half
        starts (kernels/walk_two_level.h)."""
        return tuple(
            np.concatenate([np.array([1 + len(top)], np.uint32), top, leaf]).astype(np.uint32)
            for top, leaf in ((grid.TD, grid.LD), (grid.TR, grid.LR), (grid.TS, grid.LC))
        )

    def trace_options(self, options, defines):
        """The DDA walks (dda, robust) one ray per work-item (kernels/walk_two_level.h) or 8 in float8
        lanes (packet 8, kernels/packet_two_level.h, hits and counters bit for bit the one-ray
        walk's), or the slice walk over both levels (kernels/slices_two_level.h, 8 or 16 rays per
        work-item, the bounds cull); primary rays only: no skip option (the slice walk passes empty
        blocks of top cells by its own bits, `trace_block_bits`), no boxed cull, no effects. Without
        a packet named a walk gets the device's, as on the one-level grids (`TraceOptions.on_device`,
        `harness.cl.Tuning.dda_packet`: 8 lanes on PoCL, where the packet measured 1.2-1.8 x the
        one-ray walk, `harness.cl.TUNINGS`)."""
        what = [
            f"skip {options.skip}" if options.skip else "",
            f"cull {options.cull}" if options.cull != "bounds" else "",
            ", ".join(k for k in defines if k.startswith("EFFECT_")),
        ]
        if any(what):
            lacks = "; ".join(w for w in what if w)
            raise GridbenchError(
                "the two_level layout's tracer is the DDA walk (one ray or 8 lanes) or the slice walk, "
                f"without skipping or effects: not {lacks}"
            )
        return options

    def trace_defines(self, grid):
        from harness.grids.two_level import TOP_SKIP_LOG2

        return {**super().trace_defines(grid), "TL_TOP_SKIP": TOP_SKIP_LOG2}

    def trace_block_bits(self, grid, options):
        """The slice walk's top-grid block bits (`two_level.top_block_bits`, blocks of
        2^TOP_SKIP_LOG2 top cells per axis); the one-ray walk reads none."""
        if options.traversal != "slices":
            return None
        from harness.grids.two_level import top_block_bits

        return top_block_bits(grid)

    def memory(self, grid):
        from harness.grids.two_level import two_level_memory

        return two_level_memory(grid)

    def memory_counts(self, grid) -> dict[str, object]:
        return {"leaf_counts": (grid.top_non_empty, grid.leaf_cells, grid.leaf_non_empty)}

    def memory_from_counts(
        self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS, leaf_counts=None
    ) -> dict[str, int]:
        """`leaf_counts` is (non-empty top cells, leaf cells, non-empty leaves)."""
        if leaf_counts is None:
            raise GridbenchError("the two_level layout's memory needs its top and leaf cell counts")
        from harness.grids.two_level import two_level_memory_from_counts

        top_non_empty, leaf_cells, leaf_non_empty = leaf_counts
        return two_level_memory_from_counts(geom, top_non_empty, leaf_cells, leaf_non_empty, nl, block_words)

    def list_ranges(self, grid):
        return grid.LC[:-1], grid.LC[1:]

    def defining_arrays(self, grid):
        return grid.TD, grid.TR, grid.TS, grid.LD, grid.LR, grid.LC

    def export_arrays(self, grid):
        names = ("TD", "TR", "TS", "LD", "LR", "LC", "L")
        return {
            **{n: getattr(grid, n) for n in names},
            "block_words": np.int64(grid.block_words),
            "rho_leaf": np.float64(grid.rho_leaf),
        }


LAYOUT_TYPES: dict[str, Layout] = {
    lay.name: lay for lay in (CompressedLayout(), UncompressedLayout(), CompactLayout(), RankLayout(), TwoLevelLayout())
}


def layout_of(layout) -> Layout:
    """The `Layout` of a layout name or of a grid; a clear error for anything else."""
    name = getattr(layout, "layout", layout)
    if not isinstance(name, str) or name not in LAYOUT_TYPES:
        what = repr(name) if isinstance(name, str) else f"a {type(layout).__name__}"
        raise GridbenchError(f"unknown layout {what}; choose one of {', '.join(LAYOUT_TYPES)}")
    return LAYOUT_TYPES[name]


def export_npz(grid, path: Path) -> None:
    """Write bbox, resolution and the layout's arrays with their dtypes (see README, "Grid files")."""
    g = grid.geometry
    arrays = {
        "lo": g.lo,
        "hi": g.hi,
        "res": np.asarray(g.res, np.int64),
        "layout": np.array(grid.layout),
        "overlap": np.array(grid.overlap),
        **layout_of(grid).export_arrays(grid),
    }
    from harness.outputs import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: savez would append .npz to a name without it
            np.savez(fh, **arrays)

    atomic_write(path, write, "grid export")
