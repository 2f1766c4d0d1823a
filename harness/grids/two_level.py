"""The two-level compressed grid (a variant beyond the paper): its arrays, its numpy build, its
OpenCL build (kernels/build_two_level.cl) and its memory.

A coarse top grid at density `rho_top` over the scene (the paper's geometry, `grid_geometry`);
every non-empty top cell holds a sub-grid over exactly that cell whose resolution comes from the
cell's own triangle count at density `rho_leaf` (Kalojanov, Stich and Slusallek 2011), so cells
are fine where the surface is and coarse where it is not. Both levels are stored as the rank
layout (`harness.grids.rank`): a bit per cell and per-block prefix counts, so that
only non-empty cells own a stored entry.

Arrays (uint32; invariants in docs/ARCHITECTURE.md, section 2):
- `TD`, `TR`: the top grid's domain bits and rank counts (W = `block_words`).
- `TS`: two words per non-empty top cell, in rank order: the first leaf cell of its sub-grid in
  the leaf index space, and its resolution packed as `mx | my << 10 | mz << 20`.
- `LD`, `LR`: domain bits and rank counts over the leaf index space, the sub-grids' cells one
  after another (cell `x + mx * (y + my * z)` of top cell `k` is leaf `TS[2k] + that`).
- `LC`: `nonEmptyLeaf + 1` starts; non-empty leaf `j` (by rank) owns `L[LC[j] .. LC[j + 1])`.
- `L`: triangle ids.

A sub-grid's box is its top cell's, `lo + c * cell` and `lo + (c + 1) * cell` in float32, so
neighbouring sub-grids share their faces exactly; its cells' triangles come from the same overlap
test as every layout (`harness.grids.overlap`) against the sub-grid's geometry, restricted to the
triangles of its top cell.

The OpenCL build's top level is the rank build on the top geometry (`harness.grids.rank.rank_stages`:
its stage names). The leaf level follows in its own timed stages (`LEAF_STAGES`), each launch
recorded under its stage's name; `scan_sub_cells` is the scan of the sub-grids' cell counts and
`write_sub_bases`. The sub-grid resolutions follow `sub_resolutions` in float32 and every
sub-grid's overlap test is the one of `kernels/common.h` on that sub-grid's geometry, so the arrays
equal `build_two_level_on` exactly (L's order inside a list aside: atomics). The device stages
import `harness.grids.stages` when they run (see `harness.grids.layout`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from harness.errors import GridbenchError
from harness.grids.bits import domain_bits
from harness.grids.cell_lists import CellLists
from harness.grids.layout import U32, Layout
from harness.grids.overlap import triangle_cell_pairs
from harness.grids.rank import RANK_BLOCK_WORDS, block_prefix_counts, rank_index, rank_stages
from harness.grids.resolution import MAX_CELLS, GridGeometry, grid_geometry

if TYPE_CHECKING:
    import pyopencl as cl

    from harness.grids.stages import BuildState

RES_BITS = 10  # bits per axis of a packed sub-grid resolution
MAX_SUB_RES = (1 << RES_BITS) - 1
DEFAULT_RHO_TOP = 0.5
DEFAULT_RHO_LEAF = 4.0
# log2 of the edge, in top cells, of the blocks whose bits the slice walk checks before a layer of
# top slices (kernels/slices_two_level.h, TL_TOP_SKIP): blocks of 2 measured best (docs/RESULTS.md)
TOP_SKIP_LOG2 = 1
FLAT_FRACTION = 1e-3  # a top cell thinner than this share of its widest side is flat on that axis


def pack_res(res: np.ndarray) -> np.ndarray:
    res = np.asarray(res, np.int64).reshape(-1, 3)
    return (res[:, 0] | (res[:, 1] << RES_BITS) | (res[:, 2] << (2 * RES_BITS))).astype(np.uint32)


def unpack_res(packed: np.ndarray) -> np.ndarray:
    p = np.asarray(packed, np.int64)
    return np.stack([p & MAX_SUB_RES, (p >> RES_BITS) & MAX_SUB_RES, p >> (2 * RES_BITS)], axis=-1)


def sub_geometry(top: GridGeometry, coords: np.ndarray, res) -> GridGeometry:
    """The sub-grid of top cell `coords`: the cell's box in float32, resolution `res`."""
    c = np.asarray(coords, np.float32)
    cs = top.cell_size
    lo = (top.lo + c * cs).astype(np.float32)
    hi = (top.lo + (c + np.float32(1)) * cs).astype(np.float32)
    mx, my, mz = (int(m) for m in res)
    return GridGeometry(lo, hi, (mx, my, mz))


