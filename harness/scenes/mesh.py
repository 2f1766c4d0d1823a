"""The triangle mesh every other module consumes.

A `Mesh` holds float32 vertices and uint32 vertex indices exactly as the kernels read them, so
the OpenCL build, the tracer and Embree all see the same bytes. `Mesh.checked` is the gate for
everything that comes from outside (files, user arrays): after it, the arrays are contiguous, of
the right dtype and shape, finite, and every index is in range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness.errors import GridbenchError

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

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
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
    def checked(cls, name: str, vertices, faces, normals=None, source: str = "") -> "Mesh":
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
            raise GridbenchError(
                f"{where}: face index {bad_idx} is out of range for {v.shape[0]} vertices"
            )
        n32 = None
        if normals is not None:
            n = np.asarray(normals)
            if n.shape != v.shape:
                raise GridbenchError(f"{where}: normals shape {n.shape} differs from vertices {v.shape}")
            n32 = np.ascontiguousarray(n, dtype=np.float32)
        return cls(name, v32, np.ascontiguousarray(f, dtype=np.uint32), n32, source)
