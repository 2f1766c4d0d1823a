"""One kernel family on the Oclgrind simulator, checked against PoCL or the numpy reference:
`python tests/oclgrind_family.py FAMILY` (tests/test_oclgrind.py runs each in its own process,
with the simulator's checks on and its diagnostics logged, and fails on any of them).

A family is a layout's build stages, or a trace variant (walk, intersection test, packet,
skipping, cull, triangle form, effects) on one scene with a few rays. Each runs on Oclgrind and on PoCL; a build
must give the reference's grid, a trace PoCL's hits. A probe ("probe:hsum16[:shuffle]") runs
kernels/lanes.h's 16-lane sum alone, to show the simulator's false positive that TR_HI_BY_LANE
avoids. Exit 0: the results agree (what the simulator reported is read from its log by the
caller)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np
import pyopencl as cl

from harness.cl import BASE_OPTIONS, KERNELS, PLATFORM_OPTIONS, Device
from harness.grids.build import build_grid
from harness.grids.layouts import layout_of
from harness.options import BOXED_CULLS, TraceOptions
from harness.scenes import load_scene
from harness.scenes.camera import framing_camera
from harness.scenes.mesh import Mesh
from harness.trace.rays import Rays
from harness.trace.shading import Renderer

RAYS = 8  # image edge of the traced frames: 64 primary rays
POISON = 0xABABABAB  # the words of a buffer before a kernel writes it
HARD_RAYS = 48  # rays of the hard set (axis-parallel, on cell planes, grazing, NaN and inf)


def soup(seed: int = 0, n: int = 40) -> Mesh:
    """n random triangles in the unit cube, large enough to span several cells each."""
    rng = np.random.default_rng(seed)
    c = rng.random((n, 1, 3))
    tri = c + (rng.random((n, 3, 3)) - 0.5) * 0.4
    return Mesh.checked(f"soup{seed}", tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def big(seed: int = 0, n: int = 60) -> Mesh:
    """Large triangles among n small ones: across the box (three of them stacked copies), on a plane
    x = const, with a normal almost along x and one almost perpendicular to it. Their ranges are
    over 32 cells, which the overlap iterator walks over their plane intervals (kernels/common.h)."""
    rng = np.random.default_rng(seed)
    spanning = np.array([[0, 0, 0], [1, 0, 0.3], [0.2, 1, 1]])
    planes = np.array(
        [
            [[0.4, 0.0, 0.1], [0.4, 0.9, 0.0], [0.4, 0.3, 1.0]],
            [[0.6, 0.0, 0.1], [0.6 + 1e-3, 0.9, 0.0], [0.6, 0.3, 1.0]],
            [[0.0, 0.1, 0.3], [1.0, 0.8, 0.65 + 1e-6], [0.3, 0.5, 0.45]],
        ]
    )
    small = rng.random((n, 1, 3)) + rng.normal(scale=0.03, size=(n, 3, 3))
    tri = np.concatenate([rng.random((6, 3, 3)), np.repeat(spanning[None], 3, 0), planes, small])
    return Mesh.checked(f"big{seed}", tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3))


def hard_rays(mesh: Mesh, grid, seed: int = 1) -> Rays:
    """Axis-parallel rays with +-0 components, origins on cell planes and box faces, rays along a
    box face, and NaN / infinite / zero-direction rays (tests/test_hard_cases.py's kinds, few)."""
    g = grid.geometry
    rng = np.random.default_rng(seed)
    m = HARD_RAYS // 4
    o = rng.uniform(g.lo, g.hi, (4 * m, 3)).astype(np.float32)
    d = np.zeros((4 * m, 3), np.float32)
    axis = rng.integers(0, 3, 4 * m)
    d[np.arange(4 * m), axis] = np.where(rng.random(4 * m) < 0.5, 1.0, -1.0)
    d[:m] = np.where(rng.random((m, 3)) < 0.5, 0.0, -0.0)
    d[np.arange(m), axis[:m]] = 1.0
    o[np.arange(m), axis[:m]] = g.lo[axis[:m]] - 1  # axis-parallel from outside, +-0 elsewhere
    k = rng.integers(0, np.array(g.res) + 1, (m, 3))
    o[m : 2 * m] = g.lo + k * g.cell_size  # cell corners and box corners
    d[m : 2 * m] = rng.normal(size=(m, 3))
    face = axis[2 * m : 3 * m]
    o[np.arange(2 * m, 3 * m), face] = g.lo[face]  # on a box face, travelling in its plane
    d[2 * m : 3 * m] = rng.normal(size=(m, 3))
    d[np.arange(2 * m, 3 * m), face] = 0.0
    o[3 * m, 0], d[3 * m + 1, 1], o[3 * m + 2, 2], d[3 * m + 3, 0] = np.nan, np.nan, np.inf, -np.inf
    d[3 * m + 4] = 0.0
    tmin, tmax = np.zeros(4 * m, np.float32), np.full(4 * m, np.inf, np.float32)
    return Rays.checked(o.astype(np.float32), d.astype(np.float32), tmin, tmax)


@dataclass(frozen=True)
class Trace:
    """A trace family: the options, the scene ("soup" or a stand-in's name), the grid's layout and
    the effects its frame renders (shading runs in every frame)."""

    options: TraceOptions
    scene: str = "soup"
    layout: str = "compressed"
    effects: tuple[str, ...] = ("diffuse",)
    hard: bool = False  # also trace the hard ray set


def _trace_family(name: str) -> Trace:
    """'trace:WALK:TEST[:packetP][:skipS][:boxes|:bins][:indexed][:runs][:LAYOUT][:SCENE][:shadows][:ao][:hard]'."""
    parts = name.split(":")[1:]
    walk, test, rest = parts[0], parts[1], parts[2:]
    packet, skip, cull, layout, scene, effects, hard = None, 0, "bounds", "compressed", "soup", ["diffuse"], False
    triangles, lists = "flat", "plain"
    for p in rest:
        if p.startswith("packet"):
            packet = int(p[6:])
        elif p.startswith("skip"):
            skip = int(p[4:])
        elif p in BOXED_CULLS:
            cull = p
        elif p == "runs":
            lists = p
        elif p in ("shadows", "ao"):
            effects.append("ao:2" if p == "ao" else p)
        elif p == "hard":
            hard = True
        elif p == "indexed":
            triangles = p
        elif p in ("uncompressed", "compact", "rank", "two_level"):
            layout = p
        else:
            scene = p
    return Trace(TraceOptions(test, walk, packet, skip, cull, triangles, lists), scene, layout, tuple(effects), hard)


def _scene(name: str):
    """Mesh, camera and light of "soup", "big", a stand-in or hard case, or NAME@N: every k-th triangle
    of that scene, about N of them (a hard case small enough for the simulator's build)."""
    base, _, n = name.partition("@")
    if base in ("soup", "big"):
        mesh = soup() if base == "soup" else big()
        lo, hi = mesh.bounds
        camera, light = framing_camera(lo, hi), None
    else:
        s = load_scene(base)
        mesh, camera, light = s.mesh, s.camera, s.light
    if n:
        step = max(1, mesh.n_triangles // int(n))
        mesh = Mesh.checked(name, mesh.vertices, mesh.faces[::step], mesh.normals)
    return mesh, camera, light


def check_build(device: Device, layout: str, scene: str, overlap: str, row_order: str) -> None:
    """The layout's build on the device equals the numpy reference: its cell lists, and for the
    compressed layout D and O bit for bit (first fit is deterministic)."""
    mesh = _scene(scene)[0]
    grid = build_grid(device, mesh, layout, overlap=overlap, row_order=row_order).grid
    expect = layout_of(layout).reference(grid.geometry, mesh.triangle_vertices(), overlap, row_order)
    exact = {"compressed": ("D", "O"), "rank": ("D", "R"), "two_level": ("TD", "TR", "TS", "LD", "LR", "LC")}
    for part in exact.get(layout, ()):
        assert np.array_equal(getattr(grid, part), getattr(expect, part)), part
    assert grid.cell_lists().equals(expect.cell_lists()), "cell lists"


def _frame(device: Device, fam: Trace, mesh, camera, light, grid, extra: Rays | None):
    r = Renderer(device, mesh, grid, camera, light, fam.effects, RAYS, options=fam.options, guard=True)
    frame = r.render()
    assert r.tracer.check_guards() == {}, "a kernel wrote outside its output"
    hits = r.tracer.trace(extra) if extra is not None else None
    return frame, hits


def _same_hits(a, b, what: str) -> None:
    """Same triangles (a tie within 1e-5 of t aside) and t to 1e-5 relative: the simulator and PoCL
    may round a few operations differently (PoCL contracts to fma where it may)."""
    both = (a.prim >= 0) & (b.prim >= 0)
    assert np.array_equal(a.prim >= 0, b.prim >= 0), f"{what}: hit/miss differ"
    close = np.abs(a.t[both] - b.t[both]) <= 1e-5 * np.maximum(1.0, np.abs(b.t[both]))
    assert close.all(), f"{what}: t differs"
    assert np.array_equal(a.prim[both], b.prim[both]) or close.all(), f"{what}: triangles differ"


def check_trace(oclgrind: Device, pocl: Device, fam: Trace) -> None:
    """One frame (primary rays, the declared effects, shading) and the hard rays on both devices:
    the same hits and the same image."""
    mesh, camera, light = _scene(fam.scene)
    grid = build_grid(pocl, mesh, fam.layout).grid  # the builds have families of their own
    extra = hard_rays(mesh, grid) if fam.hard else None
    frames = {d: _frame(d, fam, mesh, camera, light, grid, extra) for d in (oclgrind, pocl)}
    (fo, ho), (fp, hp) = frames[oclgrind], frames[pocl]
    _same_hits(fo.hits, fp.hits, "primary")
    if ho is not None:
        _same_hits(ho, hp, "hard rays")
    assert (fp.hits.prim >= 0).any(), "the frame hits nothing: the family is not exercised"
    assert np.abs(fo.rgba.astype(int) - fp.rgba.astype(int)).max() <= 2, "images differ"


class OclgrindDevice(Device):
    """The Oclgrind device with every buffer written from the host when it is made: zeroed ones as
    zeros, uploads in chunks as their whole contents, the others as POISON. The simulator's
    uninitialised-value check misses device-side writes here
    (clEnqueueFillBuffer, which `Device.zeros` uses, and the scan's partial sums after earlier
    launches in the context: reported unwritten though the build is right with them poisoned), so
    it is left to check private and local memory; a read of a global word nothing wrote reads
    POISON and shows as a result that differs from the reference."""

    def buffer(self, nbytes_or_array, flags=cl.mem_flags.READ_WRITE):
        if isinstance(nbytes_or_array, np.ndarray):
            return super().buffer(nbytes_or_array, flags)
        return super().buffer(np.full(-(-max(int(nbytes_or_array), 4) // 4), POISON, np.uint32), flags)

    def zeros(self, n: int, dtype=np.uint32):
        return super().buffer(np.zeros(max(n, 1), dtype))

    def buffer_from_chunks(self, nbytes: int, chunks, flags=cl.mem_flags.READ_WRITE):
        """The chunks assembled on the host and the buffer made from them: the simulator counts a
        buffer's contents at its creation as written, but reads words that clEnqueueWriteBuffer
        wrote afterwards as uninitialised (the chunked uploads of the triangles and grid arrays)."""
        a = np.full(-(-max(int(nbytes), 4) // 4), POISON, np.uint32)
        raw = a.view(np.uint8)
        for offset, chunk in chunks:
            b = np.ascontiguousarray(chunk).view(np.uint8).reshape(-1)
            raw[int(offset) : int(offset) + len(b)] = b
        return super().buffer(a, flags)


HSUM16 = """#include "lanes.h"
__kernel void hsum16(__global const float *in, __global float *out) {
    float s = tr_hsum(vload16(0, in));
    if (s < 0.0f) /* control flow on every lane: the checker reports a lane it takes as unset */
        out[1] = s;
    out[0] = s;
}"""


def check_hsum16(device: Device, hi_by_lane: bool) -> None:
    """kernels/lanes.h's 16-lane sum of 16 host-written floats, with TR_HI gathering the high half
    lane by lane (the Oclgrind build) or as .hi (every other device's): the simulator's probe of
    its own false positive on a shufflevector mask element 11."""
    opts = [
        *BASE_OPTIONS,
        *PLATFORM_OPTIONS["oclgrind"],
        f"-I{KERNELS}",
        "-DTR_PACKET=16",
        "-DINTERSECT_MT",
        "-DLAYOUT_COMPRESSED",
    ]
    if not hi_by_lane:
        opts.remove("-DTR_HI_BY_LANE")
    prg = cl.Program(device.context, HSUM16).build(options=opts)
    x = np.arange(16, dtype=np.float32)
    out = device.buffer(8)
    prg.hsum16(device.queue, (1,), (1,), device.buffer(x), out)
    got = np.empty(2, np.float32)
    cl.enqueue_copy(device.queue, got, out)
    assert got[0] == x.sum(), got


def main(family: str) -> int:
    oclgrind = OclgrindDevice("oclgrind")
    kind, _, rest = family.partition(":")
    if kind == "build":
        layout, scene, overlap, order = [*rest.split(":"), "", "", ""][:4]
        check_build(oclgrind, layout, scene or "soup", overlap or "exact", order or "increasing")
    elif kind == "trace":
        check_trace(oclgrind, Device("pocl"), _trace_family(family))
    elif kind == "probe":
        check_hsum16(oclgrind, hi_by_lane=rest == "hsum16")
    else:
        raise SystemExit(f"unknown family {family!r}")
    print(f"{family}: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
