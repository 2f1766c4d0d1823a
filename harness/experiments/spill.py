"""Grids kept on disk between the measurements of a scene, memory-mapped back when traced.

The build experiment makes every layout's grid and the render experiment traces them later: held
in memory, every layout's grid of a scan would be resident at once. Spilled, each grid's arrays
are `.npy` files under the run's folder, mapped read-only (the tracer reads them once, to
upload; nothing writes a built grid), so a grid's pages are the kernel's page cache, resident only
while a measurement reads them, and a grid dropped after its last use costs nothing. The files
live under `<run>.partial/spill/<scene>/` and go when the scene is done (`drop_scene`).
"""

from __future__ import annotations

import dataclasses
import mmap
import shutil
from pathlib import Path

import numpy as np

SPILL = "spill"
MIN_BYTES = 1 << 16  # smaller arrays stay in memory: a file each would cost more than they hold


def spill_dir(run_dir: Path, scene: str) -> Path:
    from harness.results import _safe

    return run_dir / SPILL / _safe(scene)


def spilled(grid, folder: Path, min_bytes: int = MIN_BYTES):
    """The same grid, its arrays of `min_bytes` or more written under `folder` and mapped back."""
    folder.mkdir(parents=True, exist_ok=True)
    mapped = {}
    for f in dataclasses.fields(grid):
        value = getattr(grid, f.name)
        if f.init and isinstance(value, np.ndarray) and value.nbytes >= min_bytes:
            path = folder / f"{grid.layout}.{f.name}.npy"
            np.save(path, value)
            mapped[f.name] = np.load(path, mmap_mode="r")
    return dataclasses.replace(grid, **mapped)


def drop_scene(run_dir: Path, scene: str) -> None:
    """Remove a scene's spilled grids (mapped arrays still referenced stay readable until freed)."""
    shutil.rmtree(spill_dir(run_dir, scene), ignore_errors=True)
    root = run_dir / SPILL
    if root.is_dir() and not any(root.iterdir()):
        root.rmdir()


def _mapping(array) -> mmap.mmap | None:
    """The file mapping under an array (a memory map, or a view of one), or None."""
    while array is not None:
        mapping = getattr(array, "_mmap", None) if isinstance(array, np.memmap) else None
        if mapping is not None:
            return mapping
        array = getattr(array, "base", None)
    return None


def release_array(array) -> None:
    """Drop the resident pages of one memory-mapped array (nothing for an array in memory)."""
    advise = getattr(mmap, "MADV_DONTNEED", None)
    m = _mapping(array)
    if advise is not None and m is not None:
        m.madvise(advise)


def release_pages(obj) -> None:
    """Drop the resident pages of the memory-mapped arrays of a dataclass (a spilled grid, a mesh
    from the cache) once what reads them has copied them (a device upload): the maps are
    read-only, so a later read pages the same bytes back in from the file."""
    for f in dataclasses.fields(obj):
        release_array(getattr(obj, f.name))
