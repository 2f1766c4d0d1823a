"""The triangle mesh every other module consumes.

A `Mesh` holds float32 vertices and uint32 vertex indices exactly as the kernels read them, so
the OpenCL build, the tracer and Embree all see the same bytes. `Mesh.checked` is the gate for
everything that comes from outside (files, user arrays): after it, the arrays are contiguous, of
the right dtype and shape, finite, and every index is in range.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from harness.errors import GridbenchError, warn

BYTES_PER_TRIANGLE = 12  # three uint32 vertex indices (the paper's layout)
BYTES_PER_VERTEX = 12  # three float32 coordinates
BYTES_PER_NORMAL = 12


@dataclass(frozen=True, eq=False)
class Mesh:
    name: str
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (T, 3) uint32
    normals: np.ndarray | None = None  # (V, 3) float32 or None
    source: str = field(default="", compare=False)  # file path or generator description

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @functools.cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the vertices, computed once: every tracer's precision check asks (two
        passes over every vertex, for each of a run's render variants)."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def triangle_vertices(self) -> np.ndarray:
        """(T, 3, 3) float32 corner positions, the layout Embree and the numpy references take."""
        return self.vertices[self.faces]

    def memory_bytes(self) -> dict[str, int]:
        """Scene memory as the paper counts it: 12 B per triangle, per vertex, per vertex normal."""
        out = {
            "triangles": BYTES_PER_TRIANGLE * self.n_triangles,
            "vertices": BYTES_PER_VERTEX * self.n_vertices,
        }
        if self.normals is not None:
            out["normals"] = BYTES_PER_NORMAL * self.n_vertices
        return out

    @classmethod
    def checked(cls, name: str, vertices, faces, normals=None, source: str = "") -> Mesh:
        """Build a mesh from untrusted arrays, or raise GridbenchError naming what is wrong."""
        where = source or name
        try:
            v = np.asarray(vertices)
            f = np.asarray(faces)
        except Exception as exc:  # ragged lists and the like
            raise GridbenchError(f"{where}: vertices/faces are not arrays: {exc}") from None
        if v.ndim != 2 or v.shape[1] != 3:
            raise GridbenchError(f"{where}: vertices must have shape (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise GridbenchError(f"{where}: faces must have shape (T, 3) (triangles only), got {f.shape}")
        if f.shape[0] == 0:
            raise GridbenchError(f"{where}: the mesh has no triangles")
        if not np.issubdtype(v.dtype, np.number):
            raise GridbenchError(f"{where}: vertices have non-numeric dtype {v.dtype}")
        if not np.issubdtype(f.dtype, np.integer):
            raise GridbenchError(f"{where}: faces must be integer vertex indices, got dtype {f.dtype}")
        v32 = np.ascontiguousarray(v, dtype=np.float32)
        bad = ~np.isfinite(v32).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise GridbenchError(
                f"{where}: {int(bad.sum())} vertices are NaN or infinite in float32 "
                f"(first: vertex {i} = {v[i].tolist()})"
            )
        if f.min() < 0 or f.max() >= v.shape[0]:
            bad_idx = int(f.min()) if f.min() < 0 else int(f.max())
            raise GridbenchError(f"{where}: face index {bad_idx} is out of range for {v.shape[0]} vertices")
        _check_float32_shape(where, v, v32, f)
        n32 = None
        if normals is not None:
            n = np.asarray(normals)
            if n.shape != v.shape:
                raise GridbenchError(f"{where}: normals shape {n.shape} differs from vertices {v.shape}")
            n32 = np.ascontiguousarray(n, dtype=np.float32)
        return cls(name, v32, np.ascontiguousarray(f, dtype=np.uint32), n32, source)


def _repeated_corner(tri: np.ndarray) -> np.ndarray:
    """(T,) True where two corners of a triangle are the same point."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    return (a == b).all(1) | (b == c).all(1) | (a == c).all(1)


def _check_float32_shape(where: str, v: np.ndarray, v32: np.ndarray, f: np.ndarray, chunk: int = 1 << 20) -> None:
    """The kernels read float32: a box that float32 shrinks to a point is an error (nothing can be
    traced or framed), and triangles whose corners float32 merges are reported (a model far from the
    origin, harness.trace.precision). Every-vertex-the-same-point is an error in any precision."""
    used = v32
    lo32, hi32 = used.min(axis=0), used.max(axis=0)
    if (hi32 > lo32).any():
        collapsed = 0
        if v.dtype != np.float32:  # what float32 rounding merged (float32 input was already seen as is)
            for s in range(0, f.shape[0], chunk):
                fc = f[s : s + chunk]
                collapsed += int((_repeated_corner(v32[fc]) & ~_repeated_corner(v[fc])).sum())
        if collapsed:
            warn(
                f"{where}: {collapsed} of {f.shape[0]} triangles lose a corner in float32 (coordinates reach "
                f"{float(np.abs(used).max()):.3g}, extent {float((hi32 - lo32).max()):.3g}): the model is too far "
                "from the origin for its detail; move it nearer"
            )
        return
    point = tuple(float(x) for x in lo32)
    v64 = np.asarray(v, np.float64)
    if (v64.max(axis=0) > v64.min(axis=0)).any():
        raise GridbenchError(
            f"{where}: the whole model collapses to the single float32 point {point} (coordinates "
            f"reach {float(np.abs(v64).max()):.3g}, "
            f"extent {float((v64.max(axis=0) - v64.min(axis=0)).max()):.3g}): "
            "float32 keeps 24 bits; move the model nearer the origin"
        )
    raise GridbenchError(f"{where}: every vertex is the same point {point}: a zero-size bounding box, nothing to trace")
