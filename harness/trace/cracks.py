"""Crack rays: rays aimed at the shared edges and vertices of a closed mesh, and a few ulps away.

On a closed (watertight) mesh every ray that starts outside the mesh's box and crosses the surface
must hit some triangle, so any miss is a crack between neighbours. `crack_rays` aims, from
`directions` random directions within 60 degrees of the inward normal (so no ray merely grazes a
silhouette), at: every vertex exactly; every shared edge at its float32 midpoint and at a random
point; and a copy of each target moved by 1 to 4 float32 ulps on every axis (random signs). The
origin is the target moved back by `distance` box diagonals (2 by default, outside the box; 1e4
puts the camera far away, where float32 origins are coarse). Kinds: 0 vertex, 1 edge, 2 near
(ulps away).
"""

from __future__ import annotations

import numpy as np

from harness.trace.rays import Rays

KINDS = ("vertex", "edge", "near")


def unique_edges(faces: np.ndarray) -> np.ndarray:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = vertices.astype(np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])  # area weighted
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _cone(normals: np.ndarray, rng, cos_max: float = 0.5) -> np.ndarray:
    """Random unit directions within acos(cos_max) of -normal."""
    m = len(normals)
    z = rng.uniform(cos_max, 1.0, m)
    phi = rng.uniform(0, 2 * np.pi, m)
    r = np.sqrt(1 - z * z)
    w = -normals
    a = np.where(np.abs(w[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(w, a)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(w, u)
    return r[:, None] * np.cos(phi)[:, None] * u + r[:, None] * np.sin(phi)[:, None] * v + z[:, None] * w


def crack_rays(mesh, directions: int = 8, seed: int = 0, distance: float = 2.0) -> tuple[Rays, np.ndarray]:
    """(rays, kind per ray) for a closed mesh; see the module docstring."""
    rng = np.random.default_rng(seed)
    v32 = np.ascontiguousarray(mesh.vertices, np.float32)
    faces = np.asarray(mesh.faces)
    vn = vertex_normals(v32, faces)
    edges = unique_edges(faces)
    a, b = v32[edges[:, 0]].astype(np.float64), v32[edges[:, 1]].astype(np.float64)
    s = rng.uniform(0.05, 0.95, (len(edges), 1))
    targets = np.concatenate([v32, ((a + b) / 2).astype(np.float32), (a + s * (b - a)).astype(np.float32)])
    normals = np.concatenate([vn, vn[edges[:, 0]] + vn[edges[:, 1]], vn[edges[:, 0]] + vn[edges[:, 1]]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    kinds = np.concatenate([np.zeros(len(v32), np.int8), np.ones(2 * len(edges), np.int8)])
    ulps = rng.integers(1, 5, targets.shape) * rng.choice([-1, 1], targets.shape)
    near = targets + (ulps * np.spacing(np.abs(targets))).astype(np.float32)
    targets = np.concatenate([targets, near.astype(np.float32)])
    normals = np.concatenate([normals, normals])
    kinds = np.concatenate([kinds, np.full(len(near), 2, np.int8)])
    targets, normals, kinds = (np.repeat(x, directions, axis=0) for x in (targets, normals, kinds))
    d = _cone(normals, rng)
    lo, hi = mesh.bounds
    diag = float(np.linalg.norm(np.asarray(hi, np.float64) - lo))
    o = targets.astype(np.float64) - distance * diag * d
    return Rays.checked(o.astype(np.float32), d.astype(np.float32)), kinds


def miss_shares(prim: np.ndarray, kinds: np.ndarray) -> dict[str, float]:
    """Share of crack rays that miss, overall and per kind."""
    miss = prim < 0
    out = {"all": float(miss.mean()) if len(miss) else 0.0}
    for k, name in enumerate(KINDS):
        sel = kinds == k
        out[name] = float(miss[sel].mean()) if sel.any() else 0.0
    return out
