"""`GridTracer`: one mesh and one grid layout on the device, tracing ray buffers.

The kernel (kernels/trace.cl, `trace_closest`) is the same for the three layouts; the program is
compiled with `LAYOUT_<LAYOUT>`, `INTERSECT_<VARIANT>` and `TRAVERSAL_<VARIANT>` defines (plus the
declared effects' defines, see `harness.trace.shading`), so variants are added as new `#elif`
branches of kernels/trace.h without touching the host. Grid arrays are bound as (g0, g1, g2, L):
compressed (D, O, H, L), uncompressed (cells as M x 2 pairs, -, -, L), compact (M + 1 offsets),
rank (D, R, C, L; its block size W is the RANK_W define); the mesh as the flat triangle array
`tris` (`flat_triangles`), which the shading kernels read too; then the tracer's own set-up, the
block bits of empty-space skipping (`mb`) and the slice walk's boxed references (`rb`, cull
"boxes"), each a dummy of a word or two when not compiled in.

`trace` uploads rays, launches one 1D kernel with a fixed work-group size (PoCL vectorises only
work-groups of 8 or more; 64 measured best) under a stable stage name, and reads the hit records.
For dda and robust `trace_closest` is the packet kernel (`packet` = 8 rays per work-item in float8
lanes, hits bit for bit those of the one-ray kernel, which `packet=1` selects), for every
intersection test; traversal `slices` is the 8- or 16-ray slice walk of kernels/trace_slices.h (the same closest
hits up to rounding and shared-edge ties; packets that are not coherent fall back to the one-ray
walk), culling a cell's triangles by their bounds or by boxed references, for every test too.
Equal t resolves to the smaller triangle id on every walk, so hits do not depend on the order of
a cell's references (which the build's atomics leave to chance).
`DeviceRays` keeps rays resident for repeated frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from harness.cl import StageTimes
from harness.errors import GridbenchError
from harness.grids.layouts import CompressedGrid, RankGrid, UniformGrid
from harness.trace import precision
from harness.trace.rays import Hits, Rays

GRID_PARAMS = ("lo", "hi", "inv_cell", "cell")  # 3 float32 each, in this order (trace.cl GP_*)
INTERSECTIONS = ("mt", "watertight", "mt64")  # Moller-Trumbore f32 (the paper), Woop et al. 2013, MT f64
# incremental Amanatides-Woo (the paper), recomputed and monotonic, and the packet's slice walk
# (kernels/trace_slices.h: 8 or 16 coherent rays through the grid slice by slice; beyond the paper)
TRAVERSALS = ("dda", "robust", "slices")
DEFAULT_LOCAL_SIZE = 64
PACKET = 8  # rays per work-item of the packet trace_closest (float8 lanes)
SLICE_PACKETS = (8, 16)  # rays per work-item of the slice walk (float8 or float16 lanes)
# the slice walk's cull of a cell's triangles: their bounds against the slice's box (loads each
# triangle), or boxed references (8 B per reference: the id and its bounds in the cell, a copy of L)
SLICE_CULLS = ("bounds", "boxes")
SKIP_BLOCKS = (0, 2, 4, 8, 16)  # empty-space skipping: block edge in cells (0: off, the paper's walk)
GUARD = 32  # guard words each side of an output buffer (sub-buffers start at 128-byte boundaries)
GUARD_WORD = 0x7FC0DEAD  # a NaN pattern no kernel writes


def flat_triangles(mesh) -> np.ndarray:
    """The triangles as one float32 array of 12 per triangle (v0, v1, v2, each x y z 0), in id order.

    The kernels read a triangle's corners with three aligned float4 loads instead of an index
    gather followed by three vertex gathers (one dependent cache miss fewer per test on large
    meshes) or nine scalar loads (the packet kernel's 8-lane gathers: 6.84 -> 7.36 Mrays/s on the
    buddha stand-in, A/B in one session); the values are the mesh's float32 vertices, so hits are
    bit for bit those of the indexed form. 48 B per triangle, tracer memory, not the paper's grid's."""
    v = np.ascontiguousarray(mesh.vertices, np.float32)
    out = np.zeros((len(mesh.faces), 3, 4), np.float32)
    out[:, :, :3] = v[np.asarray(mesh.faces, np.int64)]
    return out.reshape(-1)


def grid_params(geom) -> np.ndarray:
    return np.concatenate([geom.lo, geom.hi, geom.inv_cell_size, geom.cell_size]).astype(np.float32)


def default_packet(intersect: str, traversal: str) -> int:
    """Rays per work-item of `trace_closest` by default: 8 (float8 lanes) on every walk (every
    intersection test has its lanes: kernels/trace_lanes.h; the robust DDA its own step)."""
    return PACKET if traversal in ("dda", "robust", "slices") else 1


def device_packet(device, intersect: str, traversal: str) -> int:
    """`default_packet` as the device's tuning has it (`harness.cl.Tuning`): the dda walk's packet
    of 8 float8 lanes where it is the fastest (PoCL), one ray per work-item where the runtime
    vectorises across work-items itself (Intel's CPU runtime, GPUs), and the slice walk's width."""
    p = default_packet(intersect, traversal)
    tuning = getattr(device, "tuning", None)
    if tuning is None or p == 1:
        return p
    return tuning.slice_packet if traversal == "slices" else tuning.dda_packet


def trace_defines(layout: str, intersect: str = "mt", traversal: str = "dda", fp64: bool = False,
                  packet: int = 1, skip: int = 0, cull: str = "bounds") -> dict[str, object]:
    """The program's defines; `fp64` (the device has cl_khr_fp64) is required by mt64 and gives the
    watertight test its float64 fallback for edge functions that round to exactly 0; `packet` 8
    compiles a packet `trace_closest` (TR_PACKET: the per-lane DDA for dda and robust, the slice
    walk for slices, 8 or 16; any intersection test), 1 the one-ray-per-item one; `skip` > 0 compiles empty-space skipping over blocks
    of skip^3 cells (TR_SKIP, dda or slices); `cull` "boxes" the slice walk's cull by boxed
    references (TR_REFBOX)."""
    if layout not in ("compressed", "uncompressed", "compact", "rank"):
        raise GridbenchError(f"unknown layout {layout!r} (choose compressed, uncompressed, compact, rank)")
    if intersect not in INTERSECTIONS:
        raise GridbenchError(f"unknown intersection {intersect!r} (choose {', '.join(INTERSECTIONS)})")
    if traversal not in TRAVERSALS:
        raise GridbenchError(f"unknown traversal {traversal!r} (choose {', '.join(TRAVERSALS)})")
    if intersect == "mt64" and not fp64:
        raise GridbenchError("intersection mt64 needs a device with cl_khr_fp64")
    if traversal == "slices" and packet not in SLICE_PACKETS:
        raise GridbenchError(f"traversal slices walks packets of {' or '.join(map(str, SLICE_PACKETS))} rays "
                             f"(got packet {packet})")
    if traversal != "slices" and packet not in (1, PACKET):
        raise GridbenchError(f"packet {packet}: choose 1, or {PACKET} with traversal dda or robust")
    if skip not in SKIP_BLOCKS:
        raise GridbenchError(f"skip {skip}: choose a block edge from {', '.join(map(str, SKIP_BLOCKS))} (0: off)")
    if cull not in SLICE_CULLS:
        raise GridbenchError(f"unknown cull {cull!r} (choose {', '.join(SLICE_CULLS)})")
    if cull != "bounds" and traversal != "slices":
        raise GridbenchError(f"cull {cull!r} is the slice walk's: use traversal slices, not {traversal!r}")
    if skip and traversal == "robust":
        raise GridbenchError(f"skip {skip}: empty-space skipping needs traversal dda or slices, not {traversal!r}")
    d = {f"LAYOUT_{layout.upper()}": True, f"INTERSECT_{intersect.upper()}": True,
         f"TRAVERSAL_{traversal.upper()}": True}
    if fp64 and intersect == "watertight":
        d["TR_FP64"] = True
    if packet > 1:
        d["TR_PACKET"] = packet
    if skip:
        d["TR_SKIP"] = skip.bit_length() - 1
    if cull == "boxes":
        d["TR_REFBOX"] = True
    return d


@dataclass
class DeviceRays:
    n: int
    org: object
    dir: object
    tmin: object
    tmax: object


class GridTracer:
    def __init__(self, device, mesh, grid, *, intersect: str = "mt", traversal: str = "dda",
                 local_size: int | None = None, defines: dict[str, object] | None = None,
                 guard: bool = False, packet: int | None = None, skip: int = 0, cull: str = "bounds",
                 shared: dict | None = None, check_precision: bool = True):
        """`shared`: a dict that tracers of the same mesh and grid pass alike, so that they upload its
        device buffers (triangles, grid arrays, block bits, boxed references) once between them.
        `check_precision`: refuse a float32 test on a scene beyond its measured range (off only for
        that measurement itself, harness.trace.precision)."""
        self.device = device
        self.intersect, self.traversal = intersect, traversal
        self.check_precision = check_precision
        if check_precision:  # float32 tests beyond their measured range are refused
            precision.check_scene(mesh, intersect)
        self.guard = guard  # test aid: outputs get GUARD sentinel words each side (check_guards)
        self.mesh = mesh
        self.grid = grid
        self.layout = grid.layout
        self.local_size = int(local_size or getattr(getattr(device, "tuning", None), "trace_local", DEFAULT_LOCAL_SIZE))
        self.packet = device_packet(device, intersect, traversal) if packet is None else int(packet)
        fp64 = bool(getattr(device, "has_fp64", False))
        self.skip = int(skip)
        self.cull = cull
        self.defines = {**trace_defines(self.layout, intersect, traversal, fp64, self.packet, self.skip, cull),
                        **(defines or {})}
        if isinstance(grid, RankGrid):
            self.defines["RANK_W"] = grid.block_words
        self.program = device.program("trace.cl", self.defines)
        self._kernels: dict[str, object] = {}
        geom = grid.geometry
        self.res = tuple(int(m) for m in geom.res)
        if not isinstance(grid, (CompressedGrid, RankGrid, UniformGrid)):
            raise GridbenchError(f"cannot trace a {type(grid).__name__}")

        def once(key, make):
            if shared is None:
                return make()
            if key not in shared:
                shared[key] = make()
            return shared[key]
        self.tris = once("tris", lambda: device.buffer(flat_triangles(mesh)))
        self.gp = once("gp", lambda: device.buffer(grid_params(geom)))
        self.g = once("g", lambda: tuple(device.buffer(np.ascontiguousarray(a, np.uint32).ravel())
                                         for a in self._grid_arrays(grid)))
        self.L = once("L", lambda: device.buffer(np.ascontiguousarray(grid.L, np.uint32)))
        self.block_bits_seconds, self.block_bits_bytes = 0.0, 0
        self.ref_boxes_seconds, self.ref_boxes_bytes = 0.0, 0
        if self.skip:
            self.mb, self.block_bits_seconds, self.block_bits_bytes = once(f"mb{self.skip}", self._block_bits)
        else:
            self.mb = once("mb0", lambda: device.buffer(np.zeros(1, np.uint32)))
        if cull == "boxes":
            self.rb, self.ref_boxes_seconds, self.ref_boxes_bytes = once("rb", self._ref_boxes)
        else:
            self.rb = once("rb0", lambda: device.buffer(np.zeros(2, np.uint32)))

    @staticmethod
    def _grid_arrays(grid) -> tuple:
        if isinstance(grid, CompressedGrid):
            return grid.D, grid.O, grid.H
        if isinstance(grid, RankGrid):
            return grid.D, grid.R, grid.C
        return grid.cells, np.zeros(1, np.uint32), np.zeros(1, np.uint32)

    def _block_bits(self):
        """The block bitmap of empty-space skipping (kernel block_bits), its device time and size
        (kept in `block_bits_seconds` and `block_bits_bytes`: part of the tracer's set-up, not
        of the paper's grid)."""
        blocks = 1
        for m in self.res:
            blocks *= -(-m // self.skip)
        words = -(-blocks // 32)
        mb = self.device.buffer(4 * words)
        times = StageTimes()
        self.device.launch(times, "block_bits", self.kernel("block_bits"), words, self.local_size,
                           *(np.int32(m) for m in self.res), *self.g, np.uint32(words), mb)
        return mb, times.seconds()["block_bits"], 4 * words

    def _ref_boxes(self):
        """The boxed references of the slice walk's cull "boxes" (kernel ref_boxes: triangle id and
        its bounds in the cell, 8 B per reference of L), device time and size (kept in
        `ref_boxes_seconds` and `ref_boxes_bytes`: part of the tracer's set-up, like block bits)."""
        n = max(len(self.grid.L), 1)
        rb = self.device.buffer(8 * n)
        times = StageTimes()
        self.device.launch(times, "ref_boxes", self.kernel("ref_boxes"), self.res[1] * self.res[2], self.local_size, self.gp,
                           *(np.int32(m) for m in self.res), *self.g, self.L, self.tris, rb)
        return rb, times.seconds()["ref_boxes"], 8 * len(self.grid.L)

    @property
    def kernel_names(self) -> set[str]:
        """Kernels compiled into this tracer's program (effects add theirs only when declared)."""
        prog = self.program.__dict__.get("program", self.program)  # harness.cl.Kernels or a cl.Program
        return set(prog.get_info(cl.program_info.KERNEL_NAMES).split(";"))

    def kernel(self, name: str):
        if name not in self._kernels:
            self._kernels[name] = getattr(self.program, name)
        return self._kernels[name]

    def grid_args(self) -> tuple:
        mx, my, mz = self.res
        return (self.gp, np.int32(mx), np.int32(my), np.int32(mz), *self.g, self.L, self.tris, self.mb, self.rb)

    def upload(self, rays: Rays) -> DeviceRays:
        d = self.device
        return DeviceRays(rays.n, d.buffer(rays.origins.ravel()), d.buffer(rays.directions.ravel()),
                          d.buffer(rays.tmin), d.buffer(rays.tmax))

    def alloc_hits(self, n: int) -> dict[str, object]:
        d = self.device
        words = {"t": n, "prim": n, "u": n, "v": n, "counters": 2 * n}
        if not self.guard:
            return {k: d.buffer(4 * w) for k, w in words.items()}
        out, self._guarded = {}, {}
        for k, w in words.items():
            parent = d.buffer(np.full(w + 2 * GUARD, GUARD_WORD, np.uint32))
            out[k] = parent.get_sub_region(4 * GUARD, 4 * max(w, 1))
            self._guarded[k] = (parent, w)
        return out

    def check_guards(self) -> dict[str, int]:
        """Guard words overwritten per output buffer of the last guarded `trace` (empty: none)."""
        bad = {}
        for k, (parent, w) in getattr(self, "_guarded", {}).items():
            a = self.device.read(parent, w + 2 * GUARD, np.uint32)
            n = int((a[:GUARD] != GUARD_WORD).sum() + (a[GUARD + w:] != GUARD_WORD).sum())
            if n:
                bad[k] = n
        return bad

    def launch_closest(self, rays: DeviceRays, out: dict, times=None, stage: str = "trace_primary"):
        items = (rays.n + self.packet - 1) // self.packet
        return self.device.launch(times, stage, self.kernel("trace_closest"), items, self.local_size,
                                  rays.org, rays.dir, rays.tmin, rays.tmax, np.uint32(rays.n),
                                  *self.grid_args(), out["t"], out["prim"], out["u"], out["v"], out["counters"])

    def read_hits(self, out: dict, n: int) -> Hits:
        d = self.device
        counters = d.read(out["counters"], 2 * n, np.uint32).reshape(-1, 2) if n else np.zeros((0, 2), np.uint32)
        return Hits(d.read(out["t"], n, np.float32), d.read(out["prim"], n, np.int32),
                    d.read(out["u"], n, np.float32), d.read(out["v"], n, np.float32),
                    counters[:, 0].copy(), counters[:, 1].copy())

    def trace(self, rays: Rays | DeviceRays, times=None, stage: str = "trace_primary") -> Hits:
        """Closest hits of the rays, with per-ray counters."""
        if self.check_precision and isinstance(rays, Rays) and self.intersect in precision.FLOAT32_TESTS:
            precision.check_scene(self.mesh, self.intersect, rays.origins)  # far ray origins overflow too
        dr = self.upload(rays) if isinstance(rays, Rays) else rays
        if dr.n == 0:
            z = np.zeros(0, np.float32)
            return Hits(z, np.zeros(0, np.int32), z, z, np.zeros(0, np.uint32), np.zeros(0, np.uint32))
        out = self.alloc_hits(dr.n)
        self.launch_closest(dr, out, times, stage)
        return self.read_hits(out, dr.n)

    def launch_occlusion(self, rays: DeviceRays, occluded, counters, times=None, stage: str = "trace_secondary"):
        """Any-hit walk (compiled only with an effect); occluded[i] = 1 if anything is hit in range."""
        if "trace_occlusion" not in self.kernel_names:
            raise GridbenchError("trace_occlusion exists only in programs compiled with an effect")
        return self.device.launch(times, stage, self.kernel("trace_occlusion"), rays.n, self.local_size,
                                  rays.org, rays.dir, rays.tmin, rays.tmax, np.uint32(rays.n),
                                  *self.grid_args(), occluded, counters)


def build_grid(device, mesh, layout: str, overlap: str = "exact", reference: bool = False, **kw):
    """(grid, device build seconds) from the OpenCL build (harness.grids.build); with `reference`
    the numpy build (tests use it to trace a grid made independently), whose time is None."""
    if not reference:
        from harness.grids.build import build_grid as cl_build
        res = cl_build(device, mesh, layout, overlap=overlap, **kw)
        return res.grid, res.total_seconds
    from harness.grids.reference import build_compressed, build_rank, build_uniform
    from harness.grids.resolution import grid_geometry
    geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    tris = mesh.triangle_vertices()
    if layout == "compressed":
        return build_compressed(geom, tris, overlap), None
    if layout == "rank":
        return build_rank(geom, tris, overlap), None
    return build_uniform(geom, tris, layout, overlap), None
