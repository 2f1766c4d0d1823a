"""The two uniform-grid baselines, one dataclass, one build (kernels/build_uniform.cl) and one numpy
reference: "uncompressed" (KS09) stores a (begin, end) pair per cell, "compact" (Lagae and Dutré)
M + 1 offsets; both then L. Their memory follows from M and NL alone.

The device build's stages: compute_offsets (per-cell counts), compute_prefix_sum, insert_indices,
and for the uncompressed layout write_cell_ranges. The device stage imports `harness.grids.stages`
when it runs (see `harness.grids.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from harness.grids.cell_lists import CellLists, lists_from_ranges
from harness.grids.layout import NO_ARRAY, U32, Layout
from harness.grids.overlap import triangle_cell_pairs
from harness.grids.resolution import GridGeometry

if TYPE_CHECKING:
    from harness.grids.stages import BuildState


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
        return lists_from_ranges(nz, begin[nz], end[nz], self.L)


class UniformLayout(Layout):
    """The two uniform-grid baselines, one build (kernels/build_uniform.cl) and one dataclass."""

    sized_by_cells = True
    array_names = ("cells", "g1_unused", "g2_unused")  # g1, g2: one-word dummies (NO_ARRAY)

    def build(self, state, row_order: str) -> UniformGrid:
        return build_uniform_on_device(state, self.name)

    def reference(self, geom, tris, overlap, row_order) -> UniformGrid:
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

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=None):
        return {"cells": 2 * U32 * geom.cells, "references": U32 * nl}


class CompactLayout(UniformLayout):
    name = "compact"  # Lagae and Dutré: M + 1 offsets

    def memory_from_counts(self, geom, nl, nh=None, non_empty=None, block_words=None):
        return {"cells": U32 * (geom.cells + 1), "references": U32 * nl}


LAYOUTS = (UncompressedLayout(), CompactLayout())


def build_uniform(geom: GridGeometry, tris: np.ndarray, layout: str, overlap: str = "exact") -> UniformGrid:
    """The numpy reference: the overlap test's pairs (sorted by cell), their counts and offsets."""
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    counts = np.bincount(cell_ids, minlength=geom.cells)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    L = tri_ids.astype(np.uint32)  # pairs are sorted by cell already
    if layout == "compact":
        return UniformGrid(geom, overlap, layout, offsets, L)
    pairs = np.stack([offsets[:-1], offsets[1:]], axis=1)
    return UniformGrid(geom, overlap, "uncompressed", np.ascontiguousarray(pairs), L)


def build_uniform_on_device(b: BuildState, layout: str) -> UniformGrid:
    """Per-cell counts, their scan into M + 1 offsets and the lists; uncompressed writes them as pairs."""
    from harness.grids.stages import program, tri_wg

    geom, dev = b.geom, b.dev
    prog = program(dev, "build_uniform.cl", b.overlap)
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
