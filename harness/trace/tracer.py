"""`GridTracer`: one mesh and one grid layout on the device, tracing ray buffers.

The kernel (kernels/trace.cl, `trace_closest`) is the same for the three layouts; the program is
compiled with `LAYOUT_<LAYOUT>`, `INTERSECT_<VARIANT>` and `TRAVERSAL_<VARIANT>` defines (plus the
declared effects' defines, see `harness.trace.shading`), so variants are added as new `#elif`
branches of kernels/trace.h without touching the host. Grid arrays are bound as (g0, g1, g2, L):
compressed (D, O, H, L), uncompressed (cells as M x 2 pairs, -, -, L), compact (M + 1 offsets).

`trace` uploads rays, launches one 1D kernel with a fixed work-group size (PoCL vectorises only
work-groups of 8 or more; 64 measured best) under a stable stage name, and reads the hit records.
`DeviceRays` keeps rays resident for repeated frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from harness.errors import GridbenchError
from harness.grids.layouts import CompressedGrid, UniformGrid
from harness.trace.rays import Hits, Rays

GRID_PARAMS = ("lo", "hi", "inv_cell", "cell")  # 3 float32 each, in this order (trace.cl GP_*)
INTERSECTIONS = ("mt",)
TRAVERSALS = ("dda",)
DEFAULT_LOCAL_SIZE = 64


def grid_params(geom) -> np.ndarray:
    return np.concatenate([geom.lo, geom.hi, geom.inv_cell_size, geom.cell_size]).astype(np.float32)


def trace_defines(layout: str, intersect: str = "mt", traversal: str = "dda") -> dict[str, object]:
    if layout not in ("compressed", "uncompressed", "compact"):
        raise GridbenchError(f"unknown layout {layout!r} (choose compressed, uncompressed, compact)")
    if intersect not in INTERSECTIONS:
        raise GridbenchError(f"unknown intersection {intersect!r} (choose {', '.join(INTERSECTIONS)})")
    if traversal not in TRAVERSALS:
        raise GridbenchError(f"unknown traversal {traversal!r} (choose {', '.join(TRAVERSALS)})")
    return {f"LAYOUT_{layout.upper()}": True, f"INTERSECT_{intersect.upper()}": True,
            f"TRAVERSAL_{traversal.upper()}": True}


@dataclass
class DeviceRays:
    n: int
    org: object
    dir: object
    tmin: object
    tmax: object


class GridTracer:
    def __init__(self, device, mesh, grid, *, intersect: str = "mt", traversal: str = "dda",
                 local_size: int = DEFAULT_LOCAL_SIZE, defines: dict[str, object] | None = None):
        self.device = device
        self.mesh = mesh
        self.grid = grid
        self.layout = grid.layout
        self.local_size = local_size
        self.defines = {**trace_defines(self.layout, intersect, traversal), **(defines or {})}
        self.program = device.program("trace.cl", self.defines)
        self._kernels: dict[str, object] = {}
        geom = grid.geometry
        self.res = tuple(int(m) for m in geom.res)
        self.verts = device.buffer(np.ascontiguousarray(mesh.vertices, np.float32).ravel())
        self.faces = device.buffer(np.ascontiguousarray(mesh.faces, np.uint32).ravel())
        self.gp = device.buffer(grid_params(geom))
        if isinstance(grid, CompressedGrid):
            arrays = (grid.D, grid.O, grid.H)
        elif isinstance(grid, UniformGrid):
            arrays = (grid.cells, np.zeros(1, np.uint32), np.zeros(1, np.uint32))
        else:
            raise GridbenchError(f"cannot trace a {type(grid).__name__}")
        self.g = tuple(device.buffer(np.ascontiguousarray(a, np.uint32).ravel()) for a in arrays)
        self.L = device.buffer(np.ascontiguousarray(grid.L, np.uint32))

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
        return (self.gp, np.int32(mx), np.int32(my), np.int32(mz), *self.g, self.L, self.verts, self.faces)

    def upload(self, rays: Rays) -> DeviceRays:
        d = self.device
        return DeviceRays(rays.n, d.buffer(rays.origins.ravel()), d.buffer(rays.directions.ravel()),
                          d.buffer(rays.tmin), d.buffer(rays.tmax))

    def alloc_hits(self, n: int) -> dict[str, object]:
        d = self.device
        return {"t": d.buffer(4 * n), "prim": d.buffer(4 * n), "u": d.buffer(4 * n), "v": d.buffer(4 * n),
                "counters": d.buffer(8 * n)}

    def launch_closest(self, rays: DeviceRays, out: dict, times=None, stage: str = "trace_primary"):
        return self.device.launch(times, stage, self.kernel("trace_closest"), rays.n, self.local_size,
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


def build_grid(device, mesh, layout: str, overlap: str = "exact", reference: bool = False):
    """(grid, device build seconds): the OpenCL build (harness.grids.build) when it is importable,
    else (or with `reference`) the numpy build, whose time is reported as None."""
    cl_build = None
    if not reference:
        try:
            from harness.grids.build import build_grid as cl_build
        except ImportError:
            pass
    if cl_build is not None:
        res = cl_build(device, mesh, layout, overlap=overlap)
        return res.grid, res.total_seconds
    from harness.grids.reference import build_compressed, build_uniform
    from harness.grids.resolution import grid_geometry
    geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    tris = mesh.triangle_vertices()
    if layout == "compressed":
        return build_compressed(geom, tris, overlap), None
    return build_uniform(geom, tris, layout, overlap), None