def density_factors(top: GridGeometry, rho_leaf: float) -> tuple[np.ndarray, int]:
    """(a, k): a sub-grid of n triangles gets, on each live axis i, the largest m with m^k <= a_i * n.

    That is the paper's `M_i = floor(S_i * (rho n / V_k) ** (1 / k))` over a top cell's box, with
    `a_i = rho * S_i^k / V_k` in float32, so that the device and numpy compare the same float32
    numbers and agree exactly. An axis whose top cell is under FLAT_FRACTION of the widest is
    flat (a flat scene's padding): it gets one cell and the density is taken over the other `k`
    axes, as `grid_resolution` does for a zero extent, instead of thousands of cells per axis."""
    if not rho_leaf > 0 or not np.isfinite(rho_leaf):
        raise GridbenchError(f"rho_leaf must be a positive finite number, got {rho_leaf}")
    size = top.cell_size.astype(np.float64)
    live = size >= FLAT_FRACTION * size.max()
    k = int(live.sum())
    a = np.where(live, rho_leaf * size**k / np.prod(size[live]), 0.0)
    return a.astype(np.float32), k


def sub_resolutions(counts: np.ndarray, a: np.ndarray, k: int) -> np.ndarray:
    """(K, 3) int64 resolutions of sub-grids holding `counts` triangles, at most MAX_SUB_RES per axis."""
    p = a[None, :] * np.asarray(counts, np.float32)[:, None]  # float32 products, as the kernel forms them
    m = np.clip(np.floor(p.astype(np.float64) ** (1.0 / k)), 1, MAX_SUB_RES).astype(np.int64)
    for _ in range(2):  # the float64 root may be one off either way: settle on the float32 comparison
        m = np.where((m < MAX_SUB_RES) & (((m + 1) ** k).astype(np.float32) <= p), m + 1, m)
        m = np.where((m > 1) & ((m**k).astype(np.float32) > p), m - 1, m)
    return np.where(a[None, :] > 0, m, 1)


