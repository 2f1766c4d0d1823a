"""Vectorised building blocks for the procedural scenes: closed lattices, quad grids, noise, instancing.

Everything here is numpy on whole arrays (no per-triangle Python), float64 while shaping and
float32 only at the end, and deterministic for a given `numpy.random.Generator` state. Parts are
`(vertices, faces)` pairs that `merge` concatenates into one indexed mesh with shared vertices.

- `box_lattice(nx, ny, nz)`: the surface of an `nx × ny × nz` box of quads with every lattice
  vertex shared (closed, watertight, outward winding): `T = 4 (nx ny + ny nz + nz nx)`,
  `V = T / 2 + 2`. Mapped onto a blob or statue it gives a genus-0 surface whose triangles have
  similar areas, which a UV sphere (tiny triangles at the poles) would not.
- `quad_grid(nu, nv)`: an open `nu × nv` sheet of quads (ground, walls, leaves, blades).
- `wave_noise`: a sum of random plane waves with a 1/f amplitude spectrum, cheap to evaluate on
  tens of millions of points in chunks.
"""

from __future__ import annotations

import numpy as np

Part = tuple[np.ndarray, np.ndarray]  # (V, 3) float64 vertices, (T, 3) int64 faces


def box_lattice(nx: int, ny: int, nz: int) -> Part:
    """Surface lattice of the box [-1, 1]^3 with n subdivisions per axis, outward CCW winding."""
    n = (int(nx), int(ny), int(nz))
    key_parts: list[np.ndarray] = []  # per side: the lattice key of each of its vertices
    face_parts: list[np.ndarray] = []  # per side: its faces, indexing the sides' vertices in order
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3  # u x v = +axis
        I, J = (g.ravel() for g in np.meshgrid(np.arange(n[u] + 1), np.arange(n[v] + 1), indexing="ij"))
        i, j = np.meshgrid(np.arange(n[u]), np.arange(n[v]), indexing="ij")
        a = (i * (n[v] + 1) + j).ravel()
        b = a + (n[v] + 1)
        c = b + 1
        d = a + 1
        for side in (0, n[axis]):
            coords = np.empty((len(I), 3), np.int64)
            coords[:, axis], coords[:, u], coords[:, v] = side, I, J
            key = coords[:, 0] + (n[0] + 1) * (coords[:, 1] + (n[1] + 1) * coords[:, 2])
            base = sum(len(k) for k in key_parts)
            if side:
                f = np.stack([a, b, c, a, c, d], axis=1)
            else:
                f = np.stack([a, c, b, a, d, c], axis=1)
            face_parts.append(f.reshape(-1, 3) + base)
            key_parts.append(key)
    uniq, inverse = np.unique(np.concatenate(key_parts), return_inverse=True)
    faces = inverse[np.concatenate(face_parts)]
    x = uniq % (n[0] + 1)
    y = (uniq // (n[0] + 1)) % (n[1] + 1)
    z = uniq // ((n[0] + 1) * (n[1] + 1))
    verts = np.stack([x / n[0], y / n[1], z / n[2]], axis=1) * 2.0 - 1.0
    return verts, faces


def _layer_sizes(n: tuple[int, int, int]) -> tuple[int, int]:
    """Vertices of a full z layer (the bottom and top faces) and of an interior one (its ring)."""
    nx, ny, _ = n
    return (nx + 1) * (ny + 1), 2 * (nx + 1) + 2 * (ny - 1)


def lattice_vertex_count(nx: int, ny: int, nz: int) -> int:
    full, ring = _layer_sizes((nx, ny, nz))
    return 2 * full + (nz - 1) * ring


def lattice_index(n: tuple[int, int, int], x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The index `box_lattice` gives the surface point (x, y, z), in closed form: its vertices are
    the surface points in increasing key x + (nx+1) (y + (ny+1) z), layer by layer in z, a full
    layer at z = 0 and z = nz and a ring (the rows y = 0 and y = ny, and x = 0, nx between) inside."""
    nx, ny, nz = n
    full, ring = _layer_sizes(n)
    start = np.where(z == 0, 0, full + (z - 1) * ring)
    in_full = y * (nx + 1) + x
    in_ring = np.where(y == 0, x, np.where(y == ny, (nx + 1) + 2 * (ny - 1) + x, (nx + 1) + 2 * (y - 1) + (x != 0)))
    return start + np.where((z == 0) | (z == nz), in_full, in_ring)


def lattice_vertices(n: tuple[int, int, int], begin: int, end: int) -> np.ndarray:
    """Vertices `begin .. end` of `box_lattice(*n)`, the same float64 values, computed alone."""
    nx, ny, nz = n
    full, ring = _layer_sizes(n)
    k = np.arange(begin, end, dtype=np.int64)
    top = full + (nz - 1) * ring
    z = np.where(k < full, 0, np.where(k >= top, nz, 1 + (k - full) // ring))
    r = np.where(k < full, k, np.where(k >= top, k - top, (k - full) % ring))
    is_full = (k < full) | (k >= top)
    mid = r - (nx + 1)  # the ring's rows between y = 0 and y = ny: two points each
    last = r - (nx + 1) - 2 * (ny - 1)
    ring_y = np.where(r < nx + 1, 0, np.where(last >= 0, ny, 1 + mid // 2))
    ring_x = np.where(r < nx + 1, r, np.where(last >= 0, last, np.where(mid % 2 == 0, 0, nx)))
    x = np.where(is_full, r % (nx + 1), ring_x)
    y = np.where(is_full, r // (nx + 1), ring_y)
    return np.stack([x / nx, y / ny, z / nz], axis=1) * 2.0 - 1.0


def _side_index(n: tuple[int, int, int], axis: int, side: int, iu: np.ndarray, jv: np.ndarray) -> np.ndarray:
    """`lattice_index` of the points (iu, jv) of the side at `axis` = `side`."""
    c = [np.full(len(iu), side), iu, jv]  # (axis, u, v) coordinates
    return lattice_index(n, *(c[(a - axis) % 3] for a in range(3)))


def lattice_faces(n: tuple[int, int, int], chunk: int = 1 << 21):
    """The faces of `box_lattice(*n)` in order, as (first face, uint32 faces) chunks of at most
    about `chunk` triangles: side by side, quad rows at a time, through `lattice_index`."""
    n = (int(n[0]), int(n[1]), int(n[2]))
    at = 0
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        rows = max(1, chunk // (2 * n[v]))  # quad rows i per chunk
        for side in (0, n[axis]):
            for i0 in range(0, n[u], rows):
                ii, jj = np.meshgrid(np.arange(i0, min(n[u], i0 + rows)), np.arange(n[v]), indexing="ij")
                i, j = ii.ravel(), jj.ravel()
                a, b, c, d = (_side_index(n, axis, side, i + di, j + dj) for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)))
                f = np.stack([a, b, c, a, c, d] if side else [a, c, b, a, d, c], axis=1).reshape(-1, 3)
                yield at, f.astype(np.uint32)
                at += len(f)


def lattice_for(target: int, aspect=(1.0, 1.0, 1.0)) -> tuple[int, int, int]:
    """(nx, ny, nz) roughly proportional to `aspect` whose box_lattice has closest to `target` triangles."""
    a = np.asarray(aspect, np.float64)
    s = np.sqrt(target / (4 * (a[0] * a[1] + a[1] * a[2] + a[2] * a[0])))
    best, best_err = (1, 1, 1), None
    base = np.maximum(1, np.round(a * s)).astype(int)
    rng = range(-2, 3)
    for dx in rng:
        for dy in rng:
            nx, ny = max(1, base[0] + dx), max(1, base[1] + dy)
            # solve for nz given nx, ny: T = 4 (nx ny + nz (nx + ny))
            nz = max(1, round((target / 4 - nx * ny) / (nx + ny)))
            for nzz in (nz - 1, nz, nz + 1):
                if nzz < 1:
                    continue
                err = abs(4 * (nx * ny + ny * nzz + nzz * nx) - target)
                if best_err is None or err < best_err:
                    best, best_err = (nx, ny, nzz), err
    return best


def to_ellipsoid(lattice_verts: np.ndarray) -> np.ndarray:
    """Unit directions from box-lattice points, with a tan warp that evens out triangle areas."""
    w = np.tan(lattice_verts * (np.pi / 4))
    return w / np.linalg.norm(w, axis=1, keepdims=True)


def quad_grid(nu: int, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v) in [0, 1]^2 of an open nu × nv quad sheet, and its faces (CCW seen from +normal)."""
    U, V = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * (nv + 1) + j).ravel()
    b, d = a + (nv + 1), a + 1
    c = b + 1
    faces = np.stack([a, b, c, a, c, d], axis=1).reshape(-1, 3)
    return U.ravel(), V.ravel(), faces


def wave_noise(
    points: np.ndarray,
    rng: np.random.Generator,
    n_waves: int,
    f_lo: float,
    f_hi: float,
    beta: float = 1.0,
    chunk: int = 1 << 20,
) -> np.ndarray:
    """Sum of `n_waves` plane waves, frequencies log-uniform in [f_lo, f_hi], amplitude ~ f^-beta.

    Normalised so that the sum has unit RMS amplitude whatever the number of waves.
    """
    f = np.exp(rng.uniform(np.log(f_lo), np.log(f_hi), n_waves))
    w = rng.normal(size=(n_waves, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    w *= f[:, None]
    phase = rng.uniform(0, 2 * np.pi, n_waves)
    amp = f**-beta
    amp /= np.sqrt((amp**2).sum() / 2)
    # float32 for the waves (a faster sin; displacement needs no more precision)
    w32, ph32, amp32 = w.T.astype(np.float32), phase.astype(np.float32), amp.astype(np.float32)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        arg = np.asarray(points[s : s + chunk], np.float32) @ w32
        arg += ph32
        np.sin(arg, out=arg)
        out[s : s + chunk] = arg @ amp32
    return out


def merge(parts: list[Part]) -> Part:
    """Concatenate parts into one indexed mesh (vertex and face order follow the list)."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    verts = np.concatenate([v for v, _ in parts])
    faces = np.concatenate([f + o for (_, f), o in zip(parts, offsets, strict=False)])
    return verts, faces


def rotation_y(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def instance(part: Part, rotations: np.ndarray, scales: np.ndarray, translations: np.ndarray) -> Part:
    """K copies of a part: v_k = R_k (s_k * v) + t_k, faces offset per copy (one array op)."""
    v, f = part
    k = len(translations)
    if k == 0:
        return np.zeros((0, 3), v.dtype), np.zeros((0, 3), f.dtype)
    s = np.broadcast_to(np.asarray(scales, np.float64).reshape(k, -1), (k, 3))
    vk = np.einsum("kij,kvj->kvi", rotations, v[None, :, :] * s[:, None, :]) + translations[:, None, :]
    fk = f[None, :, :] + (np.arange(k) * len(v))[:, None, None]
    return vk.reshape(-1, 3), fk.reshape(-1, 3)


def strip(n_triangles: int, p0: np.ndarray, along: np.ndarray, across: np.ndarray) -> Part:
    """A triangle strip with exactly `n_triangles` triangles (fills a count to the exact target)."""
    n = int(n_triangles)
    if n <= 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    k = np.arange(n + 2)
    verts = p0 + (k // 2)[:, None] * along + (k % 2)[:, None] * across
    i = np.arange(n)
    even = (i % 2) == 0
    faces = np.where(even[:, None], np.stack([i, i + 1, i + 2], 1), np.stack([i + 1, i, i + 2], 1))
    return verts, faces
