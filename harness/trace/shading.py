"""Shading and per-scene effects, and `Renderer`, which makes frames.

A scene declares its effects (`Scene.effects`, `("diffuse",)` by default as in the paper; a config's
[[scenes]] entry sets them with `effects = [...]`; harness.trace.effects parses them):
- `diffuse`: Lambertian shading with the viewer-facing geometric normal and the scene's point
  light, in its own kernel (`shade_diffuse`) after the primary trace. Always on.
- `shadows`: one shadow ray per primary hit towards the light (`make_shadow_rays`, then the any-hit
  walk `trace_occlusion`).
- `ao` (or `ao:N`, N rays, default 8): ambient occlusion rays in the hemisphere of the hit
  (`make_ao_rays`, `trace_occlusion`).
Only declared effects are compiled in (`EFFECT_SHADOWS`, `EFFECT_AO` + `AO_SAMPLES`) and run;
without them the program has no code for them and no secondary ray is cast. Every stage is its
own launch with a stable name (trace_primary, shade_diffuse, make_shadow_rays, trace_shadow,
make_ao_rays, trace_ao), so secondary rays are timed apart; `Frame.rays` counts them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness.cl import StageTimes
from harness.errors import GridbenchError
from harness.trace.effects import DEFAULT_AO_SAMPLES, EFFECTS, Effects  # noqa: F401 (re-exported)
from harness.trace.rays import Hits, Rays, camera_rays
from harness.trace.tracer import DeviceRays, GridTracer

SECONDARY_OFFSET = 1e-5  # secondary ray origins move off the surface by this share of the diagonal
AO_RADIUS = 0.1  # AO rays reach this share of the diagonal
AMBIENT = 0.2


@dataclass
class Frame:
    width: int
    height: int
    rgba: np.ndarray  # (height, width, 4) uint8
    hits: Hits  # pixel order (i + width * j)
    stage_seconds: dict[str, float]
    rays: dict[str, int] = field(default_factory=dict)  # rays cast per kind (primary, shadow, ao)

    @property
    def depth(self) -> np.ndarray:
        return self.hits.t.reshape(self.height, self.width)

    @property
    def prim(self) -> np.ndarray:
        return self.hits.prim.reshape(self.height, self.width)


class Renderer:
    """One scene, grid and camera at a fixed size: rays and buffers are made once, frames often."""

    def __init__(
        self,
        device,
        mesh,
        grid,
        camera,
        light,
        effects=("diffuse",),
        width: int = 1024,
        height: int | None = None,
        local_size: int | None = None,
        tile: int = 16,
        rays: tuple[Rays, np.ndarray] | None = None,
        **tracer_kw,
    ):
        self.device = device
        self.effects = effects if isinstance(effects, Effects) else Effects.parse(effects)
        self.width, self.height = int(width), int(height or width)
        if self.width < 1 or self.height < 1:
            raise GridbenchError(f"image size must be positive, got {self.width}x{self.height}")
        self.tracer = GridTracer(device, mesh, grid, local_size=local_size, defines=self.effects.defines(), **tracer_kw)
        # `rays`: camera_rays(camera, width, height, tile) made once for the variants of a frame
        self.rays, self.order = rays if rays is not None else camera_rays(camera, self.width, self.height, tile)
        self.n = self.rays.n
        self.drays = self.tracer.upload(self.rays)
        self.out = self.tracer.alloc_hits(self.n)
        self.light = np.asarray(light if light is not None else camera.eye, np.float32)
        lo, hi = grid.geometry.lo, grid.geometry.hi
        self.diagonal = float(np.linalg.norm(hi.astype(np.float64) - lo))
        self.rgba = device.buffer(4 * self.n)
        d = device
        if self.effects.shadows:
            self.shadow = DeviceRays(
                self.n, d.buffer(12 * self.n), d.buffer(12 * self.n), d.buffer(4 * self.n), d.buffer(4 * self.n)
            )
            self.shadowed = d.buffer(self.n)
            self.shadow_counters = d.buffer(8 * self.n)
        if self.effects.ao_samples:
            m = self.n * self.effects.ao_samples
            self.ao = DeviceRays(m, d.buffer(12 * m), d.buffer(12 * m), d.buffer(4 * m), d.buffer(4 * m))
            self.ao_occluded = d.buffer(m)
            self.ao_counters = d.buffer(8 * m)

    def launch(self, times: StageTimes) -> None:
        """Enqueue one frame: primary trace, declared effects, shading."""
        tr, n, out = self.tracer, np.uint32(self.n), self.out
        tr.launch_closest(self.drays, out, times, "trace_primary")
        hit_args = (self.drays.org, self.drays.dir, out["t"], out["prim"], tr.tris, n)
        offset = np.float32(SECONDARY_OFFSET * self.diagonal)
        lx, ly, lz = (np.float32(c) for c in self.light)
        ls = tr.local_size
        shade_extra = []
        if self.effects.shadows:
            s = self.shadow
            self.device.launch(
                times,
                "make_shadow_rays",
                tr.kernel("make_shadow_rays"),
                self.n,
                ls,
                *hit_args,
                lx,
                ly,
                lz,
                offset,
                s.org,
                s.dir,
                s.tmin,
                s.tmax,
            )
            tr.launch_occlusion(s, self.shadowed, self.shadow_counters, times, "trace_shadow")
            shade_extra.append(self.shadowed)
        if self.effects.ao_samples:
            a = self.ao
            self.device.launch(
                times,
                "make_ao_rays",
                tr.kernel("make_ao_rays"),
                self.n,
                ls,
                *hit_args,
                np.float32(AO_RADIUS * self.diagonal),
                offset,
                np.uint32(0x5EED),
                a.org,
                a.dir,
                a.tmin,
                a.tmax,
            )
            tr.launch_occlusion(a, self.ao_occluded, self.ao_counters, times, "trace_ao")
            shade_extra.append(self.ao_occluded)
        self.device.launch(
            times,
            "shade_diffuse",
            tr.kernel("shade_diffuse"),
            self.n,
            ls,
            *hit_args,
            lx,
            ly,
            lz,
            np.float32(AMBIENT),
            *shade_extra,
            self.rgba,
        )

    def render(self, times: StageTimes | None = None) -> Frame:
        times = times if times is not None else StageTimes()
        self.launch(times)
        hits = self.tracer.read_hits(self.out, self.n)
        rgba = self.device.read(self.rgba, 4 * self.n, np.uint8).reshape(-1, 4)
        image = np.empty_like(rgba)
        image[self.order] = rgba
        n_hits = int((hits.prim >= 0).sum())
        rays = {"primary": self.n}
        if self.effects.shadows:
            rays["shadow"] = n_hits
        if self.effects.ao_samples:
            rays["ao"] = n_hits * self.effects.ao_samples
        return Frame(
            self.width,
            self.height,
            image.reshape(self.height, self.width, 4),
            hits.scattered(self.order),
            times.seconds(),
            rays,
        )

    def secondary_rays(self, kind: str) -> Rays:
        """The last frame's shadow or AO rays ("shadow", "ao") as host arrays, e.g. for Embree's
        occlusion queries on the same rays; misses' rays have an empty t range (tmax < tmin)."""
        if (
            kind not in ("shadow", "ao")
            or (kind == "shadow" and not self.effects.shadows)
            or (kind == "ao" and not self.effects.ao_samples)
        ):
            raise GridbenchError(f"no {kind} rays: the renderer's effects are {'+'.join(self.effects.names)}")
        r, d = (self.shadow if kind == "shadow" else self.ao), self.device
        return Rays(
            d.read(r.org, 3 * r.n, np.float32).reshape(-1, 3),
            d.read(r.dir, 3 * r.n, np.float32).reshape(-1, 3),
            d.read(r.tmin, r.n, np.float32),
            d.read(r.tmax, r.n, np.float32),
        )
