"""The machinery every OpenCL build shares, below the layouts: the mesh upload (`DeviceMesh`), the
build programs and their work-groups, the stage timer and the exact overlap test's cache
(`BuildState`), and the scans and list stages (`BuildState.prefix_sum`, `counts_scan_insert`).

Every launch is recorded under its stage's name in the state's `StageTimes`; those names are the
timing keys everywhere (results, reports, perf). Reference totals above 2^32 - 1 are rejected by
the scan before L is allocated.
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from harness.cl import Device, Kernels, StageTimes
from harness.errors import GridbenchError
from harness.grids.overlap import overlap_eps
from harness.grids.resolution import GridGeometry
from harness.limits import check_references
from harness.scenes.mesh import Mesh

TRI_WG = (
    64  # work-group of the per-triangle and scan kernels on PoCL (it vectorises at >= 8); per device: Tuning.tri_wg
)
# FILLOFFSETS work-group: candidate offsets tested in parallel per round. A GPU wants many; on a
# CPU device PoCL runs the group's work-items one after another, so every item beyond the one
# that finds the fit is wasted work (docs/RESULTS.md, "Tunings").
FILL_SHAPE_CPU = (8, 4)  # (work-items, 64-offset windows per item and round)
FILL_SHAPE_GPU = (64, 16)
PREFIX_RUN_MAX = 8  # kernels/build_compressed.cl: longest first span told apart in a prefix key
CURSOR_SLOTS = 1 << 16  # entries of FILLOFFSETS's prefix-key table
SCAN_PARTS = 4096  # work-items of the chunked scan
MAX_U32 = 2**32 - 1
MASK_POOL_MIN = 1 << 20  # words of the overlap-cache pool (kernels/common.h): at least 4 MB, one
MASK_POOL_MAX = 2**31 - 1  # word per triangle beyond (Fairy Forest needs 0.66), offsets < 2^31


def build_grid_params(geom: GridGeometry) -> np.ndarray:
    """The 12 floats `kernels/common.h` reads as GP_LO, GP_INV, GP_CELL, GP_EPS."""
    return np.concatenate([geom.lo, geom.inv_cell_size, geom.cell_size, overlap_eps(geom)]).astype(np.float32)


class DeviceMesh:
    """A mesh uploaded once, so that repeated builds time the stages and not the upload."""

    def __init__(self, device: Device, mesh: Mesh):
        from harness.experiments.spill import release_pages

        self.device, self.mesh = device, mesh
        self.verts = device.buffer(mesh.vertices.reshape(-1), cl.mem_flags.READ_ONLY)
        self.faces = device.buffer(mesh.faces.reshape(-1), cl.mem_flags.READ_ONLY)
        release_pages(mesh)  # a mapped mesh's pages, copied: they come back from the file if read


def fill_shape(device: Device) -> tuple[int, int]:
    tuning = getattr(device, "tuning", None)
    if tuning is not None:
        return tuple(tuning.fill_shape)
    return FILL_SHAPE_CPU if device.device.type & cl.device_type.CPU else FILL_SHAPE_GPU


def tri_wg(device: Device) -> int:
    """The work-group of the build's data-parallel kernels on this device (harness.cl.Tuning)."""
    return int(getattr(getattr(device, "tuning", None), "tri_wg", TRI_WG))


def program(device: Device, filename: str, overlap: str, **extra) -> Kernels:
    """A build program (kernels/build_*.cl) with the overlap test's and FILLOFFSETS's defines, which
    every build program gets alike (they share kernels/build_stages.h), and `extra` ones."""
    defines: dict[str, object] = {"OVERLAP_EXACT": True} if overlap == "exact" else {}
    wg, windows = fill_shape(device)
    defines.update(FILL_WG=wg, FILL_WINDOWS=windows, PREFIX_RUN_MAX=PREFIX_RUN_MAX, CURSOR_SLOTS=CURSOR_SLOTS, **extra)
    return device.program(filename, defines)


