"""Grid statistics of the stand-ins beside the paper's Table 2: `python -m harness.scenes.calibrate`.

For each stand-in this builds the paper's grid (rho = 5, `exact` triangle–cell overlap) in numpy
chunks, counts the non-empty cells and references, runs first-fit FILLOFFSETS for NH (the C++
reference when it is built, else the numpy one), and prints the memory of the uncompressed (KS09:
8 bytes per cell + L) and compressed (D + O + H + L) grids as docs/ARCHITECTURE.md (section 2) accounts them, and their
ratio beside the paper's. The ratios depend on the scale (smaller triangles per cell at full
scale), so the calibration that counts is `--scale 1`.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from harness.scenes.mesh import Mesh

# Table 2 of the paper: triangles, scene MB, uncompressed MB, compressed MB (GB for Lucy's 1.22).
PAPER_TABLE2 = {
    "fairy_forest": (173_980, 4.21, 11.22, 5.41),
    "conference": (282_760, 5.15, 15.44, 5.44),
    "buddha": (1_090_000, 18.67, 53.50, 13.84),
    "thai_statue": (10_000_000, 171.66, 455.90, 83.85),
    "lucy": (28_060_000, 481.60, 1220.0, 210.45),  # 1.22 GB read as 1220 MB: ratio 5.80 (5.94 if GiB)
}


def paper_ratio(name: str) -> float:
    _, _, unc, comp = PAPER_TABLE2[name]
    return unc / comp


@dataclass(frozen=True)
class GridStats:
    res: tuple[int, int, int]
    cells: int
    non_empty: int
    refs: int
    nh: int
    nh_source: str

    @property
    def uncompressed_bytes(self) -> int:
        return 8 * self.cells + 4 * self.refs

    @property
    def compressed_bytes(self) -> int:
        rows = self.res[1] * self.res[2]
        return 4 * ((self.cells + 31) // 32) + 4 * rows + 4 * (self.nh + 1) + 4 * self.refs

    @property
    def ratio(self) -> float:
        return self.uncompressed_bytes / self.compressed_bytes


def first_fit_nh(D: np.ndarray, res: tuple[int, int, int]) -> tuple[int, str]:
    try:
        from harness.grids.cpu_reference import cpu_fill_offsets  # the C++ FILLOFFSETS, when built
        return int(cpu_fill_offsets(D, res).nh), "c++ first fit"
    except Exception:  # not built yet, or a different signature: use the numpy loop
        from harness.grids.reference import fill_offsets
        return int(fill_offsets(D, res)[1]), "numpy first fit"


def grid_stats(mesh: Mesh, rho: float = 5.0, chunk: int = 1 << 19, nh: bool = True) -> GridStats:
    """Non-empty cells, references and NH of the rho grid with the exact overlap test."""
    from harness.grids.overlap import triangle_cell_pairs
    from harness.grids.resolution import grid_geometry

    geom = grid_geometry(mesh.vertices, mesh.n_triangles, rho)
    occupied = np.zeros(geom.cells, bool)
    refs = 0
    for s in range(0, mesh.n_triangles, chunk):
        tris = mesh.vertices[mesh.faces[s:s + chunk]]
        _, cell_ids = triangle_cell_pairs(geom, tris, "exact")
        refs += len(cell_ids)
        occupied[cell_ids] = True
    non_empty = int(occupied.sum())
    if nh:
        pad = np.zeros(((geom.cells + 31) // 32) * 32, np.uint8)
        pad[: geom.cells] = occupied
        D = np.packbits(pad, bitorder="little").view(np.uint32).copy()
        del pad
        n_h, src = first_fit_nh(D, geom.res)
    else:
        n_h, src = non_empty, "estimate (NH = non-empty)"
    return GridStats(geom.res, geom.cells, non_empty, refs, n_h, src)


def main(argv: list[str] | None = None) -> int:
    from harness.scenes import STANDINS, load_scene

    p = argparse.ArgumentParser(prog="python -m harness.scenes.calibrate", description=__doc__.splitlines()[0])
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-nh", action="store_true", help="estimate NH by the non-empty count (fast)")
    p.add_argument("names", nargs="*", default=list(STANDINS))
    args = p.parse_args(argv)
    print(f"scale {args.scale}, rho 5, exact overlap; memory in MB = 1e6 bytes")
    head = (f"{'scene':<13}{'triangles':>11}{'gen s':>7}{'scene MB':>9}{'grid':>16}{'non-empty':>10}"
            f"{'refs/tri':>9}{'NH/nonE':>8}{'unc MB':>9}{'comp MB':>9}{'ratio':>7}{'paper':>7}{'diff':>7}")
    print(head)
    for name in args.names:
        t0 = time.perf_counter()
        scene = load_scene(name, scale=args.scale, seed=args.seed, cache=True, progress=True)
        gen = scene.generation_seconds  # None when read from the cache: use the time recorded there
        if gen is None:
            gen = scene.extra.get("cached_generation_seconds") or float("nan")
        mesh = scene.mesh
        st = grid_stats(mesh, nh=not args.no_nh)
        scene_mb = sum(mesh.memory_bytes().values()) / 1e6
        pr = paper_ratio(name)
        res = "x".join(map(str, st.res))
        print(f"{name:<13}{mesh.n_triangles:>11}{gen:>7.1f}{scene_mb:>9.2f}{res:>16}"
              f"{st.non_empty / st.cells:>10.2%}{st.refs / mesh.n_triangles:>9.2f}{st.nh / max(1, st.non_empty):>8.2f}"
              f"{st.uncompressed_bytes / 1e6:>9.2f}{st.compressed_bytes / 1e6:>9.2f}{st.ratio:>7.2f}{pr:>7.2f}"
              f"{st.ratio / pr - 1:>+7.0%}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
