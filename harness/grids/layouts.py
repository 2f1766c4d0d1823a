"""The registry of grid layouts: every layout's `Layout` by name, in the order of
`harness.options.ALL_LAYOUTS` (the paper's `LAYOUTS`, then our `VARIANT_LAYOUTS`).

Each layout is one module: `compressed` (the paper's), `uniform` (the two baselines, uncompressed
and compact), `rank` and `two_level` (variants). `layout_of(name or grid)` gives the layout's
`Layout` (`harness.grids.layout`): its device build and numpy reference, its arrays for the
tracer, its memory by component, its list ranges and the arrays that define it (for the
determinism check), and its export. No other module dispatches on a layout's name or type.
`export_npz` writes the documented arrays for checking with numpy alone. Nothing here needs
OpenCL: the configs and the report read it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.errors import GridbenchError
from harness.grids import compressed, rank, two_level, uniform
from harness.grids.compressed import CompressedGrid
from harness.grids.layout import Layout
from harness.grids.rank import RankGrid
from harness.grids.two_level import TwoLevelGrid
from harness.grids.uniform import UniformGrid

Grid = CompressedGrid | UniformGrid | RankGrid | TwoLevelGrid

LAYOUT_TYPES: dict[str, Layout] = {
    lay.name: lay for lay in (compressed.LAYOUT, *uniform.LAYOUTS, rank.LAYOUT, two_level.LAYOUT)
}


def layout_of(layout) -> Layout:
    """The `Layout` of a layout name or of a grid; a clear error for anything else."""
    name = getattr(layout, "layout", layout)
    if not isinstance(name, str) or name not in LAYOUT_TYPES:
        what = repr(name) if isinstance(name, str) else f"a {type(layout).__name__}"
        raise GridbenchError(f"unknown layout {what}; choose one of {', '.join(LAYOUT_TYPES)}")
    return LAYOUT_TYPES[name]


def export_npz(grid, path: Path) -> None:
    """Write bbox, resolution and the layout's arrays with their dtypes (see README, "Grid files")."""
    g = grid.geometry
    arrays = {
        "lo": g.lo,
        "hi": g.hi,
        "res": np.asarray(g.res, np.int64),
        "layout": np.array(grid.layout),
        "overlap": np.array(grid.overlap),
        **layout_of(grid).export_arrays(grid),
    }
    from harness.outputs import atomic_write

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a file object: savez would append .npz to a name without it
            np.savez(fh, **arrays)

    atomic_write(path, write, "grid export")