def prefix_sum(dev: Device, times: StageTimes | None, prog: Kernels, data: cl.Buffer, n: int, stage: str) -> int:
    """Inclusive scan of n uint32 in place (kernels/scan.h, in `prog`), timed as `stage`; returns
    the total, which may exceed uint32 (the scan's partial sums are 64-bit). Where the total exceeds
    2^32 - 1 the scanned words have wrapped, and the caller must refuse them."""
    parts = max(1, min(SCAN_PARTS, n))
    chunk = (n + parts - 1) // parts
    partial = dev.buffer(8 * (parts + 1))
    args = (data, np.uint64(n), np.uint64(chunk), np.uint32(parts))
    dev.launch(times, stage, prog.scan_reduce_chunks, parts, tri_wg(dev), *args, partial)
    dev.launch(times, stage, prog.scan_partials, 1, None, partial, np.uint32(parts))
    total = int(dev.read(partial, parts + 1, np.uint64)[-1])
    if total <= MAX_U32:
        dev.launch(times, stage, prog.scan_apply_chunks, parts, tri_wg(dev), *args, partial)
    return total


class OverlapCache:
    """The exact test's per-item cache (kernels/common.h MASK_ARGS): 4 B per work-item and a pool
    for the bits of large triangles, build-time scratch, not part of any grid's memory. The pool
    is not cleared (the first stage writes what later stages read); a triangle that does not fit
    is tested again, so its size changes the time, never the grid."""

    def __init__(self, dev: Device, items: int, overlap: str):
        exact = overlap == "exact"
        self.masks = dev.zeros(items if exact else 1)
        self.pool_words = min(MASK_POOL_MAX, max(MASK_POOL_MIN, items)) if exact else 1
        self.pool = dev.buffer(4 * self.pool_words)
        self.pool_used = dev.zeros(1)

    def args(self) -> tuple:
        """The kernels' trailing MASK_ARGS."""
        return self.masks, self.pool, self.pool_used, np.uint32(self.pool_words)


class BuildState:
    """State of one build: device, uploaded mesh, geometry and the stage timer; a layout's build
    (`harness.grids.layout.Layout.build`) runs its stages on it."""

    def __init__(self, dmesh: DeviceMesh, geom: GridGeometry, overlap: str):
        self.dev, self.dmesh, self.geom, self.overlap = dmesh.device, dmesh, geom, overlap
        self.times = StageTimes()
        self.gp = self.dev.buffer(build_grid_params(geom), cl.mem_flags.READ_ONLY)
        self.res = tuple(np.uint32(m) for m in geom.res)
        self.ntri = np.uint32(dmesh.mesh.n_triangles)
        self.cache = OverlapCache(self.dev, dmesh.mesh.n_triangles, overlap)

    def per_triangle(self, kernel: cl.Kernel, stage: str, *extra) -> None:
        self.dev.launch(
            self.times,
            stage,
            kernel,
            int(self.ntri),
            tri_wg(self.dev),
            self.dmesh.verts,
            self.dmesh.faces,
            self.ntri,
            self.gp,
            *self.res,
            *extra,
            *self.cache.args(),
        )

    def prefix_sum(
        self, prog: Kernels, data: cl.Buffer, n: int, stage: str = "compute_prefix_sum", overflow: str | None = None
    ) -> int:
        """Inclusive scan of n uint32 in place; returns the total (checked against uint32; `overflow`
        is the error for a larger total, by default the one for too many references)."""
        total = prefix_sum(self.dev, self.times, prog, data, n, stage)
        if total > MAX_U32:
            raise GridbenchError(
                f"{self.dmesh.mesh.name}: {total} "
                + (
                    overflow
                    or "triangle references exceed the uint32 index range of L; lower rho or use a smaller scene"
                )
            )
        return total

    def counts_scan_insert(self, prog: Kernels, O: cl.Buffer | tuple, slots: int) -> tuple[cl.Buffer, cl.Buffer, int]:
        """COMPUTEOFFSETS, the inclusive scan and INSERTINDICES over `slots` list heads; O is the
        buffer (or tuple of buffers) the program's SLOT_OF reads."""
        slot_args = O if isinstance(O, tuple) else (O,)
        starts = self.dev.zeros(slots + 1)
        self.per_triangle(prog.compute_offsets, "compute_offsets", *slot_args, starts)
        nl = self.prefix_sum(prog, starts, slots + 1)
        check_references(self.dmesh.mesh.name, nl, self.dev)  # before L: a blow-up is refused, not swapped
        L = self.dev.buffer(4 * nl)
        self.per_triangle(prog.insert_indices, "insert_indices", *slot_args, starts, L)
        return starts, L, nl
