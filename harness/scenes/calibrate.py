"""Grid statistics of the stand-ins beside the paper's Table 2 (`python -m harness calibrate`).

For each stand-in this builds the paper's grid (rho = 5, `exact` triangle–cell overlap) in numpy
chunks, counts the non-empty cells and references, runs first-fit FILLOFFSETS for NH (the C++
reference when it is built, else the numpy one), and prints the memory of the uncompressed (KS09:
8 bytes per cell + L) and compressed (D + O + H + L) grids as harness.grids.memory accounts them,
and their ratio beside the paper's (configs/paper_reference.toml). The ratios depend on the scale
(smaller triangles per cell at full scale), so the calibration that counts is `--scale 1`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import GridbenchError
from harness.grids.memory import layout_bytes, total
from harness.grids.resolution import GridGeometry
from harness.scenes.mesh import Mesh

CALIBRATION_RHO = 5.0  # the paper's density: the one its Table 2 memory was measured at


@dataclass(frozen=True)
class GridStats:
    geometry: GridGeometry
    non_empty: int
    refs: int
    nh: int
    nh_source: str

    @property
    def uncompressed_bytes(self) -> int:
        return total(layout_bytes("uncompressed", self.geometry, self.refs))

    @property
    def compressed_bytes(self) -> int:
        return total(layout_bytes("compressed", self.geometry, self.refs, self.nh))

    @property
    def ratio(self) -> float:
        return self.uncompressed_bytes / self.compressed_bytes


def first_fit_nh(D: np.ndarray, res: tuple[int, int, int]) -> tuple[int, str]:
    """NH of first-fit FILLOFFSETS and which implementation gave it (the C++ one is far faster)."""
    from harness.grids.cpu_reference import cpu_fill_offsets

    try:
        return int(cpu_fill_offsets(D, res).nh), "c++ first fit"
    except GridbenchError:  # the extension is not built: the numpy loop gives the same NH
        from harness.grids.compressed import fill_offsets

        return int(fill_offsets(D, res)[1]), "numpy first fit"


def grid_stats(mesh: Mesh, rho: float = CALIBRATION_RHO, chunk: int = 1 << 19, nh: bool = True) -> GridStats:
    """Non-empty cells, references and NH of the rho grid with the exact overlap test."""
    from harness.grids.bits import domain_bits
    from harness.grids.overlap import triangle_cell_pairs
    from harness.grids.resolution import grid_geometry

    geom = grid_geometry(mesh.vertices, mesh.n_triangles, rho)
    occupied = np.zeros(geom.cells, bool)
    refs = 0
    for s in range(0, mesh.n_triangles, chunk):  # chunks bound the memory of the candidate pairs
        _, cell_ids = triangle_cell_pairs(geom, mesh.vertices[mesh.faces[s : s + chunk]], "exact")
        refs += len(cell_ids)
        occupied[cell_ids] = True
    non_empty = int(occupied.sum())
    if not nh:
        return GridStats(geom, non_empty, refs, non_empty, "estimate (NH = non-empty)")
    n_h, src = first_fit_nh(domain_bits(geom.cells, np.flatnonzero(occupied)), geom.res)
    return GridStats(geom, non_empty, refs, n_h, src)


HEADER = (
    f"{'scene':<13}{'triangles':>11}{'gen s':>7}{'scene MB':>9}{'grid':>16}{'non-empty':>10}"
    f"{'refs/tri':>9}{'NH/nonE':>8}{'unc MB':>9}{'comp MB':>9}{'ratio':>7}{'paper':>7}{'diff':>7}"
)


def calibration_line(scene, stats: GridStats, paper_ratio: float) -> str:
    """One row of the table under HEADER (memory in MB = 1e6 bytes)."""
    mesh = scene.mesh
    gen = scene.generation_seconds  # None when read from the cache: use the time recorded there
    if gen is None:
        gen = scene.extra.get("cached_generation_seconds") or float("nan")
    cells = stats.geometry.cells
    res = "x".join(map(str, stats.geometry.res))
    return (
        f"{scene.name:<13}{mesh.n_triangles:>11}{gen:>7.1f}{sum(mesh.memory_bytes().values()) / 1e6:>9.2f}"
        f"{res:>16}{stats.non_empty / cells:>10.2%}{stats.refs / mesh.n_triangles:>9.2f}"
        f"{stats.nh / max(1, stats.non_empty):>8.2f}{stats.uncompressed_bytes / 1e6:>9.2f}"
        f"{stats.compressed_bytes / 1e6:>9.2f}{stats.ratio:>7.2f}{paper_ratio:>7.2f}"
        f"{stats.ratio / paper_ratio - 1:>+7.0%}"
    )
