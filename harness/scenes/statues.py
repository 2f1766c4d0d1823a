"""Scan-like stand-ins for Buddha, Thai Statue and Lucy: one detailed closed surface per statue.

A real range scan is one dense, mostly closed surface of triangles of similar area, inside a tall
bounding box that it fills only near its skin. The stand-in starts from a closed `box_lattice`
whose subdivisions follow the statue's proportions (so its quads are nearly square), maps it to a
star-shaped surface `p = dims * R(d) * d` around the centre (d the unit direction, never
self-intersecting while R > 0), and shapes R with

- a *silhouette*: smooth bumps and pinches over height and azimuth (head, neck, shoulders, a wide
  seated base for Buddha; stacked lobes for the Thai Statue's elephants; wings and a thin body for
  Lucy), and
- *carving*: a 1/f sum of plane waves whose amplitude sets how folded the skin is. The folds set how
  many grid cells the skin crosses, hence the non-empty fraction, and were calibrated so that the
  uncompressed/compressed grid memory ratio lands near the paper's (see `calibrate.py`).

The vertex count is T/2 + 2, as for a closed scan. Everything is whole-array numpy in chunks, the
lattice's vertices and faces included (in closed form), so a statue of hundreds of millions of
triangles is made holding little more than its own float32 vertices and uint32 faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.scenes.primitives import (
    box_lattice,
    lattice_faces,
    lattice_for,
    lattice_vertex_count,
    lattice_vertices,
    to_ellipsoid,
    wave_noise,
)


@dataclass(frozen=True)
class StatueShape:
    dims: tuple[float, float, float]  # half extents before shaping (y up)
    bumps: tuple[tuple[float, float, float, float, float], ...]  # (gain, h0, h_sigma, azimuth lobes, phase)
    carve: float  # RMS of the carving noise, relative to R
    f_lo: float  # carving frequencies (waves per unit length of the unit-height statue)
    f_hi: float
    waves: int = 48
    beta: float = 1.0  # amplitude spectrum ~ f^-beta


SHAPES = {
    # Seated figure: wide lap and base, round head over a thin neck, robe folds.
    "buddha": StatueShape(
        (0.55, 1.0, 0.45),
        (
            (0.30, -0.55, 0.30, 0, 0.0),
            (0.30, 0.82, 0.10, 0, 0.0),
            (-0.30, 0.62, 0.07, 0, 0.0),
            (0.12, 0.15, 0.25, 2, 0.0),
        ),
        carve=0.10,
        f_lo=10.0,
        f_hi=120.0,
        beta=0.3,
    ),
    # Three elephants back to back on a pedestal: three lobes in azimuth at two heights.
    "thai_statue": StatueShape(
        (0.55, 1.0, 0.50),
        (
            (0.25, -0.75, 0.15, 0, 0.0),
            (0.28, -0.20, 0.25, 3, 0.0),
            (0.22, 0.45, 0.20, 3, 1.0),
            (-0.18, 0.10, 0.06, 0, 0.0),
        ),
        carve=0.05,
        f_lo=3.0,
        f_hi=80.0,
    ),
    # Standing winged angel: thin in depth, wings wide in x over the upper half.
    "lucy": StatueShape(
        (0.60, 1.0, 0.33),
        (
            (-0.35, -0.20, 0.45, 2, 0.0),
            (0.25, 0.45, 0.25, 2, 0.0),
            (0.20, 0.88, 0.07, 0, 0.0),
            (-0.25, 0.72, 0.05, 0, 0.0),
        ),
        carve=0.05,
        f_lo=3.0,
        f_hi=100.0,
    ),
}


def statue(
    name: str,
    n_triangles: int,
    rng: np.random.Generator,
    progress=None,
    chunk: int = 1 << 21,
    face_chunk: int = 1 << 21,
    one_shot: bool = False,
) -> tuple[np.ndarray, np.ndarray, int]:
    """(float32 vertices, uint32 faces, exact count reached) of the named statue, shaped `chunk`
    vertices at a time (part of the generator: the float32 noise's sums group by chunk) and
    numbered `face_chunk` faces at a time; the lattice comes in closed form (`lattice_vertices`,
    `lattice_faces`), so what is held beside the result is one chunk's float64 scratch.
    `one_shot` makes the whole `box_lattice` first instead (the reference the chunks must equal)."""
    shape = SHAPES[name]
    dims = np.asarray(shape.dims)
    n = lattice_for(n_triangles, dims)
    whole = box_lattice(*n) if one_shot else None
    n_vertices = len(whole[0]) if whole else lattice_vertex_count(*n)
    if progress:
        progress(0.1)
    azphase = rng.uniform(0, 2 * np.pi, len(shape.bumps))
    noise_seed = rng.integers(2**63)
    verts = np.empty((n_vertices, 3), np.float32)
    for s in range(0, n_vertices, chunk):
        e = min(n_vertices, s + chunk)
        d = to_ellipsoid(whole[0][s:e] if whole else lattice_vertices(n, s, e))
        h, az = d[:, 1], np.arctan2(d[:, 2], d[:, 0])
        r = np.ones(len(d))
        for (gain, h0, sig, lobes, ph), aph in zip(shape.bumps, azphase, strict=False):
            g = gain * np.exp(-(((h - h0) / sig) ** 2))
            if lobes:
                g = g * np.cos(lobes * az + ph + (aph if lobes != 2 else 0.0)) ** 2
            r += g
        p = d * dims
        # same waves for every chunk: reseed the noise generator per chunk
        r *= 1.0 + shape.carve * wave_noise(
            p, np.random.default_rng(noise_seed), shape.waves, shape.f_lo, shape.f_hi, shape.beta
        )
        verts[s:e] = (p * np.maximum(r, 0.05)[:, None]).astype(np.float32)
        if progress:
            progress(0.1 + 0.6 * e / n_vertices)
    if whole:
        return verts, whole[1].astype(np.uint32), len(whole[1])
    n_faces = 4 * (n[0] * n[1] + n[1] * n[2] + n[2] * n[0])
    faces = np.empty((n_faces, 3), np.uint32)
    for at, f in lattice_faces(n, face_chunk):
        faces[at : at + len(f)] = f
    if progress:
        progress(1.0)
    return verts, faces, n_faces
