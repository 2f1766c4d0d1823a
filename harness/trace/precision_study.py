"""`python -m harness precision`: where the float32 intersection tests lose hits, measured on a
device, the measurement behind the limits of `harness.trace.precision`.

A closed sphere (the watertight_sphere lattice) of radius r about the origin, and of radius 1
offset by o on every axis, each hit by 64 rays aimed from 2 r outside at triangle centroids
(every one must hit), through the compressed grid with mt, watertight and mt64.
"""

from __future__ import annotations

import numpy as np

from harness.errors import GridbenchError
from harness.options import INTERSECTIONS


def _sphere():
    from harness.scenes.hardcases import sphere_part

    v, f = sphere_part()
    return np.asarray(v, np.float64), np.asarray(f)


def aimed_rays(vertices: np.ndarray, faces: np.ndarray, centre, distance: float, n: int = 64, seed: int = 0):
    """n rays from outside a convex mesh, each aimed at a triangle's centroid along its radius."""
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(faces), n, replace=False)
    c = vertices[faces[pick]].mean(axis=1)
    out = c - np.asarray(centre, np.float64)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return (c + distance * out).astype(np.float32), (-out).astype(np.float32)


def measure_case(device, scale: float, offset: float, tests=INTERSECTIONS) -> dict[str, int]:
    """Hits of 64 aimed rays on the sphere of radius `scale` centred at (offset, offset, offset)."""
    from harness.grids.build import build_grid
    from harness.options import TraceOptions
    from harness.scenes.mesh import Mesh
    from harness.trace.rays import Rays
    from harness.trace.tracer import GridTracer

    v, f = _sphere()
    centre = np.full(3, offset)
    verts = v * scale + centre
    o, d = aimed_rays(verts, f, centre, 2.0 * scale)
    mesh = Mesh.checked("sphere", verts, f)
    out = {}
    try:
        grid = build_grid(device, mesh, "compressed").grid
    except GridbenchError:
        return {t: -1 for t in tests}
    for t in tests:
        hits = GridTracer(device, mesh, grid, TraceOptions(t), check_precision=False).trace(Rays.checked(o, d))
        out[t] = int((hits.prim >= 0).sum())
    return out


SCALES = (
    [m * 10.0**k for k in range(-21, -16) for m in (1, 2, 5)]
    + [1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9]
    + [m * 10.0**k for k in range(11, 16) for m in (1, 2, 5)]
    + [1e20, 1e30]
)
OFFSETS = [m * 10.0**k for k in range(4, 9) for m in (1, 2, 5)]


def register(sub) -> None:
    p = sub.add_parser(
        "precision", help="where the float32 intersection tests lose hits (sphere scale and offset sweep)"
    )
    p.add_argument("--device", default=None, help="OpenCL device (default PoCL)")
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    from harness.cl import default_device

    dev = default_device(args.device)
    print(f"device: {dev.name if hasattr(dev, 'name') else dev}")
    print("hits of 64 rays aimed at a closed sphere from outside (every one should hit); -1: grid refused")
    print(f"{'case':<26}{'|coord| max':>12}{'extent':>10}{'ratio':>10}{'mt':>5}{'watertight':>11}{'mt64':>6}")
    cases = [(s, 0.0) for s in SCALES] + [(1.0, o) for o in OFFSETS]
    for scale, offset in cases:
        r = measure_case(dev, scale, offset)
        coord, extent = offset + 3 * scale, 2 * scale  # the ray origins lie 2 radii outside
        what = f"radius {scale:g}" + (f" offset {offset:g}" if offset else "")
        print(
            f"{what:<26}{coord:>12.3g}{extent:>10.3g}{coord / extent:>10.3g}{r['mt']:>5}{r['watertight']:>11}"
            f"{r['mt64']:>6}",
            flush=True,
        )
    return 0
