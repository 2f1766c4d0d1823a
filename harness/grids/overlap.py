"""Triangle–cell overlap in numpy: the reference that the OpenCL kernels must match bit for bit.

Both tests are conservative: every cell a triangle truly touches is reported, including cells it
only touches on a face, edge or corner, despite float32 rounding. They get there the same way:
each triangle's candidate cell range is its bounding box grown by `eps` (per axis: 1e-4 of a cell
plus four float32 ulps of the largest coordinate), and the `exact` test runs the triangle–box
separating-axis test (in Schwarz and Seidel's 2010 form) against the cell box grown by the same
`eps`.

The arithmetic is float32, one rounding per operation, in exactly the order of
`kernels/common.h` (`tri_cell_range`, `tri_setup`, `tri_cell_overlap`), compiled with FP_CONTRACT OFF;
that is what makes "D equals the numpy reference" an exact test rather than a tolerance.
"""

from __future__ import annotations

import numpy as np

from harness.grids.resolution import GridGeometry
from harness.options import OVERLAPS, check_choice

EPS_CELL_FRACTION = np.float32(1e-4)
EPS_ULPS = np.float32(4.0 * 2.0**-23)
F32 = np.float32


def overlap_eps(geom: GridGeometry) -> np.ndarray:
    mag = np.maximum(np.abs(geom.lo), np.abs(geom.hi)).astype(F32)
    return (geom.cell_size * EPS_CELL_FRACTION + mag * EPS_ULPS).astype(F32)


def triangle_cell_ranges(geom: GridGeometry, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inclusive (T, 3) cell coordinate ranges of each triangle's eps-grown bounding box."""
    eps = overlap_eps(geom)
    tmin = tris.min(axis=1).astype(F32)
    tmax = tris.max(axis=1).astype(F32)
    return geom.cell_coords(tmin - eps), geom.cell_coords(tmax + eps)


def _sign(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0, F32(1), F32(-1))


def tri_box_overlap(geom: GridGeometry, tris: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Exact test for pairs: tris (P, 3, 3) float32 against cells (P, 3) int -> (P,) bool.

    Schwarz and Seidel's form of the triangle-box separating-axis test (`tri_setup` and
    `tri_cell_overlap` in kernels/common.h, line for line): the box's axes, the triangle's
    plane, and the edge functions of the three 2D projections, against the cell box grown by
    eps, in coordinates relative to the grid's lo."""
    cs, eps = geom.cell_size, overlap_eps(geom)
    dp = ((cs + eps) + eps).astype(F32)
    v = [(tris[:, k, :] - geom.lo).astype(F32) for k in range(3)]
    tmin = np.minimum(np.minimum(v[0], v[1]), v[2])
    tmax = np.maximum(np.maximum(v[0], v[1]), v[2])
    e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]]
    nx = e[0][:, 1] * e[1][:, 2] - e[0][:, 2] * e[1][:, 1]
    ny = e[0][:, 2] * e[1][:, 0] - e[0][:, 0] * e[1][:, 2]
    nz = e[0][:, 0] * e[1][:, 1] - e[0][:, 1] * e[1][:, 0]
    n = (nx, ny, nz)
    cc = [np.where(n[k] > 0, dp[k], F32(0)) for k in range(3)]
    v0 = v[0]
    d1 = n[0] * (cc[0] - v0[:, 0]) + n[1] * (cc[1] - v0[:, 1]) + n[2] * (cc[2] - v0[:, 2])
    d2 = n[0] * ((dp[0] - cc[0]) - v0[:, 0]) + n[1] * ((dp[1] - cc[1]) - v0[:, 1]) + n[2] * ((dp[2] - cc[2]) - v0[:, 2])
    p = (coords.astype(F32) * cs - eps).astype(F32)
    q = p + dp
    sep = ((p > tmax) | (q < tmin)).any(axis=1)
    np_ = n[0] * p[:, 0] + n[1] * p[:, 1] + n[2] * p[:, 2]
    sep |= (np_ + d1) * (np_ + d2) > 0
    zero = F32(0)
    # (first, second) coordinate of each projection, and the normal component giving its sign
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # xy (sign of n.z), yz (n.x), zx (n.y)
        sgn = _sign(n[k])
        for m in range(3):
            qa = (-e[m][:, j]) * sgn
            qb = e[m][:, i] * sgn
            d = -(qa * v[m][:, i] + qb * v[m][:, j]) + np.maximum(zero, dp[i] * qa) + np.maximum(zero, dp[j] * qb)
            sep |= qa * p[:, i] + qb * p[:, j] + d < 0
    return ~sep


def triangle_cell_pairs(
    geom: GridGeometry, tris: np.ndarray, overlap: str = "exact", chunk: int = 1 << 16
) -> tuple[np.ndarray, np.ndarray]:
    """All (triangle, cell) overlaps, sorted by cell then triangle: (tri_ids, cell_ids), int64."""
    check_choice("overlap", overlap, OVERLAPS)
    tri_out, cell_out = [], []
    for start in range(0, len(tris), chunk):
        t = tris[start : start + chunk]
        lo, hi = triangle_cell_ranges(geom, t)
        n = hi - lo + 1
        count = n[:, 0] * n[:, 1] * n[:, 2]
        tid = np.repeat(np.arange(len(t)), count)
        k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        nx, ny = n[tid, 0], n[tid, 1]
        coords = lo[tid] + np.stack([k % nx, (k // nx) % ny, k // (nx * ny)], axis=1)
        if overlap == "exact":  # a one-cell range lies inside its grown cell: no test (as the kernels)
            keep = count[tid] == 1
            multi = np.flatnonzero(~keep)
            keep[multi] = tri_box_overlap(geom, t[tid[multi]], coords[multi])
            tid, coords = tid[keep], coords[keep]
        tri_out.append(tid + start)
        cell_out.append(geom.cell_index(coords))
    tri_ids = np.concatenate(tri_out)
    cell_ids = np.concatenate(cell_out)
    order = np.lexsort((tri_ids, cell_ids))
    return tri_ids[order], cell_ids[order]
