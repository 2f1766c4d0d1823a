"""The two-level grid's densities chosen by measurement: per stand-in, the one-level grid at the
paper's rho against two-level grids at several (rho_top, rho_leaf), by memory and by the counters
of the reference walk (`harness.trace.reference_walk`) on a frame's primary rays, and the hits
against Embree. numpy and Python only, small scales (about 50 K triangles a scene):

    python -m harness walk-study [--scenes lucy,conference] [--size 32] [--pairs 0.5:4,0.125:2]
"""

from __future__ import annotations

import time

from harness.errors import GridbenchError
from harness.grids.bits import domain_bits
from harness.grids.cell_lists import CellLists
from harness.grids.cpu_reference import cpu_fill_offsets
from harness.grids.layouts import layout_of
from harness.grids.overlap import triangle_cell_pairs
from harness.grids.resolution import DEFAULT_RHO, grid_geometry
from harness.grids.two_level import build_two_level, two_level_memory
from harness.trace.reference_walk import walk_one_level, walk_two_level

# scales giving every stand-in about 50 K triangles
SCALES = {"lucy": 0.002, "thai_statue": 0.005, "buddha": 0.05, "conference": 0.2, "fairy_forest": 0.3}
PAIRS = ((0.125, 1.0), (0.125, 2.0), (0.5, 1.0), (0.5, 2.0), (0.5, 4.0), (2.0, 1.0), (2.0, 2.0))


def _row(name: str, bytes_: int, n: int, built_s: float, walk, embree) -> str:
    m = walk.means()
    agree = float((walk.prim == embree.prim).mean())
    return (
        f"{name:<18} {bytes_ / n:7.1f} {built_s:6.1f} {m['top_cells']:7.1f} {m['leaf_cells']:7.1f} "
        f"{m['entries']:8.1f} {m['distinct']:8.1f} {agree:7.4f}"
    )


def study(scene: str, scale: float, size: int, pairs):
    """The table's lines, one at a time (a two-level build and walk take seconds each)."""
    from harness.scenes import load_scene
    from harness.trace.oracle import EmbreeOracle
    from harness.trace.rays import camera_rays

    sc = load_scene(scene, scale=scale)
    mesh, tris = sc.mesh, sc.mesh.triangle_vertices()
    rays, _ = camera_rays(sc.camera, size, size)
    embree = EmbreeOracle(mesh).trace(rays)
    yield f"{scene} x{scale}: {mesh.n_triangles} triangles, {rays.n} primary rays"
    yield f"{'grid':<18} {'B/tri':>7} {'build':>6} {'top':>7} {'leaf':>7} {'entries':>8} {'distinct':>8} {'embree':>7}"
    t0 = time.perf_counter()
    geom = grid_geometry(mesh.vertices, mesh.n_triangles)
    tri_ids, cell_ids = triangle_cell_pairs(geom, tris, "exact")
    # the paper's compressed grid: its NH from the C++ FILLOFFSETS (numpy's first fit is too slow here)
    nh = cpu_fill_offsets(domain_bits(geom.cells, cell_ids), geom.res).nh
    built = time.perf_counter() - t0
    walk = walk_one_level(rays, tris, geom, CellLists.from_pairs(tri_ids, cell_ids))
    bytes_ = sum(layout_of("compressed").memory_from_counts(geom, len(tri_ids), nh=nh).values())
    yield _row(f"one {DEFAULT_RHO:g}", bytes_, mesh.n_triangles, built, walk, embree)
    for rho_top, rho_leaf in pairs:
        t0 = time.perf_counter()
        g = build_two_level(mesh.vertices, tris, "exact", rho_top, rho_leaf)
        built = time.perf_counter() - t0
        walk = walk_two_level(rays, tris, g)
        bytes_ = sum(two_level_memory(g).values())
        yield _row(f"two {rho_top:g}/{rho_leaf:g}", bytes_, mesh.n_triangles, built, walk, embree)


def register(sub) -> None:
    ap = sub.add_parser("walk-study", help="the two-level grid's densities against the paper's grid (numpy walks)")
    ap.add_argument("--scenes", default=",".join(SCALES), help="comma-separated stand-ins (default: all five)")
    ap.add_argument("--size", type=int, default=32, help="frame edge in pixels (default 32: 1024 rays)")
    ap.add_argument(
        "--pairs", default=",".join(f"{a:g}:{b:g}" for a, b in PAIRS), help="rho_top:rho_leaf pairs, comma-separated"
    )
    ap.set_defaults(func=_cli)


def density_pairs(text: str) -> list[tuple[float, float]]:
    """`--pairs` as (rho_top, rho_leaf) tuples: "0.5:4,0.125:2"."""
    pairs = []
    for item in text.split(","):
        top, colon, leaf = item.partition(":")
        try:
            pair = (float(top), float(leaf))
        except ValueError:
            pair = None
        if not colon or pair is None or not all(x > 0 for x in pair):
            raise GridbenchError(f"--pairs: {item!r} is not rho_top:rho_leaf with two positive numbers")
        pairs.append(pair)
    return pairs


def _cli(args) -> int:
    pairs = density_pairs(args.pairs)
    for scene in args.scenes.split(","):
        if scene not in SCALES:
            raise GridbenchError(f"--scenes: unknown stand-in {scene!r}; choose from {', '.join(SCALES)}")
        for line in study(scene, SCALES[scene], args.size, pairs):
            print(line, flush=True)
        print(flush=True)
    return 0
