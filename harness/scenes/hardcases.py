"""Small scenes that break grids, overlap tests and traversals in known ways (all < 50 K triangles).

Each generator returns `(vertices, faces, description)`; `tests/test_scenes.py` checks the one
property that makes each case hard:

- `flat_plane`: a 40 x 40 quad sheet with y exactly 0 (zero extent on one axis).
- `single_triangle`: one triangle (N = 1, a 1-cell-thick grid).
- `cell_plane_triangles`: axis-aligned triangles lying exactly on the float32 cell planes
  `x = lo + k * cell_size` (and the same for y and z) of the grid `grid_geometry` computes for this
  very mesh, with corners on cell edges too; two corner triangles fix the bounding box first.
- `needles_slivers`: needles (length across the whole box, width 1e-5) and slivers (apex within
  1e-6 of the opposite edge): aspect ratios above 1e4.
- `zero_area`: half the triangles degenerate (a repeated vertex index, or three collinear points).
- `watertight_sphere`: a closed, consistently outward-wound sphere (every edge in exactly two faces).
- `offset_1e6`: that sphere with radius 1000 moved to (1e6, 1e6, 1e6): float32 spacing there is
  0.0625, far below the 50-unit vertex spacing, so it stays closed and resolved.
- `scaled_1e-6`: the unit sphere scaled by 1e-6 (extent 2e-6).
- `teapot_stadium`: a dense bumpy object of size 1 in a 1000-wide low-poly stadium bowl.
"""

from __future__ import annotations

import numpy as np

from harness.scenes.primitives import box_lattice, merge, quad_grid, to_ellipsoid, wave_noise


def flat_plane(rng):
    u, v, f = quad_grid(40, 40)
    verts = np.stack([u * 4 - 2, np.zeros_like(u), v * 4 - 2], axis=1)
    return verts, f[:, ::-1], "40x40 quad sheet at y = 0 exactly: zero extent on one axis"


def single_triangle(rng):
    return np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.9, 0.3]]), np.array([[0, 1, 2]]), "one triangle"


def sphere_part(n: int = 20) -> tuple[np.ndarray, np.ndarray]:
    lat, f = box_lattice(n, n, n)
    return to_ellipsoid(lat), f


def watertight_sphere(rng):
    v, f = sphere_part()
    return v, f, "closed unit sphere from a 20^3 box lattice (4800 triangles, outward winding)"


def offset_1e6(rng):
    v, f = sphere_part()
    return v * 1000.0 + 1e6, f, "watertight_sphere with radius 1000 centred at (1e6, 1e6, 1e6)"


def scaled_1e_6(rng):
    v, f = sphere_part()
    return v * 1e-6, f, "watertight_sphere scaled by 1e-6 (extent 2e-6)"


def needles_slivers(rng):
    k = 200
    a = rng.uniform(-1, 1, (k, 3))
    a[:, 0] = -1
    b = a.copy()
    b[:, 0] = 1  # needles span the box in x
    c = (a + b) / 2 + rng.normal(0, 1, (k, 3)) * 1e-5
    needles = np.stack([a, b, c], axis=1)
    p = rng.uniform(-1, 1, (k, 3))
    q = rng.uniform(-1, 1, (k, 3))
    t = rng.uniform(0.2, 0.8, (k, 1))
    r = p + t * (q - p) + rng.normal(0, 1, (k, 3)) * 1e-6  # apex just off the opposite edge
    slivers = np.stack([p, q, r], axis=1)
    tris = np.concatenate([needles, slivers])
    return (
        tris.reshape(-1, 3),
        np.arange(3 * len(tris)).reshape(-1, 3),
        "200 needles spanning x (width 1e-5) and 200 slivers (apex 1e-6 off the opposite edge)",
    )


def zero_area(rng):
    v, f = sphere_part(8)  # 768 ordinary triangles
    n = len(f)
    repeated = f.copy()
    repeated[:, 2] = repeated[:, 1]  # a repeated vertex index
    # dyadic coordinates: the midpoint is exact in float32, so the triangle is exactly collinear
    p = rng.integers(-64, 65, (n, 3)) / 64.0
    q = rng.integers(-64, 65, (n, 3)) / 64.0
    collinear = np.stack([p, q, (p + q) / 2], axis=1)
    cv = collinear.reshape(-1, 3)
    verts = np.concatenate([v, cv])
    faces = np.concatenate([f, repeated, len(v) + np.arange(len(cv)).reshape(-1, 3)])
    return verts, faces, f"{n} ordinary triangles, {n} with a repeated index, {n} collinear"


def teapot_stadium(rng):
    lat, f = box_lattice(40, 30, 40)  # 16 K triangles
    d = to_ellipsoid(lat)
    r = 1 + 0.1 * wave_noise(d, rng, 16, 2, 12)
    obj = (d * r[:, None] * [0.5, 0.35, 0.5] + [0, 0.35, 0], f)
    # stadium: a low-poly open bowl of radius 500, 100 high
    u, v, g = quad_grid(32, 2)
    ang = u * 2 * np.pi
    rad = 400 + 100 * v
    bowl = np.stack([rad * np.cos(ang), 100 * v, rad * np.sin(ang)], axis=1)
    return (
        *merge([obj, (bowl, g)]),
        "a 1-unit dense object (16 K triangles) at the centre of a 1000-wide, 100-high stadium bowl",
    )


def cell_plane_triangles(rng):
    """Built in two passes: fix the box and count, compute the grid, then put triangles on its planes."""
    from harness.grids.resolution import grid_geometry

    k_per_axis = 60
    n = 2 + 3 * k_per_axis
    anchors = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [4, 3, 2], [3.9, 3, 2], [4, 2.9, 2]], np.float32)
    # the planes may only lie inside the anchors' box, so the geometry does not change
    geom = grid_geometry(anchors, n)
    lo, cs = geom.lo.astype(np.float32), geom.cell_size.astype(np.float32)
    res = np.asarray(geom.res)

    def plane(axis, k):
        return np.float32(lo[axis] + np.float32(k) * cs[axis])

    tris = []
    for axis in range(3):
        u, w = (axis + 1) % 3, (axis + 2) % 3
        for j in range(k_per_axis):
            k = 1 + j % (res[axis] - 1) if res[axis] > 1 else 0
            iu = 1 + rng.integers(0, max(1, res[u] - 3))
            iw = 1 + rng.integers(0, max(1, res[w] - 3))
            t = np.zeros((3, 3), np.float32)
            t[:, axis] = plane(axis, k)
            t[:, u] = [plane(u, iu), plane(u, iu + 2), plane(u, iu)]
            t[:, w] = [plane(w, iw), plane(w, iw), plane(w, iw + 2)]
            tris.append(t)
    tris = np.concatenate([anchors.reshape(2, 3, 3), np.stack(tris)])
    verts = tris.reshape(-1, 3)
    # every plane lies inside the anchors' box
    assert (verts.min(0) >= anchors.min(0)).all() and (verts.max(0) <= anchors.max(0)).all()
    return (
        verts,
        np.arange(len(verts)).reshape(-1, 3),
        f"{3 * k_per_axis} axis-aligned triangles on the float32 cell planes lo + k * cell_size of their own grid",
    )


GENERATORS = {
    "flat_plane": flat_plane,
    "single_triangle": single_triangle,
    "cell_plane_triangles": cell_plane_triangles,
    "needles_slivers": needles_slivers,
    "zero_area": zero_area,
    "watertight_sphere": watertight_sphere,
    "offset_1e6": offset_1e6,
    "scaled_1e-6": scaled_1e_6,
    "teapot_stadium": teapot_stadium,
}
