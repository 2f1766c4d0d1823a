"""The speed peer: Intel Embree 4 from C++ (`reference_cpu/embree_peer.cpp`, module `gridbench_embree`).

Every speed figure of the project is a ratio against this peer, measured in the configuration
Embree's documentation recommends for the job: for coherent primary rays, packets of 16
consecutive rays (a 4 x 4 pixel block in the tile order of `camera_rays`) with the coherent query
flag, on as many threads as there are cores, with the BVH build (`rtcCommitScene`) and every
trace timed in C++ (steady_clock; no Python in the timed loop). The other modes stand beside it
so that a reader sees what each choice is worth:

- packet 1, 4, 8 or 16 rays per call (`rtcIntersect1/4/8/16`, `rtcOccluded1/4/8/16`), with the
  coherent ("c") or incoherent ("i") query flag;
- robust mode on ("robust", RTC_SCENE_FLAG_ROBUST, the oracle's mode) or off ("fast");
- build quality low, medium (Embree's default) or high (spatial splits).

A mode is written `<packet><c|i>-<robust|fast>-<quality>`, e.g. `16c-fast-high`; its results
variant is `embree-<mode>`. The C++ module links the libembree4 of the embreex wheel, so the
oracle (embreex, single rays from Python) and the peer are the same Embree build. Memory is
Embree's own count (its device memory monitor callback): geometry plus BVH after the build.
The peer refuses rays Embree leaves undefined (non-finite components or tmin, NaN tmax) with an
error, the oracle being the tool for such hard cases; a ray with an empty range (tmin > tmax, as
the secondary rays of pixels that hit nothing) is inactive and misses.
"""

from __future__ import annotations

import re
import statistics
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from harness.errors import GridbenchError
from harness.trace.rays import Hits, Rays

QUALITIES = ("low", "medium", "high")
# What Embree's documentation recommends for coherent primary rays, and what the report names first.
RECOMMENDED = "16c-fast-medium"
# Every mode the benchmark measures: each packet width coherent, single rays both ways, robust on
# and off, all three build qualities.
ALL_MODES = tuple(
    f"{p}{c}-{r}-{q}"
    for q in QUALITIES
    for r in ("robust", "fast")
    for p, c in ((1, "i"), (1, "c"), (4, "c"), (8, "c"), (16, "c"))
)

_MODE = re.compile(r"^(1|4|8|16)([ci])-(robust|fast)-(low|medium|high)$")


@dataclass(frozen=True)
class PeerMode:
    packet: int
    coherent: bool
    robust: bool
    quality: str

    @classmethod
    def parse(cls, text: str) -> PeerMode:
        m = _MODE.match(str(text))
        if not m:
            raise GridbenchError(
                f"Embree mode {text!r} is not <packet><c|i>-<robust|fast>-<low|medium|high> "
                f"with packet 1, 4, 8 or 16 (e.g. {RECOMMENDED!r})"
            )
        return cls(int(m[1]), m[2] == "c", m[3] == "robust", m[4])

    @property
    def name(self) -> str:
        return f"{self.packet}{'c' if self.coherent else 'i'}-{'robust' if self.robust else 'fast'}-{self.quality}"

    @property
    def variant(self) -> str:
        return f"embree-{self.name}"

    @property
    def scene_key(self) -> tuple[bool, str]:
        """Modes with the same key share one committed scene (robust flag, build quality)."""
        return self.robust, self.quality

    def describe(self) -> str:
        call = f"rtcIntersect{self.packet}" if self.packet > 1 else "rtcIntersect1"
        return (
            f"{call}, {'coherent' if self.coherent else 'incoherent'} flag, robust "
            f"{'on' if self.robust else 'off'}, {self.quality}-quality BVH"
        )


def is_peer_variant(variant: str) -> bool:
    return variant.startswith("embree-") and bool(_MODE.match(variant[len("embree-") :]))


def _extension():
    try:
        import gridbench_embree
    except ImportError as e:
        raise GridbenchError(
            "the C++ Embree peer (module gridbench_embree, sources in reference_cpu/) is not built "
            f"or does not load ({e}); run make bootstrap"
        ) from e
    return gridbench_embree


