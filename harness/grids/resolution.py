"""Grid resolution and geometry (docs/ARCHITECTURE.md, section 2).

`M_i = max(1, floor(S_i * cbrt(rho * N / V)))` with `rho = 5` by default. An axis of zero extent
(a flat scene) would make `V = 0`; such axes get one cell and the density is taken over the
remaining `k` axes, `M_i = floor(S_i * (rho * N / V_k) ** (1 / k))`, so a flat scene gets the same
cells per unit area as a thin slab would. The box is then padded on every axis by a small amount
(relative to the largest extent, and never below a few float32 ulps of the coordinates) so that
vertices on the max faces fall inside the last cell and a zero-extent axis has a non-zero cell
size. Cell coordinates are always `clamp(floor((p - lo) * inv_cell), 0, M_i - 1)` in float32, the
same expression in numpy and in the kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import GridbenchError

DEFAULT_RHO = 5.0
MAX_CELLS = 2**32 - 1  # cell indices and bit indices are uint32 in D, O and the kernels
PAD_RELATIVE = 1e-5
PAD_ULPS = 8


@dataclass(frozen=True, eq=False)
class GridGeometry:
    lo: np.ndarray  # (3,) float32, padded
    hi: np.ndarray  # (3,) float32, padded
    res: tuple[int, int, int]  # (Mx, My, Mz)

    @property
    def cells(self) -> int:
        return self.res[0] * self.res[1] * self.res[2]

    @property
    def rows(self) -> int:
        return self.res[1] * self.res[2]

    @property
    def cell_size(self) -> np.ndarray:
        return ((self.hi - self.lo) / np.asarray(self.res, np.float32)).astype(np.float32)

    @property
    def inv_cell_size(self) -> np.ndarray:
        return (np.asarray(self.res, np.float32) / (self.hi - self.lo)).astype(np.float32)

    def cell_coords(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) int64 cell coordinates of float32 points, clamped to the grid."""
        p = np.asarray(points, np.float32)
        f = np.floor((p - self.lo) * self.inv_cell_size)
        return np.clip(f, 0, np.asarray(self.res) - 1).astype(np.int64)

    def cell_index(self, coords: np.ndarray) -> np.ndarray:
        mx, my, _ = self.res
        c = np.asarray(coords, np.int64)
        return c[..., 0] + mx * (c[..., 1] + my * c[..., 2])


def grid_resolution(extent: np.ndarray, n_triangles: int, rho: float = DEFAULT_RHO) -> tuple[int, int, int]:
    """The paper's heuristic, with zero-extent axes dropped from the density (see module doc)."""
    if not rho > 0 or not np.isfinite(rho):
        raise GridbenchError(f"rho must be a positive finite number, got {rho}")
    s = np.asarray(extent, np.float64)
    live = s > 0
    k = int(live.sum())
    if k == 0 or n_triangles == 0:
        return (1, 1, 1)
    volume = float(np.prod(s[live]))
    density = (rho * n_triangles / volume) ** (1.0 / k)
    res = [max(1, int(np.floor(si * density))) if ok else 1 for si, ok in zip(s, live, strict=False)]
    cells = res[0] * res[1] * res[2]
    if cells > MAX_CELLS:
        raise GridbenchError(
            f"grid resolution {res[0]}x{res[1]}x{res[2]} = {cells} cells exceeds the uint32 "
            f"cell index limit ({MAX_CELLS}); lower rho (now {rho})"
        )
    return res[0], res[1], res[2]


def padded_bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    ext = hi - lo
    mag = np.maximum(np.abs(lo), np.abs(hi))
    ulp = np.spacing(mag.astype(np.float32)).astype(np.float64)
    tiny = np.finfo(np.float32).tiny * 1e6
    pad = np.maximum.reduce([np.full(3, PAD_RELATIVE * ext.max()), PAD_ULPS * ulp, np.full(3, tiny)])
    return (lo - pad).astype(np.float32), (hi + pad).astype(np.float32)


def grid_geometry(vertices: np.ndarray, n_triangles: int, rho: float = DEFAULT_RHO) -> GridGeometry:
    """Bounding box, padding and resolution for a mesh's vertices."""
    v = np.asarray(vertices, np.float32)
    vlo, vhi = v.min(axis=0), v.max(axis=0)
    res = grid_resolution(vhi.astype(np.float64) - vlo, n_triangles, rho)
    lo, hi = padded_bounds(vlo, vhi)
    return GridGeometry(lo, hi, res)
