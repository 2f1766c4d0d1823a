"""A plain-Python closest-hit walk over a one-level grid or the two-level grid, with counters.

It is the design tool and the reference of the two-level layout (`harness.grids.two_level`), not a
tracer: float64 throughout, one ray at a time, a few thousand rays. It keeps the rules every
kernel walk keeps (docs/ARCHITECTURE.md, section 3): the ray is clipped to the grid box, a test
accepts t in [tmin, tbest) or an equal t with a smaller triangle id, and the walk ends only when
the best hit lies inside the current cell. The two-level walk steps through the top grid and, in a
non-empty top cell, through that cell's sub-grid over the part of the ray inside the top cell.

Counters per ray: top cells looked up, leaf cells looked up (the one-level walk has no leaf
level: its cells are "top" cells and its lists are read directly), list entries read (= triangle
tests, the kernels have no mailbox) and distinct triangles tested (what a mailbox would test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.grids.cell_lists import CellLists
from harness.grids.resolution import GridGeometry
from harness.grids.two_level import TwoLevelGrid

COUNTERS = ("top_cells", "leaf_cells", "entries", "distinct")


@dataclass(frozen=True, eq=False)
class WalkResult:
    prim: np.ndarray  # (N,) int64, -1 on a miss
    t: np.ndarray  # (N,) float64, inf on a miss
    counters: dict[str, np.ndarray]  # COUNTERS -> (N,) int64

    def means(self) -> dict[str, float]:
        return {k: float(v.mean()) if len(v) else 0.0 for k, v in self.counters.items()}


class _Triangles:
    """Moller-Trumbore in float64 over a cell's list at once, from the ray's origin."""

    def __init__(self, tris: np.ndarray):
        t = np.asarray(tris, np.float64)
        self.v0, self.e1, self.e2 = t[:, 0], t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]

    def closest(self, ids, o, d, tmin, tbest, prim):
        """The least (t, id) of the ids' hits in [tmin, tbest] that beats (tbest, prim)."""
        e1, e2 = self.e1[ids], self.e2[ids]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = o - self.v0[ids]
            u = np.einsum("ij,ij->i", s, p) * inv
            q = np.cross(s, e1)
            v = (q @ d) * inv
            t = np.einsum("ij,ij->i", e2, q) * inv
            ok = (det != 0) & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (t >= tmin) & (t <= tbest)
        ok &= (t < tbest) | (ids < prim) | (prim < 0)
        if not ok.any():
            return tbest, prim
        k = np.flatnonzero(ok)
        best = k[np.lexsort((ids[k], t[k]))[0]]
        return float(t[best]), int(ids[best])


def _clip(geom: GridGeometry, o, d, t0: float, t1: float) -> tuple[float, float]:
    lo, hi = geom.lo.astype(np.float64), geom.hi.astype(np.float64)
    for a in range(3):
        if d[a] == 0.0:
            if not lo[a] <= o[a] <= hi[a]:
                return 1.0, 0.0
            continue
        ta, tb = (lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return t0, t1


def segment_cells(geom: GridGeometry, o, d, t0: float, t1: float):
    """(cell id, t entry, t exit) of every cell the ray crosses in [t0, t1], in order (the ray is not
    clipped: its point at t0 is clamped into the grid, as a descent into a sub-grid needs)."""
    lo, cs = geom.lo.astype(np.float64), geom.cell_size.astype(np.float64)
    res = np.asarray(geom.res)
    c = np.clip(np.floor((o + t0 * d - lo) / cs), 0, res - 1).astype(np.int64)
    step = np.where(d > 0, 1, -1)
    tcur = t0
    while True:
        with np.errstate(divide="ignore", invalid="ignore"):
            tn = np.where(d != 0, (lo + (c + (d > 0)) * cs - o) / d, np.inf)
        tn = np.maximum(tn, tcur)  # never step back where rounding puts a crossing behind us
        a = int(np.argmin(tn))
        tx = min(float(tn[a]), t1)
        yield int(c[0] + res[0] * (c[1] + res[1] * c[2])), tcur, tx
        if tx >= t1:
            return
        c[a] += step[a]
        if not 0 <= c[a] < res[a]:
            return
        tcur = tx


class _Ray:
    """One ray's best hit and counters while it walks."""

    def __init__(self, o, d, tmin, tris: _Triangles):
        self.o, self.d, self.tmin, self.tris = o, d, tmin, tris
        self.tbest, self.prim = np.inf, -1
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.seen: set[int] = set()

    def test(self, ids: np.ndarray) -> None:
        self.counts["entries"] += len(ids)
        self.seen.update(ids.tolist())
        self.tbest, self.prim = self.tris.closest(ids, self.o, self.d, self.tmin, self.tbest, self.prim)

    def done(self, t_exit: float) -> bool:
        return self.prim >= 0 and self.tbest <= t_exit


def _lookup(lists: CellLists) -> dict[int, np.ndarray]:
    return {int(c): lists.tris[lists.starts[i] : lists.starts[i + 1]] for i, c in enumerate(lists.cells)}


def _walk_rays(rays, tris, geom: GridGeometry, walk_cell) -> WalkResult:
    n = rays.n
    prim, t = np.full(n, -1, np.int64), np.full(n, np.inf)
    counters = {k: np.zeros(n, np.int64) for k in COUNTERS}
    tri = _Triangles(tris)
    for i in range(n):
        o, d = rays.origins[i].astype(np.float64), rays.directions[i].astype(np.float64)
        if not (np.isfinite(o).all() and np.isfinite(d).all()):
            continue
        ray = _Ray(o, d, float(rays.tmin[i]), tri)
        t0, t1 = _clip(geom, o, d, float(rays.tmin[i]), float(rays.tmax[i]))
        if t0 <= t1:
            for cell, te, tx in segment_cells(geom, o, d, t0, t1):
                ray.counts["top_cells"] += 1
                if walk_cell(ray, cell, te, tx):
                    break
        prim[i], t[i] = ray.prim, ray.tbest
        ray.counts["distinct"] = len(ray.seen)
        for k in COUNTERS:
            counters[k][i] = ray.counts[k]
    return WalkResult(prim, t, counters)


def walk_one_level(rays, tris: np.ndarray, geom: GridGeometry, lists: CellLists) -> WalkResult:
    """The paper's walk over a one-level grid given by its cell lists."""
    cells = _lookup(lists)

    def walk_cell(ray: _Ray, cell: int, te: float, tx: float) -> bool:
        ids = cells.get(cell)
        if ids is not None:
            ray.test(ids)
        return ray.done(tx)

    return _walk_rays(rays, tris, geom, walk_cell)


def walk_two_level(rays, tris: np.ndarray, grid: TwoLevelGrid) -> WalkResult:
    """Top cells in order; a non-empty one's sub-grid over the ray's part inside it."""
    subs = {cell: (base, sub) for cell, base, sub in grid.sub_grids()}
    leaves = _lookup(grid.leaf_lists())

    def walk_cell(ray: _Ray, cell: int, te: float, tx: float) -> bool:
        if cell not in subs:
            return False
        base, sub = subs[cell]
        for leaf, _le, lx in segment_cells(sub, ray.o, ray.d, te, tx):
            ray.counts["leaf_cells"] += 1
            ids = leaves.get(base + leaf)
            if ids is not None:
                ray.test(ids)
            if ray.done(lx):
                return True
        return ray.done(tx)

    return _walk_rays(rays, tris, grid.geometry, walk_cell)
