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
- grid references (a build's L, counted before it is allocated): about BYTES_PER_REFERENCE bytes
  of host memory per reference at the build's peak (28 B measured as the slope of peak RSS over
  references of `build --overlap bbox --repeat 1 --no-cpu-reference` on meshes of 600 and 1,200
  triangles that each span the box, 1.6e6 and 7.0e6 references, compressed, uncompressed and
  compact alike, PoCL on the 2-core Xeon VM), so references * BYTES_PER_REFERENCE must fit in this
  machine's memory; and L (4 B per reference) must fit in one allocation of the device
  (CL_DEVICE_MAX_MEM_ALLOC_SIZE).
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
BYTES_PER_REFERENCE = 28
L_BYTES_PER_REFERENCE = 4  # a uint32 triangle index
RUN_BASE_BYTES = 256 * MIB
SCENE_STEP = "scene generation or loading"
# (bytes per triangle, fixed bytes) of each step's peak above RUN_BASE_BYTES, in the run's order:
# the slope and intercept between two sizes of one scan, the largest of the runs measured, rounded
# up (docs/RESULTS.md, "Where the bytes go", "The render's peak" and "The render's and the build's
# peaks under 150 B per triangle"); the render's fixed part covers a 1024^2 frame's buffers.
STEPS: dict[str, tuple[float, int]] = {
    SCENE_STEP: (32, 480 * MIB),
    "build (compressed)": (75, 64 * MIB),
    "build (uncompressed)": (130, 64 * MIB),
    "build (compact)": (110, 96 * MIB),
    "build (rank)": (95, 64 * MIB),
    "build (two_level)": (176, 96 * MIB),
    "render: oracle": (95, 96 * MIB),
    "render: Embree peer": (134, 96 * MIB),
    "render: traced variants beside the peer": (150, 256 * MIB),
    # the scale experiment's steps, each alone (harness.experiments.scale; the slopes between its
    # 64 M and 128 M triangle sizes, docs/RESULTS.md "The scale experiment")
    "trace (one variant)": (92, 384 * MIB),
    "Embree BVH (default)": (131, 128 * MIB),
    "Embree BVH (compact)": (72, 160 * MIB),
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


def check_positive(what: str, value: float) -> None:
    """A finite number above 0 (a density, a scale, a budget)."""
    check_finite(what, value)
    if not value > 0:
        raise GridbenchError(f"{what} must be positive, got {value:g}")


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


MAX_SEED = 2**32 - 1  # the generators' seeds (numpy's SeedSequence takes non-negative ints; 32 bits is every seed used)


def check_seed(what: str, seed: int) -> int:
    if not 0 <= seed <= MAX_SEED:
        raise GridbenchError(f"{what} must be an integer from 0 to {MAX_SEED}, got {seed}")
    return seed


def check_threads(what: str, n: int) -> int:
    if n > MAX_THREADS:
        raise GridbenchError(f"{what} = {n} threads is more than {MAX_THREADS}")
    return n


def check_triangles(what: str, n: int, steps=None) -> int:
    """A scene's triangle count (a stand-in's scale times its paper count): refused, before
    anything runs, where a step of the run (`steps`, default every one of STEPS) would not fit in
    this machine's memory."""
    memory = memory_bytes()
    for step in STEPS if steps is None else steps:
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


def _size(n: float) -> str:
    return _gib(n) if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def device_max_alloc(device) -> int:
    """CL_DEVICE_MAX_MEM_ALLOC_SIZE of a harness.cl.Device: the largest buffer it takes."""
    return int(device.device.max_mem_alloc_size)


def check_references(what: str, references: int, device) -> None:
    """A build's counted references (the total of its count pass, before L is allocated): the
    build's peak must fit in this machine's memory and L in one device allocation."""
    need = references * BYTES_PER_REFERENCE
    if need > memory_bytes():
        raise GridbenchError(
            f"{what}: the grid counts {references:,} triangle references: at about {BYTES_PER_REFERENCE} B per "
            f"reference the build needs {_size(need)}, beyond this machine's {_size(memory_bytes())} (at most "
            f"{memory_bytes() // BYTES_PER_REFERENCE:,} references); lower rho, use --overlap exact or a smaller scene"
        )
    largest = device_max_alloc(device)
    if references * L_BYTES_PER_REFERENCE > largest:
        raise GridbenchError(
            f"{what}: the grid counts {references:,} triangle references, {_size(references * L_BYTES_PER_REFERENCE)} "
            f"of L, beyond the device's largest allocation (CL_DEVICE_MAX_MEM_ALLOC_SIZE {_size(largest)}, at most "
            f"{largest // L_BYTES_PER_REFERENCE:,} references); lower rho, use --overlap exact or a smaller scene"
        )


# With the bbox test the overlap iterator (kernels/common.h) visits every cell of a triangle's
# bounding box in each of the build's three per-triangle stages, so a build's time goes with these
# candidate cells, not with its references (the exact test walks only the cells near each
# triangle's plane). The paper's stand-ins have 5 to 9 per triangle; triangles whose boxes span the
# grid (stacked copies of one large triangle) have as many as the grid has cells.
CANDIDATES_PER_TRIANGLE_WARN = 100
CANDIDATES_WARN = 10**6
_warned: set[tuple[int, tuple[int, int, int]]] = set()


CANDIDATE_SAMPLE = 2**18  # triangles the warning's count reads at most: an even sample of larger meshes


def candidate_cells(vertices, faces, geom, sample: int = CANDIDATE_SAMPLE) -> int:
    """Cells in the triangles' bounding boxes, summed: what the build's overlap loops visit. Above
    `sample` triangles, estimated from every k-th one: the warning needs the order of magnitude,
    and the exact count of a scan costs seconds of numpy before every bbox build."""
    import numpy as np

    v, f = np.asarray(vertices, np.float32), np.asarray(faces)
    step = max(1, -(-len(f) // sample))
    total, f = len(f), f[::step]
    count = np.ones(len(f), np.int64)
    for axis in range(3):  # one axis at a time: a few bytes per triangle at peak, not the corners' 36
        corners = [v[f[:, k], axis] for k in range(3)]
        lo, hi = np.minimum(np.minimum(*corners[:2]), corners[2]), np.maximum(np.maximum(*corners[:2]), corners[2])
        cells = [
            np.clip(np.floor((x - geom.lo[axis]) * geom.inv_cell_size[axis]), 0, geom.res[axis] - 1) for x in (lo, hi)
        ]
        count *= (cells[1] - cells[0] + 1).astype(np.int64)
    return int(count.sum()) if step == 1 else round(int(count.sum()) * total / max(len(f), 1))


def warn_candidate_cost(mesh, geom, key: int) -> None:
    """Before a bbox build (once per uploaded mesh `key` and grid): say when its triangles' bounding
    boxes hold far more cells than a scene's usually do, since the build's time goes with them."""
    from harness.errors import warn

    if (key, tuple(geom.res)) in _warned:
        return
    _warned.add((key, tuple(geom.res)))
    n = candidate_cells(mesh.vertices, mesh.faces, geom)
    about = "" if mesh.n_triangles <= CANDIDATE_SAMPLE else "about "
    if n > CANDIDATES_WARN and n > CANDIDATES_PER_TRIANGLE_WARN * mesh.n_triangles:
        warn(
            f"{mesh.name}: the build visits {about}{n:,} candidate cells ({n / mesh.n_triangles:,.0f} per triangle: "
            f"bounding boxes that span much of the {geom.cells:,}-cell grid) in each of its three per-triangle "
            "stages; its time goes with that count, not with the references"
        )
