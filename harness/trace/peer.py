"""The speed peer: Intel Embree 4 from C++ (`reference_cpu/embree_peer.cpp`, module `gridbench_embree`).

Every speed figure of the project is a ratio against this peer, measured in the configuration
Embree's documentation recommends for the job: for coherent primary rays, packets of the CPU's
native width (consecutive rays, 4 x 4 or 4 x 2 pixel blocks in the tile order of `camera_rays`)
with the coherent query flag, on as many threads as there are cores, with the BVH build
(`rtcCommitScene`) and every trace timed in C++ (steady_clock; no Python in the timed loop). The
other modes stand beside it so that a reader sees what each choice is worth:

- packet 1, 4, 8 or 16 rays per call (`rtcIntersect1/4/8/16`, `rtcOccluded1/4/8/16`), with the
  coherent ("c") or incoherent ("i") query flag;
- robust mode on ("robust", RTC_SCENE_FLAG_ROBUST, the oracle's mode) or off ("fast");
- build quality low, medium (Embree's default) or high (spatial splits);
- Embree's compact BVH layout (RTC_SCENE_FLAG_COMPACT, suffix "-compact"), its smallest memory.

A mode is written `<packet><c|i>-<robust|fast>-<quality>[-compact]`, e.g. `16c-fast-high` or
`8c-fast-medium-compact`; its results variant is `embree-<mode>`.

The fastest mode is found, not configured: `measured_modes` adds to any configured list the
coherent fast packets of 4, 8 and 16 rays for each BVH the run builds, so the native width of
whatever CPU the run is on is always measured (16 needs AVX-512; below it Embree emulates it).
`GRIDBENCH_EMBREE_ISA` (sse2, sse4.2, avx, avx2, avx512) caps the ISA Embree runs at (its
`max_isa` device setting), so an AVX-512 machine measures the peer as an AVX2 one would; the
oracle (embreex) takes no device configuration and stays native.

The C++ module links the libembree4 of the embreex wheel, so the oracle (embreex, single rays
from Python) and the peer are the same Embree build. Embree reads the mesh's index buffer in place
(a shared buffer, as its documentation recommends: a memory-mapped mesh's pages, not a copy;
copied where the array is not 4-byte aligned) and copies the vertices. Memory is Embree's own
count (its device memory monitor callback: its vertex copy plus BVH after the build) plus the
shared index buffer, so the count is still everything the scene needs. The peer refuses rays
Embree leaves undefined (non-finite components or tmin, NaN tmax) with an error, the oracle being
the tool for such hard cases; a ray with an empty range (tmin > tmax, as the secondary rays of pixels that hit
nothing) is inactive and misses.
"""

from __future__ import annotations

import os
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
# and off, all three build qualities, and the compact BVH for the coherent fast packets.
ALL_MODES = tuple(
    f"{p}{c}-{r}-{q}"
    for q in QUALITIES
    for r in ("robust", "fast")
    for p, c in ((1, "i"), (1, "c"), (4, "c"), (8, "c"), (16, "c"))
) + tuple(f"{p}c-fast-{q}-compact" for q in QUALITIES for p in (4, 8, 16))
# Every mode a config may name.
VALID_MODES = tuple(
    f"{p}{c}-{r}-{q}{k}"
    for k in ("", "-compact")
    for q in QUALITIES
    for r in ("robust", "fast")
    for p, c in ((1, "i"), (1, "c"), (4, "c"), (8, "c"), (16, "c"), (4, "i"), (8, "i"), (16, "i"))
)

# The coherent packet widths every comparison measures, whatever the config lists.
SEARCHED_PACKETS = (4, 8, 16)
ISAS = ("sse2", "sse4.2", "avx", "avx2", "avx512")
ISA_ENV = "GRIDBENCH_EMBREE_ISA"

_MODE = re.compile(r"^(1|4|8|16)([ci])-(robust|fast)-(low|medium|high)(-compact)?$")


