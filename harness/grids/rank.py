"""The rank layout (a variant, not the paper's): the compressed grid's domain bits without
FILLOFFSETS. The non-empty cells in cell order own the dense indices 0 .. nonEmpty - 1, and the
dense index of cell c is its rank among D's set bits, R[block] + the popcounts before it in its
block (kernels/rank.h), so the dense indices fill 0 .. nonEmpty - 1 exactly and there is no
capacity to grow.

Arrays (uint32): D, R (ceil(words / W) + 1 prefix counts of D's set bits per block of W words),
C (nonEmpty + 1 dense cell starts), L. The device build's stages: compute_domain_bits,
count_block_bits, scan_block_bits, compute_offsets (per dense index), compute_prefix_sum,
insert_indices. The two-level layout stores both its levels this way (`rank_stages`,
`block_prefix_counts`, `rank_index`). The device stages import `harness.grids.stages` when they
run (see `harness.grids.layout`).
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
    import pyopencl as cl

    from harness.cl import Kernels
    from harness.grids.stages import BuildState

RANK_BLOCK_WORDS = 8  # W of kernels/rank.h (RANK_W): 256 cells per prefix count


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
        return set_cells(self.D, self.geometry.cells)

    def dense_index(self, cells: np.ndarray) -> np.ndarray:
        return rank_index(self.D, self.R, cells, self.block_words)

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """(begin, end) per dense cell."""
        return self.C[:-1], self.C[1:]

    def cell_lists(self) -> CellLists:
        """Through the stored R, as the tracer looks cells up (so a wrong R shows here too)."""
        cells = self.occupied_cells()
        k = self.dense_index(cells)
        return lists_from_ranges(cells, self.C[k], self.C[k + 1], self.L)


class RankLayout(Layout):
    name = "rank"
    paper = False
    array_names = ("D", "R", "C")
    list_starts_arg = 2

    def build(self, state, row_order: str) -> RankGrid:
        return build_rank_on_device(state)

    def reference(self, geom, tris, overlap, row_order) -> RankGrid:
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
        block_words = RANK_BLOCK_WORDS if block_words is None else block_words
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


LAYOUT = RankLayout()


def build_rank(
    geom: GridGeometry, tris: np.ndarray, overlap: str = "exact", block_words: int = RANK_BLOCK_WORDS
) -> RankGrid:
    """The numpy reference: dense index = position of the cell among the non-empty cells, found
    here by np.unique rather than by popcounts, so that it checks the kernels' rank."""
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, overlap)
    D = domain_bits(geom.cells, cell_ids)
    cells, dense = np.unique(cell_ids, return_inverse=True)
    counts = np.bincount(dense, minlength=len(cells))
    C = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint32)
    L = tri_ids[np.argsort(dense, kind="stable")].astype(np.uint32)
    return RankGrid(geom, overlap, D, block_prefix_counts(D, block_words), C, L, block_words)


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
    from harness.grids.stages import MAX_U32, program, tri_wg

    geom, dev = b.geom, b.dev
    if geom.cells > MAX_U32:
        raise GridbenchError(f"{b.dmesh.mesh.name}: {geom.cells} cells exceed the uint32 cell ids of the rank layout")
    bits_prog = program(dev, "build_compressed.cl", b.overlap)
    prog = program(dev, "build_rank.cl", b.overlap, RANK_W=block_words)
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


def build_rank_on_device(b: BuildState, block_words: int = RANK_BLOCK_WORDS) -> RankGrid:
    """DOMAINBITS (the compressed build's kernel), a popcount per block of `block_words` D words and
    their scan into the prefix counts R, then the shared COMPUTEOFFSETS, scan and INSERTINDICES over
    nonEmpty dense indices."""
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
