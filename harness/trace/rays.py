"""Rays and hit records as plain arrays, so that the OpenCL tracer and Embree trace the same rays.

`Rays` holds float32 origins and directions (N, 3) and a t range per ray; every input from outside
(`Rays.checked`, `load_rays`) is validated for shape and dtype, but NaN or infinite components are
legal values: such rays simply miss. `camera_rays` orders a frame's primary rays in 16x16 pixel
tiles as the paper's work groups do (better cache coherence), Z order inside a tile;
`Frame`-level code scatters results back with `pixels`. `Hits` are what the tracer writes: t (inf on
a miss), prim (-1), u, v and the per-ray counters (cells visited, triangles tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError

TILE = 16


@dataclass(frozen=True, eq=False)
class Rays:
    origins: np.ndarray  # (N, 3) float32
    directions: np.ndarray  # (N, 3) float32
    tmin: np.ndarray  # (N,) float32
    tmax: np.ndarray  # (N,) float32

    @property
    def n(self) -> int:
        return int(self.origins.shape[0])

    @classmethod
    def checked(cls, origins, directions, tmin=None, tmax=None, where: str = "rays") -> Rays:
        o = _array(origins, "origins", where)
        d = _array(directions, "directions", where)
        for name, a in (("origins", o), ("directions", d)):
            if a.ndim != 2 or a.shape[1] != 3:
                raise GridbenchError(f"{where}: {name} must have shape (N, 3), got {a.shape}")
        if o.shape != d.shape:
            raise GridbenchError(f"{where}: origins {o.shape} and directions {d.shape} differ in shape")
        n = o.shape[0]
        lo = _range(tmin, 0.0, n, "tmin", where)
        hi = _range(tmax, np.inf, n, "tmax", where)
        return cls(np.ascontiguousarray(o, np.float32), np.ascontiguousarray(d, np.float32), lo, hi)

    def take(self, index: np.ndarray) -> Rays:
        return Rays(self.origins[index], self.directions[index], self.tmin[index], self.tmax[index])


def _array(a, name: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(a)
    except Exception as exc:
        raise GridbenchError(f"{where}: {name} is not an array: {exc}") from None
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise GridbenchError(f"{where}: {name} must be numeric, got dtype {arr.dtype}")
    return arr


def _range(a, default: float, n: int, name: str, where: str) -> np.ndarray:
    if a is None:
        return np.full(n, default, np.float32)
    arr = _array(a, name, where)
    if arr.ndim == 0:
        arr = np.full(n, arr, np.float32)
    if arr.shape != (n,):
        raise GridbenchError(f"{where}: {name} must have shape ({n},) or be a scalar, got {arr.shape}")
    return np.ascontiguousarray(arr, np.float32)


def _morton(i: np.ndarray, j: np.ndarray, bits: int) -> np.ndarray:
    """Z-order index of (i, j) with i's bit first: 8 consecutive indices are a 4 x 2 block."""
    key = np.zeros_like(i)
    for b in range(bits):
        key |= ((i >> b) & 1) << (2 * b) | ((j >> b) & 1) << (2 * b + 1)
    return key


def tile_order(width: int, height: int, tile: int = TILE) -> np.ndarray:
    """Pixel index (i + width * j) of each ray when a frame is traced in tile x tile blocks, the
    pixels of a tile in Z order, so that a packet of 8 consecutive rays is a 4 x 2 pixel block
    (the slice walk's packets then cover as few cells as a packet can)."""
    j, i = np.mgrid[0:height, 0:width]
    bits = max(1, (tile - 1).bit_length())  # Z indices of a tile lie below 4^bits (tile^2 for 2^k tiles)
    inner = _morton(i % tile, j % tile, bits)
    key = ((j // tile) * ((width + tile - 1) // tile) + i // tile) * (1 << (2 * bits)) + inner
    return np.argsort(key.ravel(), kind="stable")


def camera_rays(camera, width: int, height: int, tile: int = TILE) -> tuple[Rays, np.ndarray]:
    """A frame's primary rays in tile order, and the pixel index of each ray."""
    o, d = camera.primary_rays(width, height)
    order = tile_order(width, height, tile) if tile else np.arange(width * height)
    return Rays.checked(o[order], d[order]), order


def load_rays(path) -> Rays:
    """rays.npz: origins, directions (N x 3), optional tmin, tmax (N or scalar)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except FileNotFoundError:
        raise GridbenchError(f"{path}: no such file") from None
    except OSError as exc:
        raise GridbenchError(f"{path}: cannot read: {exc.strerror}") from None
    if magic != b"PK\x03\x04":  # np.load would take other bytes for a pickle and say so
        raise GridbenchError(f"{path}: not an .npz file (a zip archive of arrays, as numpy.savez writes)")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise GridbenchError(f"{path}: no such file") from None
    except Exception as exc:
        raise GridbenchError(f"{path}: not a readable .npz file: {exc}") from None
    missing = [k for k in ("origins", "directions") if k not in data]
    if missing:
        raise GridbenchError(
            f"{path}: missing array(s) {', '.join(missing)} (has: {', '.join(sorted(data)) or 'none'})"
        )
    return Rays.checked(data["origins"], data["directions"], data.get("tmin"), data.get("tmax"), where=str(path))


@dataclass(frozen=True, eq=False)
class Hits:
    t: np.ndarray  # (N,) float32, inf on a miss
    prim: np.ndarray  # (N,) int32, -1 on a miss
    u: np.ndarray  # (N,) float32
    v: np.ndarray  # (N,) float32
    # The grid tracer's counters per ray (kernels/hit_record.h); None for Embree's hits.
    cells: np.ndarray | None = None  # (N,) uint32 cells looked up, at every level
    tests: np.ndarray | None = None  # (N,) uint32 triangles tested
    leaf_cells: np.ndarray | None = None  # (N,) uint32 of the cells, those of a two-level grid's sub-grids
    entries: np.ndarray | None = None  # (N,) uint32 reference entries read from L

    @property
    def top_cells(self) -> np.ndarray | None:
        """Cells looked up in the top (or only) grid."""
        if self.cells is None or self.leaf_cells is None:
            return self.cells
        return self.cells - self.leaf_cells

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    def take(self, index) -> Hits:
        def pick(a):
            return None if a is None else a[index]

        return Hits(
            self.t[index],
            self.prim[index],
            self.u[index],
            self.v[index],
            pick(self.cells),
            pick(self.tests),
            pick(self.leaf_cells),
            pick(self.entries),
        )

    def scattered(self, order: np.ndarray) -> Hits:
        """Back from tile order to pixel order (order[k] = pixel of ray k)."""
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        return self.take(inv)


def save_hits(hits: Hits, path) -> None:
    """hits.npz with t, prim, u, v (and the counters), written to a temporary name and renamed."""
    path = Path(path)
    arrays = {"t": hits.t, "prim": hits.prim, "u": hits.u, "v": hits.v}
    counters = {
        "cells_visited": hits.cells,
        "triangles_tested": hits.tests,
        "leaf_cells_visited": hits.leaf_cells,
        "entries_read": hits.entries,
    }
    arrays.update({name: a for name, a in counters.items() if a is not None})
    from harness.outputs import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: savez would append .npz to a name without it
            np.savez(fh, allow_pickle=False, **arrays)  # numeric arrays only: no pickled objects

    atomic_write(path, write, "hits")
