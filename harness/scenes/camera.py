"""Pinhole camera per scene, and the primary rays it generates as plain float32 buffers.

Rays are data (docs/ARCHITECTURE.md, section 3): `primary_rays` returns origins and directions that the
OpenCL tracer and Embree both consume unchanged, so they trace exactly the same rays.
Pixel (i, j) (column i, row j from the top) gets its ray through the pixel centre; the
ray index is `i + width * j`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_deg: float = 45.0  # vertical field of view

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        eye, target, up = (np.asarray(a, np.float64) for a in (self.eye, self.target, self.up))
        w = target - eye
        w /= np.linalg.norm(w)
        u = np.cross(w, up)
        u /= np.linalg.norm(u)
        v = np.cross(u, w)
        return u, v, w

    def primary_rays(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) float32 origins and unit directions, N = width * height, row-major from the top."""
        u, v, w = self.basis()
        half_h = np.tan(np.radians(self.fov_deg) / 2)
        half_w = half_h * width / height
        xs = ((np.arange(width) + 0.5) / width * 2 - 1) * half_w
        ys = (1 - (np.arange(height) + 0.5) / height * 2) * half_h
        d = w[None, None, :] + xs[None, :, None] * u + ys[:, None, None] * v
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        dirs = d.reshape(-1, 3).astype(np.float32)
        origins = np.broadcast_to(np.asarray(self.eye, np.float32), dirs.shape).copy()
        return origins, dirs


def framing_camera(
    lo, hi, view_dir=(0.3, 0.25, 1.0), up=(0.0, 1.0, 0.0), fov_deg: float = 40.0, margin: float = 1.05
) -> Camera:
    """A camera looking at the box centre from `view_dir`, far enough that the box fills the view."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    centre = (lo + hi) / 2
    radius = np.linalg.norm(hi - lo) / 2
    d = np.asarray(view_dir, np.float64)
    d /= np.linalg.norm(d)
    dist = margin * radius / np.sin(np.radians(fov_deg) / 2)
    eye = centre + d * dist
    return Camera(tuple(eye), tuple(centre), tuple(up), fov_deg)


def fit_camera(
    points,
    view_dir=(0.3, 0.25, 1.0),
    up=(0.0, 1.0, 0.0),
    fov_deg: float = 40.0,
    margin: float = 1.02,
    aspect: float = 1.0,
    sample: int = 200_000,
) -> Camera:
    """A camera looking along -view_dir whose image just contains `points` (a pinhole fit).

    Unlike `framing_camera` (which fits the bounding sphere) this fits the points themselves, so a
    tall statue fills the image height instead of a circle around it. The target is the centre of
    the points' extent across the view; the distance is the smallest that keeps every point inside
    the field of view (times `margin`). At most `sample` points are used (evenly strided).
    """
    p = np.asarray(points, np.float64)
    if len(p) > sample:
        p = p[:: len(p) // sample + 1]
    d = np.asarray(view_dir, np.float64)
    d /= np.linalg.norm(d)
    w = -d
    u = np.cross(w, up)
    u /= np.linalg.norm(u)
    v = np.cross(u, w)
    pu, pv, pw = p @ u, p @ v, p @ w
    c_u, c_v = (pu.min() + pu.max()) / 2, (pv.min() + pv.max()) / 2
    centre_w = (pw.min() + pw.max()) / 2
    target = c_u * u + c_v * v + centre_w * w
    tan_h = np.tan(np.radians(fov_deg) / 2)
    tan_w = tan_h * aspect
    # eye = target - dist * w; a point is inside iff |pu - c_u| <= tan_w * (dist + pw - centre_w)
    du, dv, dw = np.abs(pu - c_u) * margin, np.abs(pv - c_v) * margin, pw - centre_w
    dist = max(float(np.max(du / tan_w - dw)), float(np.max(dv / tan_h - dw)), 1e-30)
    eye = target - dist * w
    return Camera(tuple(eye), tuple(target), tuple(up), fov_deg)
