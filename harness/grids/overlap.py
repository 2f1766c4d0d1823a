"""Triangle–cell overlap in numpy: the reference that the OpenCL kernels must match bit for bit.

Both tests are conservative: every cell a triangle truly touches is reported, including cells it
only touches on a face, edge or corner, despite float32 rounding. They get there the same way:
each triangle's candidate cell range is its bounding box grown by `eps` (per axis: 1e-4 of a cell
plus four float32 ulps of the largest coordinate), and the `exact` test runs the separating-axis
test of Akenine-Möller (2001) against the cell box grown by the same `eps`.

The arithmetic is float32, one rounding per operation, in exactly the order of
`kernels/common.h` (`tri_cell_range`, `tri_box_overlap`), which is compiled with FP_CONTRACT OFF;
that is what makes "D equals the numpy reference" an exact test rather than a tolerance.
"""

from __future__ import annotations

import numpy as np

from harness.grids.resolution import GridGeometry

OVERLAP_TESTS = ("bbox", "exact")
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


def _axis_separates(p0, p1, p2, r):
    pmin = np.minimum(np.minimum(p0, p1), p2)
    pmax = np.maximum(np.maximum(p0, p1), p2)
    return (pmin > r) | (pmax < -r)


def tri_box_overlap(geom: GridGeometry, tris: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Exact test for pairs: tris (P, 3, 3) float32 against cells (P, 3) int -> (P,) bool."""
    cs = geom.cell_size
    eps = overlap_eps(geom)
    center = (geom.lo + (coords.astype(F32) + F32(0.5)) * cs).astype(F32)
    half = (F32(0.5) * cs + eps).astype(F32)
    v0, v1, v2 = (tris[:, k, :] - center for k in range(3))
    hx, hy, hz = half
    sep = np.zeros(len(tris), bool)
    for i, h in enumerate(half):  # the box's own axes: bounding boxes overlap
        sep |= _axis_separates(v0[:, i], v1[:, i], v2[:, i], h)
    e0, e1, e2 = v1 - v0, v2 - v1, v0 - v2
    n_x = e0[:, 1] * e1[:, 2] - e0[:, 2] * e1[:, 1]
    n_y = e0[:, 2] * e1[:, 0] - e0[:, 0] * e1[:, 2]
    n_z = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]
    d = n_x * v0[:, 0] + n_y * v0[:, 1] + n_z * v0[:, 2]
    r = hx * np.abs(n_x) + hy * np.abs(n_y) + hz * np.abs(n_z)
    sep |= np.abs(d) > r
    for e in (e0, e1, e2):
        ex, ey, ez = e[:, 0], e[:, 1], e[:, 2]
        # axis x cross e
        p = [(-ez) * v[:, 1] + ey * v[:, 2] for v in (v0, v1, v2)]
        sep |= _axis_separates(*p, hy * np.abs(ez) + hz * np.abs(ey))
        # axis y cross e
        p = [ez * v[:, 0] - ex * v[:, 2] for v in (v0, v1, v2)]
        sep |= _axis_separates(*p, hx * np.abs(ez) + hz * np.abs(ex))
        # axis z cross e
        p = [(-ey) * v[:, 0] + ex * v[:, 1] for v in (v0, v1, v2)]
        sep |= _axis_separates(*p, hx * np.abs(ey) + hy * np.abs(ex))
    return ~sep


def triangle_cell_pairs(geom: GridGeometry, tris: np.ndarray, overlap: str = "exact",
                        chunk: int = 1 << 16) -> tuple[np.ndarray, np.ndarray]:
    """All (triangle, cell) overlaps, sorted by cell then triangle: (tri_ids, cell_ids), int64."""
    if overlap not in OVERLAP_TESTS:
        raise ValueError(f"overlap must be one of {OVERLAP_TESTS}, got {overlap!r}")
    tri_out, cell_out = [], []
    for start in range(0, len(tris), chunk):
        t = tris[start:start + chunk]
        lo, hi = triangle_cell_ranges(geom, t)
        n = hi - lo + 1
        count = n[:, 0] * n[:, 1] * n[:, 2]
        tid = np.repeat(np.arange(len(t)), count)
        k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        nx, ny = n[tid, 0], n[tid, 1]
        coords = lo[tid] + np.stack([k % nx, (k // nx) % ny, k // (nx * ny)], axis=1)
        if overlap == "exact":
            keep = tri_box_overlap(geom, t[tid], coords)
            tid, coords = tid[keep], coords[keep]
        tri_out.append(tid + start)
        cell_out.append(geom.cell_index(coords))
    tri_ids = np.concatenate(tri_out)
    cell_ids = np.concatenate(cell_out)
    order = np.lexsort((tri_ids, cell_ids))
    return tri_ids[order], cell_ids[order]