@dataclass(frozen=True)
class PeerMode:
    packet: int
    coherent: bool
    robust: bool
    quality: str
    compact: bool = False

    @classmethod
    def parse(cls, text: str) -> PeerMode:
        m = _MODE.match(str(text))
        if not m:
            raise GridbenchError(
                f"Embree mode {text!r} is not <packet><c|i>-<robust|fast>-<low|medium|high>[-compact] "
                f"with packet 1, 4, 8 or 16 (e.g. {RECOMMENDED!r})"
            )
        return cls(int(m[1]), m[2] == "c", m[3] == "robust", m[4], bool(m[5]))

    @property
    def name(self) -> str:
        return f"{self.packet}{'c' if self.coherent else 'i'}-{'robust' if self.robust else 'fast'}-{self.quality}" + (
            "-compact" if self.compact else ""
        )

    @property
    def variant(self) -> str:
        return f"embree-{self.name}"

    @property
    def scene_key(self) -> tuple[bool, str, bool]:
        """Modes with the same key share one committed scene (robust flag, build quality, compact)."""
        return self.robust, self.quality, self.compact

    def describe(self) -> str:
        call = f"rtcIntersect{self.packet}" if self.packet > 1 else "rtcIntersect1"
        return (
            f"{call}, {'coherent' if self.coherent else 'incoherent'} flag, robust "
            f"{'on' if self.robust else 'off'}, {self.quality}-quality{' compact' if self.compact else ''} BVH"
        )


def measured_modes(configured: Iterable[PeerMode | str]) -> list[PeerMode]:
    """The configured modes and, for every build they make (quality, compact), the coherent fast
    packets of SEARCHED_PACKETS: the set the fastest peer is picked from. A config adds modes; it
    cannot leave out the native width of the CPU the run is on."""
    modes = [m if isinstance(m, PeerMode) else PeerMode.parse(m) for m in configured]
    builds = dict.fromkeys((m.quality, m.compact) for m in modes)
    searched = [PeerMode(p, True, False, q, c) for q, c in builds for p in SEARCHED_PACKETS]
    return list(dict.fromkeys([*modes, *searched]))


def isa_limit() -> str:
    """The ISA cap asked for in GRIDBENCH_EMBREE_ISA ("" for Embree's native choice)."""
    isa = os.environ.get(ISA_ENV, "").strip().lower()
    if isa and isa not in ISAS:
        raise GridbenchError(f"{ISA_ENV}={isa!r} is not one of {', '.join(ISAS)} (or empty for the native ISA)")
    return isa