class EmbreePeer:
    """One committed Embree scene of a mesh (one robust flag, one build quality)."""

    def __init__(self, mesh, robust: bool = False, quality: str = "medium", build_threads: int = 0):
        if quality not in QUALITIES:
            raise GridbenchError(f"Embree build quality must be one of {', '.join(QUALITIES)}, got {quality!r}")
        if mesh.n_triangles == 0:
            raise GridbenchError(f"{mesh.name}: the Embree peer needs at least one triangle")
        ext = _extension()
        try:
            self._scene = ext.Scene(
                np.ascontiguousarray(mesh.vertices, np.float32),
                np.ascontiguousarray(mesh.faces, np.uint32),
                bool(robust),
                quality,
                build_threads,
            )
        except (ValueError, RuntimeError) as e:
            raise GridbenchError(f"{mesh.name}: {e}") from None
        self.robust, self.quality = bool(robust), quality
        self.build_seconds = self._scene.build_seconds
        self.memory_bytes = self._scene.memory_bytes
        self.peak_memory_bytes = self._scene.peak_memory_bytes
        self.last_seconds = 0.0

    def trace(self, rays: Rays, packet: int = 16, coherent: bool = True, threads: int = 0) -> Hits:
        """Closest hits; the C++ wall time of the trace is `self.last_seconds`."""
        n = rays.n
        t, prim = np.empty(n, np.float32), np.empty(n, np.int32)
        u, v = np.empty(n, np.float32), np.empty(n, np.float32)
        try:
            self.last_seconds = self._scene.intersect(
                *_ray_arrays(rays), t, prim, u, v, packet=packet, coherent=coherent, threads=threads
            )
        except (ValueError, RuntimeError) as e:
            raise GridbenchError(str(e)) from None
        return Hits(t, prim, u, v)

    def occluded(self, rays: Rays, packet: int = 16, coherent: bool = False, threads: int = 0) -> np.ndarray:
        """Bool per ray: blocked inside its t range (any hit); C++ wall time in `self.last_seconds`."""
        out = np.empty(rays.n, np.uint8)
        try:
            self.last_seconds = self._scene.occluded(
                *_ray_arrays(rays), out, packet=packet, coherent=coherent, threads=threads
            )
        except (ValueError, RuntimeError) as e:
            raise GridbenchError(str(e)) from None
        return out.astype(bool)

    def run(self, mode: PeerMode, rays: Rays, threads: int = 0) -> Hits:
        return self.trace(rays, mode.packet, mode.coherent, threads)


def _ray_arrays(rays: Rays):
    c = np.ascontiguousarray
    return (
        c(rays.origins, np.float32),
        c(rays.directions, np.float32),
        c(rays.tmin, np.float32),
        c(rays.tmax, np.float32),
    )


class PeerScenes:
    """The committed scenes that the given modes need, built on first use. `fastest` holds at most
    two at a time (the one being measured and the best so far): a scan's BVH takes gigabytes."""

    def __init__(self, mesh, modes: Iterable[PeerMode | str]) -> None:
        self.mesh = mesh
        self.modes = [m if isinstance(m, PeerMode) else PeerMode.parse(m) for m in modes]
        if not self.modes:
            raise GridbenchError("no Embree mode to measure")
        self.scenes: dict[tuple[bool, str], EmbreePeer] = {}
        self.builds: dict[tuple[bool, str], tuple[float, int]] = {}  # key -> (build seconds, bytes)

    def scene(self, mode: PeerMode) -> EmbreePeer:
        key = mode.scene_key
        if key not in self.scenes:
            peer = self.scenes[key] = EmbreePeer(self.mesh, *key)
            self.builds.setdefault(key, (peer.build_seconds, peer.memory_bytes))
        return self.scenes[key]

    def time(self, mode: PeerMode, rays: Rays) -> float:
        """C++ seconds of one trace of the rays in this mode."""
        peer = self.scene(mode)
        peer.run(mode, rays)
        return peer.last_seconds

    def fastest(
        self, rays: Rays, repeats: int = 3, release: bool = True
    ) -> tuple[PeerMode, dict[PeerMode, list[float]]]:
        """Every mode's trace times on these rays (`repeats` after a warm-up) and the mode with
        the lowest median: the speed peer. With `release`, only the best mode's scene is kept."""
        times: dict[PeerMode, list[float]] = {}
        for key in dict.fromkeys(m.scene_key for m in self.modes):
            for mode in (m for m in self.modes if m.scene_key == key):
                self.time(mode, rays)  # warm-up: first touch of the BVH pages
                times[mode] = [self.time(mode, rays) for _ in range(max(1, repeats))]
            best = min(times, key=lambda m: statistics.median(times[m]))
            for k in [k for k in self.scenes if release and k != best.scene_key]:
                del self.scenes[k]
        return best, times


@lru_cache(maxsize=1)
def peer_info() -> dict[str, str]:
    """Embree's version, the ISA it runs and its threading, for meta.json ({"error": why} if not built)."""
    try:
        ext = _extension()
    except GridbenchError as e:
        return {"error": str(e)}
    report = ext.device_report()
    v = ext.version()
    info = {
        "version": f"{v // 10000}.{v // 100 % 100}.{v % 100}",
        "library": "libembree4 of the embreex wheel",
        "flags": "FTZ and DAZ on in every tracing thread; threads = cores; chunks of 1024 rays",
    }
    config = False  # the "Config" block says what this process runs, the lines above it what the CPU has
    for line in report.splitlines():
        key, _, value = (part.strip() for part in line.partition(":"))
        config = config or key == "Config"
        if key == "native packets":
            info["native_packets"] = value
        elif key == "CPU" or (config and key in ("ISA", "Targets", "Tasking") and key.lower() not in info):
            info[key.lower()] = value
    return info
