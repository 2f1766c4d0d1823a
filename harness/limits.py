"""Bounds on the sizes a user may ask for, in one place for the config and every command.

Each bound follows from something measurable and its message says which:
- image size: about BYTES_PER_PIXEL bytes of host memory per pixel at peak (rays, hits, counters
  and the shaded frame; 173 B measured from the peak RSS of `render --size 512` and `--size 2048`
  on PoCL), so size^2 * BYTES_PER_PIXEL must fit in this machine's memory; and the ray index is a
  32-bit int in the kernels.
- triangles (a stand-in's scale): every step of a run holds about `STEPS[step]` = (bytes per
  triangle, fixed bytes) above the run's own `RUN_BASE_BYTES` (the interpreter, OpenCL, Embree
  and the compiled programs) at its peak, measured per phase by harness.host_memory (meta.json's
  peak_rss_bytes, docs/RESULTS.md "Where the bytes go"); a scene is refused when one step would
  not fit in this machine's memory, and the message names that step.
- grid cells: rho * triangles is about the cell count, whose indices are uint32
  (harness.grids.resolution.MAX_CELLS).
- repeats: the median of more than MAX_REPEATS timed repeats says nothing the first thousand did
  not, and a run that asks for 10^20 would never end.
- every float is finite (`inf` is a TOML float).
"""

from __future__ import annotations

import math
import os

from harness.errors import GridbenchError

MIB = 2**20

BYTES_PER_PIXEL = 200
RUN_BASE_BYTES = 256 * MIB
# (bytes per triangle, fixed bytes) of each step's peak above RUN_BASE_BYTES, in the run's order:
# the slope and intercept between two sizes of one scan, rounded up (docs/RESULTS.md, "Where the
# bytes go"); the render's fixed part covers a 1024^2 frame's buffers.
STEPS: dict[str, tuple[float, int]] = {
    "scene generation or loading": (32, 480 * MIB),
    "build (compressed)": (92, 64 * MIB),
    "build (uncompressed)": (162, 64 * MIB),
    "build (compact)": (122, 64 * MIB),
    "build (rank)": (76, 64 * MIB),
    "build (two_level)": (176, 96 * MIB),
    "render: oracle": (139, 96 * MIB),
    "render: Embree peer": (139, 64 * MIB),
    "render: traced variants beside the peer": (234, 256 * MIB),
}
MAX_RAYS = 2**31 - 1  # the ray index is an int in the kernels
MAX_REPEATS = 1000


def memory_bytes() -> int:
    """This machine's physical memory (MemTotal), the budget every size bound is taken from."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError, AttributeError):
        return 2**40  # unknown: only the index bounds apply


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def max_size() -> int:
    """The largest square image a frame may have here."""
    by_memory = math.isqrt(memory_bytes() // BYTES_PER_PIXEL)
    return min(by_memory, math.isqrt(MAX_RAYS))


def step_bytes(step: str, n: int) -> int:
    """The resident bytes a run holds at the peak of `step` on a scene of `n` triangles."""
    per_triangle, fixed = STEPS[step]
    return int(RUN_BASE_BYTES + fixed + per_triangle * n)


def step_max_triangles(step: str, memory: int | None = None) -> int:
    per_triangle, fixed = STEPS[step]
    free = (memory_bytes() if memory is None else memory) - RUN_BASE_BYTES - fixed
    return max(0, int(free // per_triangle))


def max_triangles() -> int:
    """The largest scene every step fits here."""
    return min(step_max_triangles(step) for step in STEPS)


def check_finite(what: str, value) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise GridbenchError(f"{what} must be a finite number, got {value!r}")


def check_size(what: str, size: int) -> int:
    """A square image's edge in pixels."""
    if size < 1:
        raise GridbenchError(f"{what} must be positive, got {size}")
    limit = max_size()
    if size > limit:
        raise GridbenchError(
            f"{what} = {size} is too large: a frame needs about {BYTES_PER_PIXEL} B per pixel, "
            f"{_gib(size * size * BYTES_PER_PIXEL)} at this size, and this machine has "
            f"{_gib(memory_bytes())}; the largest size here is {limit}"
        )
    return size


def check_repeats(what: str, n: int) -> int:
    if n < 1:
        raise GridbenchError(f"{what} must be at least 1, got {n}")
    if n > MAX_REPEATS:
        raise GridbenchError(
            f"{what} = {n} is more than {MAX_REPEATS} repeats: a median over more says nothing "
            f"new and the run would not end in reasonable time"
        )
    return n


def check_budget(what: str, seconds: float) -> float:
    if seconds < 0:
        raise GridbenchError(f"{what} must be 0 (every repeat) or a positive number of seconds, got {seconds}")
    return seconds


MAX_THREADS = 1024


def check_threads(what: str, n: int) -> int:
    if n > MAX_THREADS:
        raise GridbenchError(f"{what} = {n} threads is more than {MAX_THREADS}")
    return n


def check_triangles(what: str, n: int) -> int:
    """A scene's triangle count (a stand-in's scale times its paper count): refused, before
    anything runs, where a step of the run would not fit in this machine's memory."""
    memory = memory_bytes()
    for step in STEPS:
        need = step_bytes(step, n)
        if need > memory:
            per_triangle, _ = STEPS[step]
            raise GridbenchError(
                f"{what} gives {n:,} triangles: the step {step!r} would hold about {_gib(need)} "
                f"({per_triangle:g} B per triangle above the run's own {_gib(RUN_BASE_BYTES)}), and this "
                f"machine has {_gib(memory)}; the most that step fits here is {step_max_triangles(step):,} triangles"
            )
    return n


def check_cells(what: str, rho: float, n: int) -> None:
    """rho * triangles is about the cell count of the paper's heuristic; cell indices are uint32."""
    from harness.grids.resolution import MAX_CELLS

    check_finite(what, rho)
    if rho * n > MAX_CELLS:
        raise GridbenchError(
            f"{what} = {rho:g} with {n:,} triangles gives about {rho * n:.3g} cells, beyond the "
            f"uint32 cell index limit {MAX_CELLS:,}; the largest rho for this scene is "
            f"{MAX_CELLS / n:.4g}"
        )
