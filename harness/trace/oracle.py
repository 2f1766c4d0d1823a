"""Intel Embree (through embreex) as the tracer's correctness oracle.

The speed peer is the C++ one (`harness.trace.peer`): embreex calls `rtcIntersect1`, one ray at a
time from Python, Embree's slowest way for coherent rays, so its times are no fair peer. Here
Embree answers what the closest hit of each ray is. `EmbreeOracle(mesh)` uploads the mesh and
commits Embree's BVH (`build_seconds`: the commit, measured as the first 1-ray query, because
embreex's upload copies triangle by triangle). `trace(rays, threads)` runs the
same float32 rays with `rtcIntersect1` on `threads` Python threads over contiguous chunks
(embreex releases the GIL).

Embree's rays start at t = 0 (embreex exposes no tnear), so a ray with a t range [tmin, tmax] is
traced from `origin + tmin * direction` over `tmax - tmin` and its t shifted back; this differs
from the device's t by rounding only. Rays Embree leaves undefined (non-finite components or t
range, tmin > tmax) are reported as misses without being traced; the device kernel misses them too.

`robust` is Embree's RTC_SCENE_FLAG_ROBUST: embreex's `EmbreeScene(robust=True)` is its default and
the oracle's; `robust=False` is the faster mode that may leave cracks (the peer's own trade-off).

`agreement` compares two hit records: the share of rays whose hit/miss and triangle id agree, and
the largest |t - t_ref| among rays whose ids differ (ties on shared edges should be tiny).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from harness.trace.rays import Hits, Rays

EMBREE_MISS_T = 1e30  # embreex leaves tfar at its 1e37 (or the given distance) on a miss


class EmbreeOracle:
    def __init__(self, mesh, robust: bool = True):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        t0 = time.perf_counter()
        self.robust = robust
        self.scene = rtcs.EmbreeScene(robust=robust)
        self._mesh = TriangleMesh(
            self.scene, np.ascontiguousarray(mesh.vertices, np.float32), np.ascontiguousarray(mesh.faces, np.uint32)
        )
        t1 = time.perf_counter()
        self.scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), output=1)
        t2 = time.perf_counter()
        self.upload_seconds = t1 - t0
        self.build_seconds = t2 - t1
        self.n_triangles = mesh.n_triangles

    def trace(self, rays: Rays, threads: int = 1) -> Hits:
        """Closest hits of the rays on `threads` threads (wall time in `self.last_seconds`)."""
        o, d, lo_t, hi_t = rays.origins, rays.directions, rays.tmin, rays.tmax
        with np.errstate(invalid="ignore", over="ignore"):
            valid = np.isfinite(o).all(1) & np.isfinite(d).all(1) & np.isfinite(lo_t) & ~np.isnan(hi_t) & (lo_t <= hi_t)
            shift = valid & (lo_t != 0)
            oo = np.where(shift[:, None], o + lo_t[:, None] * d, o).astype(np.float32)
            dists = np.where(shift, hi_t - lo_t, hi_t).astype(np.float32)
        idx = np.flatnonzero(valid)
        oo, dd, dists = np.ascontiguousarray(oo[idx]), np.ascontiguousarray(d[idx]), np.ascontiguousarray(dists[idx])
        n = len(idx)
        t = np.full(rays.n, np.inf, np.float32)
        prim = np.full(rays.n, -1, np.int32)
        u = np.zeros(rays.n, np.float32)
        v = np.zeros(rays.n, np.float32)
        parts = [None] * max(threads, 1)
        bounds = np.linspace(0, n, len(parts) + 1).astype(int)

        def work(k):
            a, b = bounds[k], bounds[k + 1]
            parts[k] = self.scene.run(oo[a:b], dd[a:b], dists=dists[a:b], output=1) if b > a else None

        t0 = time.perf_counter()
        if len(parts) == 1:
            work(0)
        else:
            ts = [threading.Thread(target=work, args=(k,)) for k in range(len(parts))]
            for th in ts:
                th.start()
            for th in ts:
                th.join()
        self.last_seconds = time.perf_counter() - t0
        for k, res in enumerate(parts):
            if res is None:
                continue
            sel = idx[bounds[k] : bounds[k + 1]]
            p = res["primID"].astype(np.int32)
            hit = p >= 0
            prim[sel] = np.where(hit, p, -1)
            t[sel] = np.where(hit, res["tfar"] + np.where(shift[sel], lo_t[sel], 0), np.inf)
            u[sel] = np.where(hit, res["u"], 0)
            v[sel] = np.where(hit, res["v"], 0)
        return Hits(t, prim, u, v)


def agreement(ours: Hits, ref: Hits, diagonal: float = 1.0) -> dict[str, float]:
    """Share of rays with the same hit/miss and triangle id, and the t differences where they differ."""
    same = ours.prim == ref.prim
    differ = ~same
    both = differ & (ours.prim >= 0) & (ref.prim >= 0)
    hit_miss = differ & ~both
    dt = np.abs(ours.t[both].astype(np.float64) - ref.t[both])
    max_dt = float(dt.max()) if len(dt) else 0.0
    return {
        "rays": int(ours.n),
        "agree_share": float(same.mean()) if ours.n else 1.0,
        "id_differ": int(both.sum()),
        "hit_miss_differ": int(hit_miss.sum()),
        "max_dt_id_differ": max_dt,
        "max_dt_rel_diagonal": max_dt / diagonal if diagonal > 0 else max_dt,
        "hit_share": float((ref.prim >= 0).mean()) if ours.n else 0.0,
    }
