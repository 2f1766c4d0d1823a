"""`GridTracer`: one mesh and one grid layout on the device, tracing ray buffers.

The kernel (kernels/trace.cl, `trace_closest`) is the same for every layout; the program is
compiled with the layout's defines (`harness.grids.layout.Layout.trace_defines`: `LAYOUT_<LAYOUT>`,
and the rank layout's block size `RANK_W`), those of its `harness.options.TraceOptions`
(`INTERSECT_<TEST>`, `TRAVERSAL_<WALK>`, packet, skipping, cull) and the declared effects' (see
`harness.trace.shading`), so variants are added as new `#elif` branches of kernels/trace.cl (one
header per walk) without touching the host. Grid arrays are bound as (g0, g1, g2, L), the layout's
`device_arrays`: compressed (D, O, H, L), uncompressed (cells as M x 2 pairs, -, -, L), compact
(M + 1 offsets), rank (D, R, C, L), two_level (TD + LD, TR + LR, TS + LC, L: each pair one array, word
0 the offset of its leaf half; `Layout.trace_options` makes its walk the DDA walk, one ray per
work-item, kernels/walk_two_level.h, or 8 in float8 lanes, kernels/packet_two_level.h, or the slice
walk over both levels, kernels/slices_two_level.h, and refuses skipping, the boxes cull and effects,
which its programs lack); the mesh as the flat triangle array `tris` (`triangle_buffer`), which the
shading kernels read too; then the tracer's own
set-up, the block bits of empty-space skipping (`mb`; for the two-level slice walk its top grid's,
made on the host by `Layout.trace_block_bits`) and the slice walk's boxed references (`rb`, cull
"boxes"), each a dummy of a word or two when not compiled in.

`trace` uploads rays, launches one 1D kernel with a fixed work-group size (PoCL vectorises only
work-groups of 8 or more; 64 measured best) under a stable stage name, and reads the hit records.
For dda and robust `trace_closest` is the packet kernel (`packet` = 8 rays per work-item in float8
lanes, hits and counters bit for bit those of the one-ray kernel, which `packet=1` selects;
kernels/packet_dda.h, on the two-level grid kernels/packet_two_level.h), for every intersection
test; traversal `slices` is the 8- or 16-ray slice walk of kernels/slices.h (the same closest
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
from harness.grids.layouts import layout_of
from harness.grids.runs import id_bits, run_lists_on_device
from harness.options import TraceOptions
from harness.trace import precision
from harness.trace.rays import Hits, Rays

GRID_PARAMS = ("lo", "hi", "inv_cell", "cell")  # 3 float32 each, in this order (trace.cl GP_*)
DEFAULT_LOCAL_SIZE = 64
COUNTER_WORDS = 4  # per ray: cells, tests, leaf cells, entries read (kernels/hit_record.h TR_COUNTER_WORDS)
GUARD = 32  # guard words each side of an output buffer (sub-buffers start at 128-byte boundaries)
GUARD_WORD = 0x7FC0DEAD  # a NaN pattern no kernel writes


TRIANGLE_CHUNK = 1 << 18  # triangles per chunk of an upload (`triangle_buffer`)


def flat_triangles(mesh, start: int = 0, stop: int | None = None) -> np.ndarray:
    """Triangles [start, stop) as one float32 array of 12 per triangle (v0, v1, v2, each x y z 0), in id order.

    The kernels read a triangle's corners with three aligned float4 loads instead of an index
    gather followed by three vertex gathers (one dependent cache miss fewer per test on large
    meshes) or nine scalar loads (the packet kernel's 8-lane gathers; docs/RESULTS.md); the values
    are the mesh's float32 vertices, so hits are
    bit for bit those of the indexed form. 48 B per triangle, tracer memory, not the paper's grid's."""
    v = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces)[start:stop]
    out = np.zeros((len(faces), 3, 4), np.float32)
    out[:, :, :3] = v[np.asarray(faces, np.int64)]
    return out.reshape(-1)


def indexed_triangles(mesh) -> np.ndarray:
    """The mesh's own arrays as one float32 buffer (kernels/trace_grid.h, TR_INDEXED): word 0 the
    offset of the vertex array, the 3 vertex ids of each triangle from word 1 (uint32 bits), then
    x y z per vertex. 12 B per triangle and 12 B per vertex, the paper's scene memory, and the same
    corner values as `flat_triangles`, so hits are bit for bit the same."""
    return np.concatenate([a.view(np.uint32) for _, a in _indexed_chunks(mesh, len(mesh.faces))]).view(np.float32)


def _indexed_chunks(mesh, step: int):
    """(byte offset, uint32 or float32 array) pieces of `indexed_triangles`, `step` triangles or
    vertices at a time."""
    faces, v = np.asarray(mesh.faces), np.asarray(mesh.vertices)
    yield 0, np.array([1 + 3 * len(faces)], np.uint32)
    for a in range(0, len(faces), step):
        yield 4 * (1 + 3 * a), np.ascontiguousarray(faces[a : a + step], np.uint32).reshape(-1)
    base = 4 * (1 + 3 * len(faces))
    for a in range(0, len(v), step):
        yield base + 12 * a, np.ascontiguousarray(v[a : a + step], np.float32).reshape(-1)


def triangle_buffer(device, mesh, form: str):
    """The triangles in `form` ("flat": `flat_triangles`, "indexed": `indexed_triangles`) on the
    device, made and copied TRIANGLE_CHUNK triangles at a time: a scan's 48 B per triangle of flat
    triangles are not first built whole on the host (with the gather's 36 B of scratch) beside
    the device's copy."""
    from harness.experiments.spill import release_pages

    n, step = len(mesh.faces), TRIANGLE_CHUNK

    def released(chunks):  # a mapped mesh's pages go after each chunk's copy, not at the end
        for chunk in chunks:
            yield chunk
            release_pages(mesh)

    if form == "indexed":
        nbytes = 4 * (1 + 3 * n) + 12 * len(mesh.vertices)
        return device.buffer_from_chunks(nbytes, released(_indexed_chunks(mesh, step)))
    chunks = ((48 * a, flat_triangles(mesh, a, a + step)) for a in range(0, n, step))
    return device.buffer_from_chunks(48 * n, released(chunks))


GRID_CHUNK_WORDS = 1 << 20  # words per chunk of a grid array's upload (`word_buffer`)


def word_buffer(device, array):
    """A grid array on the device as uint32 words, copied GRID_CHUNK_WORDS at a time; the pages of
    a memory-mapped array (a spilled grid, harness.experiments.spill) are dropped after each
    chunk, so the upload holds the device's copy and one chunk, not a second copy of the array."""
    from harness.experiments.spill import release_array

    a = np.asarray(array).reshape(-1)
    step = GRID_CHUNK_WORDS
    if not len(a):
        return device.buffer(np.zeros(1, np.uint32))  # a bound dummy word, as an empty array's upload was

    def chunks():
        for i in range(0, len(a), step):
            yield 4 * i, np.ascontiguousarray(a[i : i + step], np.uint32)
            release_array(array)

    return device.buffer_from_chunks(4 * len(a), chunks())


def tracer_grid_params(geom) -> np.ndarray:
    """The 12 floats kernels/trace.cl reads as GP_LO, GP_HI, GP_INV, GP_CELL (`GRID_PARAMS`); the
    build's are `harness.grids.stages.build_grid_params`."""
    return np.concatenate([geom.lo, geom.hi, geom.inv_cell_size, geom.cell_size]).astype(np.float32)


@dataclass
class DeviceRays:
    n: int
    org: object
    dir: object
    tmin: object
    tmax: object


class GridTracer:
    def __init__(
        self,
        device,
        mesh,
        grid,
        options: TraceOptions | None = None,
        *,
        local_size: int | None = None,
        defines: dict[str, object] | None = None,
        guard: bool = False,
        shared: dict | None = None,
        check_precision: bool = True,
    ):
        """`options`: the intersection test, walk, packet, skipping and cull (`TraceOptions()`: the
        paper's mt and DDA, the device's packet). `shared`: a dict that tracers of the same mesh and
        grid pass alike, so that they upload its device buffers (triangles, grid arrays, block bits,
        boxed references) once between them. `check_precision`: refuse a float32 test on a scene
        beyond its measured range (off only for that measurement itself, harness.trace.precision)."""
        self.device = device
        options = options or TraceOptions()
        self.check_precision = check_precision
        if check_precision:  # float32 tests beyond their measured range are refused
            precision.check_scene(mesh, options.intersect)
        self.options = layout_of(grid).trace_options(options, defines or {}).on_device(device)
        self.guard = guard  # test aid: outputs get GUARD sentinel words each side (check_guards)
        self.mesh = mesh
        self.grid = grid
        layout = layout_of(grid)
        self.layout = grid.layout
        tuning = getattr(device, "tuning", None)  # a harness.cl.Device has one, a test's stand-in may not
        self.local_size = int(local_size or (DEFAULT_LOCAL_SIZE if tuning is None else tuning.trace_local))
        fp64 = bool(getattr(device, "has_fp64", False))
        runs = self.options.lists == "runs"
        if runs and layout.list_starts_arg is None:
            raise GridbenchError(f"lists 'runs': the {grid.layout} layout has no run lists (compressed or rank)")
        bits = {"TR_ID_BITS": id_bits(mesh.n_triangles)} if runs else {}
        self.defines = {**layout.trace_defines(grid), **self.options.defines(fp64), **bits, **(defines or {})}
        self.program = device.program("trace.cl", self.defines)
        self._kernels: dict[str, object] = {}
        geom = grid.geometry
        self.res = tuple(int(m) for m in geom.res)

        def once(key, make):
            if shared is None:
                return make()
            if key not in shared:
                shared[key] = make()
            return shared[key]

        form = self.options.triangles
        self.tris = once(f"tris_{form}", lambda: triangle_buffer(device, mesh, form))  # tests patch the name
        self.gp = once("gp", lambda: device.buffer(tracer_grid_params(geom)))
        self.g = once("g", lambda: tuple(word_buffer(device, a) for a in layout.device_arrays(grid)))
        self.L = once("L", lambda: word_buffer(device, grid.L))
        plain = self.g  # the plain lists' arrays, over which the binned references are made
        self.run_lists_seconds: dict[str, float] = {}
        if runs:  # the walks read word starts and run words in place of the list starts and L
            arg = layout.list_starts_arg
            assert arg is not None  # refused above
            made = once("runs", lambda: self._run_lists(arg, bits["TR_ID_BITS"]))
            g = list(self.g)
            g[arg] = made.starts
            self.g, self.L, self.run_lists_seconds = tuple(g), made.words, made.seconds
        self.block_bits_seconds, self.block_bits_bytes = 0.0, 0
        self.ref_boxes_seconds, self.ref_boxes_bytes = 0.0, 0
        skip = self.options.skip
        host_bits = layout.trace_block_bits(grid, self.options)  # the two-level slice walk's, from TD
        if skip:
            self.mb, self.block_bits_seconds, self.block_bits_bytes = once(f"mb{skip}", self._block_bits)
        elif host_bits is not None:
            self.mb, self.block_bits_bytes = once("mb_host", lambda: device.buffer(host_bits)), host_bits.nbytes
        else:
            self.mb = once("mb0", lambda: device.buffer(np.zeros(1, np.uint32)))
        if self.options.cull == "boxes":
            self.rb, self.ref_boxes_seconds, self.ref_boxes_bytes = once("rb", self._ref_boxes)
        elif self.options.cull == "bins":
            key = "rbins_runs" if runs else "rbins"
            self.rb, self.ref_boxes_seconds, self.ref_boxes_bytes = once(key, lambda: self._ref_bins(plain))
        else:
            self.rb = once("rb0", lambda: device.buffer(np.zeros(2, np.uint32)))

    def _run_lists(self, arg: int, bits: int):
        """The grid's lists as run words, made on the device from the plain ones and the list
        starts, grid argument `arg` (`harness.grids.runs.run_lists_on_device`: timed stages, kept
        in `run_lists_seconds`)."""
        heads = len(layout_of(self.grid).device_arrays(self.grid)[arg]) - 1
        return run_lists_on_device(self.device, self.g[arg], heads, self.L, bits)

    def _block_bits(self):
        """The block bitmap of empty-space skipping (kernel block_bits), its device time and size
        (kept in `block_bits_seconds` and `block_bits_bytes`: part of the tracer's set-up, not
        of the paper's grid)."""
        blocks = 1
        for m in self.res:
            blocks *= -(-m // self.options.skip)
        words = -(-blocks // 32)
        mb = self.device.buffer(4 * words)
        times = StageTimes()
        self.device.launch(
            times,
            "block_bits",
            self.kernel("block_bits"),
            words,
            self.local_size,
            *(np.int32(m) for m in self.res),
            *self.g,
            np.uint32(words),
            mb,
        )
        return mb, times.seconds()["block_bits"], 4 * words

    def _ref_boxes(self):
        """The boxed references of the slice walk's cull "boxes" (kernel ref_boxes: triangle id and
        its bounds in the cell, 8 B per reference of L), device time and size (kept in
        `ref_boxes_seconds` and `ref_boxes_bytes`: part of the tracer's set-up, like block bits)."""
        n = max(len(self.grid.L), 1)
        rb = self.device.buffer(8 * n)
        times = StageTimes()
        self.device.launch(
            times,
            "ref_boxes",
            self.kernel("ref_boxes"),
            self.res[1] * self.res[2],
            self.local_size,
            self.gp,
            *(np.int32(m) for m in self.res),
            *self.g,
            self.L,
            self.tris,
            rb,
        )
        return rb, times.seconds()["ref_boxes"], 8 * len(self.grid.L)

    def _ref_bins(self, plain):
        """The binned references of the slice walk's cull "bins" (kernel ref_bins, kernels/ref_boxes.h,
        which writes all of them: a header word, with run lists the plain list starts, then 2 B per
        reference), their device time and size. With run lists the masks follow the ids in the
        order the run words expand to. `plain`: the plain grid's arrays on the device."""
        n, times = len(self.grid.L), StageTimes()
        boff, words = 1, plain[-1]  # plain lists: no starts to copy, no word starts (a bound dummy)
        if self.options.lists == "runs":
            arg = layout_of(self.grid).list_starts_arg
            assert arg is not None  # the tracer refuses run lists elsewhere
            boff, words = 1 + len(layout_of(self.grid).device_arrays(self.grid)[arg]), self.g[arg]
        rb = self.device.buffer(4 * boff + 2 * max(n, 1))
        rows = self.res[1] * self.res[2]
        args = (self.gp, *(np.int32(m) for m in self.res), *plain, self.L, words, self.tris, rb, np.uint32(boff))
        self.device.launch(times, "ref_bins", self.kernel("ref_bins"), max(rows, boff - 1), self.local_size, *args)
        return rb, times.seconds()["ref_bins"], 4 * boff + 2 * n

    def device_buffers(self) -> dict[str, cl.Buffer]:
        """Every buffer this tracer holds on the device to trace, by component (whether or not
        other tracers share it): the triangles, the grid parameters, the grid arrays under the
        layout's names (with run lists: the word starts in place of the list starts), L (the run
        words with run lists), the block bits and the boxed references (dummies of a word or two where
        not compiled in, bound all the same). Rays and hit records are per call, not the scene's."""
        names = layout_of(self.grid).array_names
        return {
            f"triangles_{self.options.triangles}": self.tris,
            "grid_params": self.gp,
            **dict(zip(names, self.g, strict=True)),
            "L": self.L,
            "block_bits": self.mb,
            "ref_boxes": self.rb,
        }

    def footprint(self) -> dict[str, int]:
        """Bytes of each of `device_buffers`, as allocated (the buffers' own sizes)."""
        return {k: int(b.size) for k, b in self.device_buffers().items()}

    @property
    def kernel_names(self) -> set[str]:
        """Kernels compiled into this tracer's program (effects add theirs only when declared)."""
        prog = self.program.__dict__.get("program", self.program)  # harness.cl.Kernels or a cl.Program
        return set(prog.get_info(cl.program_info.KERNEL_NAMES).split(";"))

    def kernel(self, name: str):
        if name not in self._kernels:
            if name not in self.kernel_names:  # e.g. an effect's kernels, which the two_level program lacks
                raise GridbenchError(f"the {self.layout} tracer's program has no kernel {name} ({self.options})")
            self._kernels[name] = getattr(self.program, name)
        return self._kernels[name]

    def grid_args(self) -> tuple:
        mx, my, mz = self.res
        return (self.gp, np.int32(mx), np.int32(my), np.int32(mz), *self.g, self.L, self.tris, self.mb, self.rb)

    def upload(self, rays: Rays) -> DeviceRays:
        d = self.device
        return DeviceRays(
            rays.n,
            d.buffer(rays.origins.ravel()),
            d.buffer(rays.directions.ravel()),
            d.buffer(rays.tmin),
            d.buffer(rays.tmax),
        )

    def alloc_hits(self, n: int) -> dict[str, object]:
        d = self.device
        words = {"t": n, "prim": n, "u": n, "v": n, "counters": COUNTER_WORDS * n}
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
            n = int((a[:GUARD] != GUARD_WORD).sum() + (a[GUARD + w :] != GUARD_WORD).sum())
            if n:
                bad[k] = n
        return bad

    def launch_closest(self, rays: DeviceRays, out: dict, times=None, stage: str = "trace_primary"):
        packet = self.options.packet
        assert packet is not None  # on_device in __init__ gave the options the device's packet
        items = (rays.n + packet - 1) // packet
        return self.device.launch(
            times,
            stage,
            self.kernel("trace_closest"),
            items,
            self.local_size,
            rays.org,
            rays.dir,
            rays.tmin,
            rays.tmax,
            np.uint32(rays.n),
            *self.grid_args(),
            out["t"],
            out["prim"],
            out["u"],
            out["v"],
            out["counters"],
        )

    def read_hits(self, out: dict, n: int) -> Hits:
        d = self.device
        w = COUNTER_WORDS
        counters = d.read(out["counters"], w * n, np.uint32).reshape(-1, w) if n else np.zeros((0, w), np.uint32)
        return Hits(
            d.read(out["t"], n, np.float32),
            d.read(out["prim"], n, np.int32),
            d.read(out["u"], n, np.float32),
            d.read(out["v"], n, np.float32),
            *(counters[:, k].copy() for k in range(w)),  # cells, tests, leaf_cells, entries
        )

    def trace(self, rays: Rays | DeviceRays, times=None, stage: str = "trace_primary") -> Hits:
        """Closest hits of the rays, with per-ray counters."""
        intersect = self.options.intersect
        if self.check_precision and isinstance(rays, Rays) and intersect in precision.FLOAT32_TESTS:
            precision.check_scene(self.mesh, intersect, rays.origins)  # far ray origins overflow too
        dr = self.upload(rays) if isinstance(rays, Rays) else rays
        if dr.n == 0:
            z = np.zeros(0, np.float32)
            return Hits(z, np.zeros(0, np.int32), z, z, *(np.zeros(0, np.uint32) for _ in range(COUNTER_WORDS)))
        out = self.alloc_hits(dr.n)
        self.launch_closest(dr, out, times, stage)
        return self.read_hits(out, dr.n)

    def launch_occlusion(self, rays: DeviceRays, occluded, counters, times=None, stage: str = "trace_secondary"):
        """Any-hit walk (compiled only with an effect); occluded[i] = 1 if anything is hit in range."""
        if "trace_occlusion" not in self.kernel_names:
            raise GridbenchError("trace_occlusion exists only in programs compiled with an effect")
        return self.device.launch(
            times,
            stage,
            self.kernel("trace_occlusion"),
            rays.n,
            self.local_size,
            rays.org,
            rays.dir,
            rays.tmin,
            rays.tmax,
            np.uint32(rays.n),
            *self.grid_args(),
            occluded,
            counters,
        )