@dataclass(frozen=True, eq=False)
class TwoLevelGrid:
    geometry: GridGeometry  # the top grid's
    overlap: str
    rho_leaf: float
    TD: np.ndarray
    TR: np.ndarray
    TS: np.ndarray
    LD: np.ndarray
    LR: np.ndarray
    LC: np.ndarray
    L: np.ndarray
    block_words: int = RANK_BLOCK_WORDS
    layout: str = field(default="two_level", init=False)

    @property
    def nl(self) -> int:
        return len(self.L)

    @property
    def top_non_empty(self) -> int:
        return len(self.TS) // 2

    @property
    def leaf_cells(self) -> int:
        """Cells of all sub-grids together (the leaf index space)."""
        return int(self.TS[-2]) + int(np.prod(unpack_res(self.TS[-1]))) if len(self.TS) else 0

    @property
    def leaf_non_empty(self) -> int:
        return len(self.LC) - 1

    def top_cells(self) -> np.ndarray:
        """Ids of the non-empty top cells, ascending (the order of their descriptors)."""
        bits = np.unpackbits(self.TD.view(np.uint8), bitorder="little")[: self.geometry.cells]
        return np.flatnonzero(bits).astype(np.int64)

    def sub_grids(self) -> list[tuple[int, int, GridGeometry]]:
        """(top cell id, first leaf, geometry) per non-empty top cell, read through TD, TR and TS."""
        cells = self.top_cells()
        k = rank_index(self.TD, self.TR, cells, self.block_words)
        base, res = self.TS[0::2][k], unpack_res(self.TS[1::2][k])
        mx, my, _ = self.geometry.res
        coords = np.stack([cells % mx, (cells // mx) % my, cells // (mx * my)], axis=1)
        return [
            (int(c), int(b), sub_geometry(self.geometry, xyz, r))
            for c, b, xyz, r in zip(cells, base, coords, res, strict=True)
        ]

    def leaf_index(self, points: np.ndarray) -> np.ndarray:
        """(N,) int64 leaf index of each float32 point inside the top grid's box, -1 in an empty top
        cell: the top cell, its descriptor by rank, then the cell of its sub-grid, all in float32."""
        top = self.geometry
        coords = top.cell_coords(points)
        cells = top.cell_index(coords)
        bits = np.unpackbits(self.TD.view(np.uint8), bitorder="little")[: top.cells]
        full = bits[cells].astype(bool)
        out = np.full(len(cells), -1, np.int64)
        if not full.any():
            return out
        k = rank_index(self.TD, self.TR, cells[full], self.block_words)
        base, res = self.TS[0::2][k].astype(np.int64), unpack_res(self.TS[1::2][k])
        c = coords[full].astype(np.float32)
        lo = (top.lo + c * top.cell_size).astype(np.float32)
        hi = (top.lo + (c + np.float32(1)) * top.cell_size).astype(np.float32)
        inv = (res.astype(np.float32) / (hi - lo)).astype(np.float32)
        f = np.floor((np.asarray(points, np.float32)[full] - lo) * inv)
        sub = np.clip(f, 0, res - 1).astype(np.int64)
        out[full] = base + sub[:, 0] + res[:, 0] * (sub[:, 1] + res[:, 1] * sub[:, 2])
        return out

    def cell_lists(self) -> CellLists:
        """The layouts' canonical lists (`harness.grids.cell_lists.CellLists`), keyed by leaf index."""
        return self.leaf_lists()

    def leaf_lists(self) -> CellLists:
        """Every non-empty leaf's triangles keyed by leaf index, read through LD, LR and LC."""
        bits = np.unpackbits(self.LD.view(np.uint8), bitorder="little")[: self.leaf_cells]
        leaves = np.flatnonzero(bits).astype(np.int64)
        j = rank_index(self.LD, self.LR, leaves, self.block_words)
        begin, end = self.LC[j].astype(np.int64), self.LC[j + 1].astype(np.int64)
        counts = end - begin
        pos = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(begin, counts)
        return CellLists.from_pairs(self.L[pos].astype(np.int64), np.repeat(leaves, counts))


def build_two_level(
    mesh_vertices: np.ndarray,
    tris: np.ndarray,
    overlap: str = "exact",
    rho_top: float = DEFAULT_RHO_TOP,
    rho_leaf: float = DEFAULT_RHO_LEAF,
    block_words: int = RANK_BLOCK_WORDS,
) -> TwoLevelGrid:
    """The numpy reference build: top overlap, one sub-grid per non-empty top cell, leaf overlap."""
    top = grid_geometry(mesh_vertices, len(tris), rho_top)
    return build_two_level_on(top, tris, overlap, rho_leaf, block_words)


def build_two_level_on(
    top: GridGeometry, tris: np.ndarray, overlap: str, rho_leaf: float, block_words: int = RANK_BLOCK_WORDS
) -> TwoLevelGrid:
    tri_ids, cell_ids = triangle_cell_pairs(top, tris, overlap)  # sorted by cell, then triangle
    cells, first = np.unique(cell_ids, return_index=True)
    bounds = np.append(first, len(cell_ids))
    mx, my, _ = top.res
    res = sub_resolutions(np.diff(bounds), *density_factors(top, rho_leaf))
    sizes = res.prod(axis=1)
    base = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    total = int(sizes.sum())
    if total > MAX_CELLS:
        raise GridbenchError(
            f"the two-level grid would have {total} leaf cells, over the uint32 limit "
            f"{MAX_CELLS}; lower rho_leaf (now {rho_leaf})"
        )
    leaf_tris, leaf_ids = [], []
    for i, c in enumerate(cells):
        coords = np.array([c % mx, (c // mx) % my, c // (mx * my)])
        sub = sub_geometry(top, coords, res[i])
        ids = tri_ids[bounds[i] : bounds[i + 1]]
        t, local = triangle_cell_pairs(sub, tris[ids], overlap)
        leaf_tris.append(ids[t])
        leaf_ids.append(base[i] + local)
    lt = np.concatenate(leaf_tris) if leaf_tris else np.zeros(0, np.int64)
    lc = np.concatenate(leaf_ids) if leaf_ids else np.zeros(0, np.int64)
    TD = domain_bits(top.cells, cells)
    TS = np.stack([base.astype(np.uint32), pack_res(res)], axis=1).ravel() if len(cells) else np.zeros(0, np.uint32)
    LD = domain_bits(total, lc)
    leaves, dense = np.unique(lc, return_inverse=True)
    LC = np.concatenate([[0], np.cumsum(np.bincount(dense, minlength=len(leaves)))]).astype(np.uint32)
    L = lt[np.argsort(dense, kind="stable")].astype(np.uint32)
    return TwoLevelGrid(
        top,
        overlap,
        float(rho_leaf),
        TD,
        block_prefix_counts(TD, block_words),
        TS.astype(np.uint32),
        LD,
        block_prefix_counts(LD, block_words),
        LC,
        L,
        block_words,
    )


def top_block_bits(grid: TwoLevelGrid, log2_edge: int = TOP_SKIP_LOG2) -> np.ndarray:
    """One bit per block of 2^log2_edge top cells per axis (blocks x fastest, then y, z; partial
    blocks at the far faces), set iff a top cell of the block is non-empty (TD), in uint32 words,
    bits past the last block 0: the order of the one-level block bits (kernels/skip.h)."""
    mx, my, mz = (int(m) for m in grid.geometry.res)
    cells = np.unpackbits(grid.TD.view(np.uint8), bitorder="little")[: mx * my * mz].astype(bool)
    b = 1 << log2_edge
    nx, ny, nz = -(-mx // b), -(-my // b), -(-mz // b)
    padded = np.zeros((nz * b, ny * b, nx * b), bool)
    padded[:mz, :my, :mx] = cells.reshape(mz, my, mx)
    blocks = padded.reshape(nz, b, ny, b, nx, b).any(axis=(1, 3, 5)).ravel()
    bits = np.concatenate([blocks, np.zeros(-len(blocks) % 32, bool)])
    return np.packbits(bits, bitorder="little").view("<u4").astype(np.uint32)


def two_level_memory(grid: TwoLevelGrid) -> dict[str, int]:
    """Bytes by component: bits (TD, LD), offsets (the rank counts TR, LR), cells (TS, LC), references."""
    return {
        "bits": grid.TD.nbytes + grid.LD.nbytes,
        "offsets": grid.TR.nbytes + grid.LR.nbytes,
        "cells": grid.TS.nbytes + grid.LC.nbytes,
        "references": grid.L.nbytes,
    }


def two_level_memory_from_counts(
    top: GridGeometry,
    top_non_empty: int,
    leaf_cells: int,
    leaf_non_empty: int,
    nl: int,
    block_words: int = RANK_BLOCK_WORDS,
) -> dict[str, int]:
    """`two_level_memory` from the counts alone."""
    tw, lw = (top.cells + 31) // 32, (leaf_cells + 31) // 32
    return {
        "bits": U32 * (tw + lw),
        "offsets": U32 * (-(-tw // block_words) + 1 + -(-lw // block_words) + 1),
        "cells": U32 * (2 * top_non_empty + leaf_non_empty + 1),
        "references": U32 * nl,
    }


class TwoLevelLayout(Layout):
    """A rank-stored top grid at its own density `DEFAULT_RHO_TOP`, whatever the one-level grids'
    rho, and a rank-stored sub-grid per non-empty top cell at `DEFAULT_RHO_LEAF`. Its lists are
    keyed by leaf index."""

    name = "two_level"
    paper = False
    array_names = ("TD_LD", "TR_LR", "TS_LC")  # each pair one array (`device_arrays`)
    one_level = False

    def geometry(self, vertices: np.ndarray, n_triangles: int, rho: float) -> GridGeometry:
        return grid_geometry(vertices, n_triangles, DEFAULT_RHO_TOP)

    def build(self, state, row_order: str):
        return build_two_level_on_device(state, DEFAULT_RHO_LEAF)

    def reference(self, geom, tris, overlap, row_order):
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
        `harness.cl.Tuning.dda_packet`: 8 lanes on PoCL, `harness.cl.TUNINGS`)."""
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
        return {**super().trace_defines(grid), "TL_TOP_SKIP": TOP_SKIP_LOG2}

    def trace_block_bits(self, grid, options):
        """The slice walk's top-grid block bits (`top_block_bits`, blocks of
        2^TOP_SKIP_LOG2 top cells per axis); the one-ray walk reads none."""
        if options.traversal != "slices":
            return None
        return top_block_bits(grid)

    def memory(self, grid):
        return two_level_memory(grid)

    def memory_counts(self, grid) -> dict[str, object]:
        return {"leaf_counts": (grid.top_non_empty, grid.leaf_cells, grid.leaf_non_empty)}

    def memory_from_counts(
        self, geom, nl, nh=None, non_empty=None, block_words=RANK_BLOCK_WORDS, leaf_counts=None
    ) -> dict[str, int]:
        """`leaf_counts` is (non-empty top cells, leaf cells, non-empty leaves)."""
        if leaf_counts is None:
            raise GridbenchError("the two_level layout's memory needs its top and leaf cell counts")
        top_non_empty, leaf_cells, leaf_non_empty = leaf_counts
        block_words = RANK_BLOCK_WORDS if block_words is None else block_words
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


LAYOUT = TwoLevelLayout()


# -- the OpenCL build ------------------------------------------------------------------------------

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
        from harness.grids.stages import OverlapCache

        self.b, self.prog, self.nref = b, prog, nref
        self.head = (b.dmesh.verts, refs[1], refs[0], np.uint32(nref), TS, sp)
        self.cache = OverlapCache(b.dev, nref, b.overlap)

    def launch(self, stage: str, kernel: cl.Kernel, *extra) -> None:
        from harness.grids.stages import tri_wg

        b = self.b
        b.dev.launch(b.times, stage, kernel, max(1, self.nref), tri_wg(b.dev), *self.head, *extra, *self.cache.args())


def build_two_level_on_device(b: BuildState, rho_leaf: float, block_words: int = RANK_BLOCK_WORDS) -> TwoLevelGrid:
    """The two-level grid on the device: the rank build on the top geometry, then the leaf stages."""
    from harness.grids.stages import program, tri_wg
    from harness.limits import check_references

    dev, geom = b.dev, b.geom
    top = rank_stages(b, block_words)
    prog = program(dev, "build_two_level.cl", b.overlap, RANK_W=block_words)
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
