"""The two-level grid's OpenCL build (kernels/build_two_level.cl), stage by stage.

The top level is the rank build on the top geometry (`harness.grids.build.rank_stages`: its stage
names). The leaf level follows in its own timed stages (`LEAF_STAGES`), each launch recorded under
its stage's name; `scan_sub_cells` is the scan of the sub-grids' cell counts and `write_sub_bases`.

The sub-grid resolutions follow `two_level.sub_resolutions` in float32 and every sub-grid's
overlap test is the one of `kernels/common.h` on that sub-grid's geometry, so the arrays equal
`two_level.build_two_level_on` exactly (L's order inside a list aside: atomics).
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from harness.grids import build as grid_build
from harness.grids.build import BuildState, _program, rank_stages, tri_wg
from harness.grids.layouts import RANK_BLOCK_WORDS
from harness.grids.two_level import TwoLevelGrid, density_factors
from harness.limits import check_references

GP_FLOATS = 12  # kernels/grid_params.h: one build parameter block per sub-grid
LEAF_STAGES = (
    "sub_resolutions",
    "scan_sub_cells",
    "gather_top_references",
    "leaf_domain_bits",
    "leaf_count_block_bits",
    "leaf_scan_block_bits",
    "leaf_compute_offsets",
    "leaf_prefix_sum",
    "leaf_insert_indices",
)


class LeafStages:
    """The leaf level's launches over the top references: each work-item is one (triangle, top
    cell) pair, with its own entry in the exact test's cache (`masks`, `pool`)."""

    def __init__(self, b: BuildState, prog, nref: int, refs: tuple, TS: cl.Buffer, sp: cl.Buffer):
        self.b, self.prog, self.nref = b, prog, nref
        self.head = (b.dmesh.verts, refs[1], refs[0], np.uint32(nref), TS, sp)
        exact = b.overlap == "exact"
        self.masks = b.dev.zeros(nref if exact else 1)
        self.pool_words = min(grid_build.MASK_POOL_MAX, max(grid_build.MASK_POOL_MIN, nref)) if exact else 1
        self.pool = b.dev.buffer(4 * self.pool_words)
        self.pool_used = b.dev.zeros(1)

    def launch(self, stage: str, kernel: cl.Kernel, *extra) -> None:
        b = self.b
        tail = (self.masks, self.pool, self.pool_used, np.uint32(self.pool_words))
        b.dev.launch(b.times, stage, kernel, max(1, self.nref), tri_wg(b.dev), *self.head, *extra, *tail)


def build_two_level(b: BuildState, rho_leaf: float, block_words: int = RANK_BLOCK_WORDS) -> TwoLevelGrid:
    """The two-level grid on the device: the rank build on the top geometry, then the leaf stages."""
    dev, geom = b.dev, b.geom
    top = rank_stages(b, block_words)
    prog = _program(dev, "build_two_level.cl", b.overlap, RANK_W=block_words)
    ntop = top.non_empty
    TS, sizes = dev.zeros(2 * ntop), dev.zeros(ntop + 1)
    sp = dev.buffer(4 * GP_FLOATS * ntop)
    a, k = density_factors(geom, rho_leaf)
    dev.launch(
        b.times,
        "sub_resolutions",
        prog.sub_resolutions,
        geom.cells,
        tri_wg(dev),
        b.gp,
        *b.res,
        top.D,
        top.R,
        top.C,
        *(np.float32(x) for x in a),
        np.uint32(k),
        TS,
        sizes,
        sp,
    )
    too_many = f"leaf cells exceed the uint32 leaf index; lower rho_leaf (now {rho_leaf})"
    leaf_cells = b.prefix_sum(prog, sizes, ntop + 1, "scan_sub_cells", overflow=too_many)
    dev.launch(b.times, "scan_sub_cells", prog.write_sub_bases, max(1, ntop), tri_wg(dev), sizes, np.uint32(ntop), TS)
    ref_cell, ref_faces = dev.buffer(4 * top.nl), dev.buffer(12 * top.nl)
    dev.launch(
        b.times,
        "gather_top_references",
        prog.gather_top_references,
        max(1, top.nl),
        tri_wg(dev),
        top.C,
        np.uint32(ntop),
        top.L,
        np.uint32(top.nl),
        b.dmesh.faces,
        ref_cell,
        ref_faces,
    )
    leaves = LeafStages(b, prog, top.nl, (ref_cell, ref_faces), TS, sp)
    lwords = (leaf_cells + 31) // 32
    lblocks = (lwords + block_words - 1) // block_words
    LD = dev.zeros(lwords)
    leaves.launch("leaf_domain_bits", prog.leaf_domain_bits, LD)
    LR = dev.buffer(4 * (lblocks + 1))
    args = (LD, np.uint32(lwords), np.uint32(lblocks), LR)
    dev.launch(b.times, "leaf_count_block_bits", top.prog.count_block_bits, max(1, lblocks), tri_wg(dev), *args)
    leaf_non_empty = b.prefix_sum(prog, LR, lblocks + 1, "leaf_scan_block_bits")
    LC = dev.zeros(leaf_non_empty + 1)
    leaves.launch("leaf_compute_offsets", prog.leaf_compute_offsets, LD, LR, LC)
    nl = b.prefix_sum(prog, LC, leaf_non_empty + 1, "leaf_prefix_sum")
    check_references(b.dmesh.mesh.name, nl, dev)
    L = dev.buffer(4 * nl)
    leaves.launch("leaf_insert_indices", prog.leaf_insert_indices, LD, LR, top.L, LC, L)
    return TwoLevelGrid(
        geom,
        b.overlap,
        float(rho_leaf),
        dev.read(top.D, top.nwords),
        dev.read(top.R, top.nblocks + 1),
        dev.read(TS, 2 * ntop),
        dev.read(LD, lwords),
        dev.read(LR, lblocks + 1),
        dev.read(LC, leaf_non_empty + 1),
        dev.read(L, nl),
        block_words,
    )
