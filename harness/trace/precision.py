"""Where float32 ray tracing stops being right, measured, and the check that keeps scenes inside it.

Möller–Trumbore and the watertight test in float32 multiply coordinates together: t = e2 · (T × e1)
grows as (distance) x (edge)^2, so a scene whose coordinates reach about 1e15 overflows float32
(3.4e38) and its hits vanish without an error, and one whose triangles are tiny (extent about
1e-18) underflows it. A model far from the origin loses its shape already in its vertices: float32
keeps 24 bits, so where offset / extent nears 1e7 neighbouring vertices merge and triangles become
degenerate for every test (mt64 reads the same float32 vertices).

`python -m harness precision` (harness.trace.precision_study) measures this on a device with 64
rays aimed at a closed sphere, scaled and offset; its table is in docs/RESULTS.md ("float32
limits"): every ray hits up to coordinates of 3e14, an extent of 2e-18 and an offset of 5e6
extents, and the float32 tests lose hits beyond.

The limits below keep a margin of 3-6 below the first loss. `check_scene(mesh, intersect)` is
the gate the tracer applies: beyond them a float32 test is refused with the limit in the message,
naming mt64 where that is right; the render and trace commands switch to mt64 themselves (and
say so) when the user did not choose the test. A model that float32 shrinks to a point, or whose
triangles lose corners to float32, is caught when it is loaded (harness.scenes.mesh).
"""

from __future__ import annotations

import numpy as np

from harness.errors import GridbenchError

# From `python -m harness precision` (the decades of MEASURED at which 64 of 64 rays hit).
FLOAT32_MAX_COORD = 1e14  # largest |coordinate| (vertices and ray origins) for mt and watertight
FLOAT32_MIN_EXTENT = 1e-17  # smallest scene extent for mt and watertight (tiny triangles underflow)
MAX_OFFSET_RATIO = 1e6  # largest (largest |vertex coordinate|) / extent for every test (float32 vertices)
FLOAT32_TESTS = ("mt", "watertight")


def reach(mesh, origins: np.ndarray | None = None) -> tuple[float, float, float]:
    """(largest |vertex coordinate|, largest finite |coordinate| of vertices and ray origins, extent)."""
    lo, hi = (np.asarray(b, np.float64) for b in mesh.bounds)
    vert = float(max(np.abs(lo).max(), np.abs(hi).max()))
    coord = vert
    if origins is not None and len(origins):
        o = np.abs(np.asarray(origins, np.float32))
        o = o[np.isfinite(o)]
        if o.size:
            coord = max(coord, float(o.max()))
    return vert, coord, float((hi - lo).max())


def problem(mesh, intersect: str, origins: np.ndarray | None = None) -> str:
    """Why `intersect` cannot trace this scene correctly ("" when it can)."""
    vert, coord, extent = reach(mesh, origins)
    name = mesh.source or mesh.name
    if extent > 0 and vert / extent > MAX_OFFSET_RATIO:
        return (
            f"{name}: vertices reach {vert:.3g} with an extent of only {extent:.3g} (ratio {vert / extent:.3g}): "
            f"beyond {MAX_OFFSET_RATIO:g} float32 vertices lose the shape and every test loses hits (measured); "
            "move the model nearer the origin"
        )
    if intersect in FLOAT32_TESTS:
        if coord > FLOAT32_MAX_COORD:
            return (
                f"{name}: coordinates reach {coord:.3g}: beyond {FLOAT32_MAX_COORD:g} the float32 {intersect} test "
                "overflows and loses hits (measured); use --intersect mt64 or scale the model down"
            )
        if 0 < extent < FLOAT32_MIN_EXTENT:
            return (
                f"{name}: extent {extent:.3g}: below {FLOAT32_MIN_EXTENT:g} the float32 {intersect} test "
                "underflows and loses hits (measured); use --intersect mt64 or scale the model up"
            )
    return ""


def check_scene(mesh, intersect: str, origins: np.ndarray | None = None) -> None:
    msg = problem(mesh, intersect, origins)
    if msg:
        raise GridbenchError(msg)


def choose_intersect(mesh, chosen: str | None, origins: np.ndarray | None = None) -> tuple[str, str]:
    """The test to trace with and a note for the user: the default (mt) unless the scene is beyond
    float32, then mt64 (never silently); a test the user chose is kept, and refused if wrong."""
    if chosen is not None:
        check_scene(mesh, chosen, origins)
        return chosen, ""
    msg = problem(mesh, "mt", origins)
    if not msg:
        return "mt", ""
    check_scene(mesh, "mt64", origins)  # an offset beyond float32 vertices: mt64 cannot help either
    return "mt64", f"{msg.split('; use')[0]}; tracing with mt64 instead"