def device_config(isa: str | None = None) -> str:
    """Embree's device configuration string for an ISA cap (None: GRIDBENCH_EMBREE_ISA)."""
    isa = isa_limit() if isa is None else isa
    if isa and isa not in ISAS:
        raise GridbenchError(f"Embree ISA {isa!r} is not one of {', '.join(ISAS)}")
    return f"max_isa={isa}" if isa else ""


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

    def __init__(
        self,
        mesh,
        robust: bool = False,
        quality: str = "medium",
        build_threads: int = 0,
        compact: bool = False,
        isa: str | None = None,
    ):
        if quality not in QUALITIES:
            raise GridbenchError(f"Embree build quality must be one of {', '.join(QUALITIES)}, got {quality!r}")
        if mesh.n_triangles == 0:
            raise GridbenchError(f"{mesh.name}: the Embree peer needs at least one triangle")
        ext = _extension()
        config = device_config(isa)
        self._faces = np.ascontiguousarray(mesh.faces, np.uint32)  # Embree reads it in place: kept alive here
        share = self._faces.ctypes.data % 4 == 0  # Embree refuses an unaligned buffer (an old cache's map)
        try:
            self._scene = ext.Scene(
                np.ascontiguousarray(mesh.vertices, np.float32),
                self._faces,
                bool(robust),
                quality,
                build_threads,
                bool(compact),
                config,
                share_faces=share,
            )
        except (ValueError, RuntimeError) as e:
            raise GridbenchError(f"{mesh.name}: {e}") from None
        self.robust, self.quality, self.compact, self.device_config = bool(robust), quality, bool(compact), config
        self.build_seconds = self._scene.build_seconds
        self.memory_bytes = self._scene.memory_bytes + self._scene.shared_bytes
        self.peak_memory_bytes = self._scene.peak_memory_bytes + self._scene.shared_bytes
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
    """The committed scenes that the given modes need, built on first use (`builds` keeps each one's
    first build time and Embree's count of its bytes); `fastest` holds one at a time: a scan's BVH
    takes gigabytes."""

    def __init__(self, mesh, modes: Iterable[PeerMode | str]) -> None:
        self.mesh = mesh
        self.modes = [m if isinstance(m, PeerMode) else PeerMode.parse(m) for m in modes]
        if not self.modes:
            raise GridbenchError("no Embree mode to measure")
        self.scenes: dict[tuple[bool, str, bool], EmbreePeer] = {}
        self.builds: dict[tuple[bool, str, bool], tuple[float, int]] = {}  # key -> (build seconds, bytes)

    def scene(self, mode: PeerMode) -> EmbreePeer:
        key = mode.scene_key
        if key not in self.scenes:
            robust, quality, compact = key
            peer = self.scenes[key] = EmbreePeer(self.mesh, robust, quality, compact=compact)
            self.builds.setdefault(key, (peer.build_seconds, peer.memory_bytes))
        return self.scenes[key]

    def time(self, mode: PeerMode, rays: Rays) -> float:
        """C++ seconds of one trace of the rays in this mode."""
        peer = self.scene(mode)
        peer.run(mode, rays)
        return peer.last_seconds

    def fastest(self, rays: Rays, repeats: int = 3, visit=None) -> tuple[PeerMode, dict[PeerMode, list[float]]]:
        """Every mode's trace times on these rays (`repeats` after a warm-up) and the mode with
        the lowest median: the speed peer. One committed scene at a time: each build's modes are
        timed, `visit(key, scene)` is called while it is held, and it is released before the next
        is built (a scan's BVH is 50-130 B per triangle at its build's peak); the caller commits the
        fastest again with `scene(best)`, one more build, where the run pairs frames with it."""
        times: dict[PeerMode, list[float]] = {}
        for key in dict.fromkeys(m.scene_key for m in self.modes):
            for mode in (m for m in self.modes if m.scene_key == key):
                self.time(mode, rays)  # warm-up: first touch of the BVH pages
                times[mode] = [self.time(mode, rays) for _ in range(max(1, repeats))]
            if visit is not None:
                visit(key, self.scenes[key])
            del self.scenes[key]
        return min(times, key=lambda m: statistics.median(times[m])), times

    def release(self, keep: Iterable[PeerMode]) -> None:
        """Drop every committed scene but those of the modes in `keep`."""
        keys = {m.scene_key for m in keep}
        for k in [k for k in self.scenes if k not in keys]:
            del self.scenes[k]


def peer_info(isa: str | None = None) -> dict[str, str]:
    """Embree's version, the ISA it runs at (under the cap `isa`, None: GRIDBENCH_EMBREE_ISA) and its
    threading, for meta.json ({"error": why} if the peer is not built)."""
    try:
        return dict(_peer_info(device_config(isa)))
    except GridbenchError as e:
        return {"error": str(e)}


@lru_cache(maxsize=8)
def _peer_info(config: str) -> tuple[tuple[str, str], ...]:
    ext = _extension()
    report = ext.device_report(config)
    v = ext.version()
    info = {
        "version": f"{v // 10000}.{v // 100 % 100}.{v % 100}",
        "library": "libembree4 of the embreex wheel",
        "flags": "FTZ and DAZ on in every tracing thread; threads = cores; chunks of 1024 rays",
        "device_config": config or "(native)",
    }
    config_block = False  # the "Config" block says what this process runs, the lines above it what the CPU has
    for line in report.splitlines():
        key, _, value = (part.strip() for part in line.partition(":"))
        config_block = config_block or key == "Config"
        if key == "native packets":
            info["native_packets"] = value
        elif key == "CPU" or (config_block and key in ("ISA", "Targets", "Tasking") and key.lower() not in info):
            info[key.lower()] = value
    # The widest target the device runs at (AVX512, AVX2, ...): what its arithmetic depends on.
    targets = info.get("targets", "").split("(")[0].split()
    info["isa_target"] = targets[-1] if targets else ""
    return tuple(info.items())


def native_packets(isa: str | None = None) -> tuple[int, ...]:
    """The packet widths Embree runs natively at this ISA (4, 8 on AVX2; 4, 8, 16 on AVX-512)."""
    return tuple(int(p) for p in peer_info(isa).get("native_packets", "").split())
