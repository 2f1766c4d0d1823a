"""The one interface (`Layout`) through which the build, the tracer, the memory table and the
export use a grid layout. It depends on no layout: each layout's module (`compressed`, `uniform`,
`rank`, `two_level`) implements it beside its grid's dataclass, its device stages and its numpy
reference, and `harness.grids.layouts` is the registry that names them.

A layout's grid is a frozen dataclass holding exactly what the kernels wrote (uint32; invariants
in docs/ARCHITECTURE.md, section 2) with `geometry`, `overlap`, `layout` (its name), `L`, `nl` and
`cell_lists()` (the canonical `harness.grids.cell_lists.CellLists`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from harness.grids.resolution import GridGeometry, grid_geometry

U32 = 4  # bytes per stored uint32
NO_ARRAY = np.zeros(1, np.uint32)  # a bound but unread grid argument of the tracer


class Layout(ABC):
    """One grid layout as the harness uses it; a subclass per layout, registered by name.

    The methods that take a grid read only the stored arrays (as the kernels do), so a wrong array
    shows in every check. `build` runs on the device (on a `harness.grids.stages.BuildState`) and
    `reference` in numpy; a layout's module imports pyopencl only inside its device stages, so
    that the registry, which the configs and the report read, needs no OpenCL."""

    name: str = ""
    paper: bool = True  # one of the paper's layouts (every table shows it), not a variant
    sized_by_cells: bool = False  # its memory follows from M and NL alone (no build needed)
    one_level: bool = True  # its geometry is the scene's grid at rho (not a grid of grids)
    # names of the tracer's grid arguments g0, g1, g2 (`device_arrays`) in its device footprint
    array_names: tuple[str, str, str] = ("g0", "g1", "g2")
    # which of `device_arrays` is the list starts over L (one per list head, then NL), which run
    # lists (harness.grids.runs) replace by word starts; None: the layout has no run lists
    list_starts_arg: int | None = None

    def geometry(self, vertices: np.ndarray, n_triangles: int, rho: float) -> GridGeometry:
        """The grid's geometry (a two-level grid's: its top grid's) for a mesh at density `rho`."""
        return grid_geometry(vertices, n_triangles, rho)

    def memory_counts(self, grid) -> dict[str, object]:
        """The counts of a built grid that `memory_from_counts` takes beside its geometry and NL."""
        return {"nh": getattr(grid, "nh", None), "non_empty": getattr(grid, "non_empty", None)}

    @abstractmethod
    def build(self, state, row_order: str):
        """The OpenCL build's stages on `state` (mesh on the device, geometry, stage timer)."""

    @abstractmethod
    def reference(self, geom: GridGeometry, tris: np.ndarray, overlap: str, row_order: str):
        """The independent numpy build of the same grid (tests compare the two)."""

    @abstractmethod
    def device_arrays(self, grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracer's grid arguments g0, g1, g2 (L is bound after them)."""

    def trace_defines(self, grid) -> dict[str, object]:
        """The tracer program's layout defines (kernels/trace_grid.h `tr_cell_range`)."""
        return {f"LAYOUT_{self.name.upper()}": True}

    def trace_options(self, options, defines: dict[str, object]):
        """The `harness.options.TraceOptions` this layout's tracer runs for `options` and the extra
        program `defines` (effects), or a GridbenchError for what its kernels lack."""
        return options

    def trace_block_bits(self, grid, options) -> np.ndarray | None:
        """Block bits the layout's walk for `options` reads as `mb` without the skip option (uint32
        words, made on the host), or None: the one-level layouts' come from the kernel block_bits."""
        return None

    @abstractmethod
    def memory(self, grid) -> dict[str, int]:
        """Bytes per component (bits, offsets, cells, references) of the arrays the build allocated."""

    @abstractmethod
    def memory_from_counts(
        self,
        geom: GridGeometry,
        nl: int,
        nh: int | None = None,
        non_empty: int | None = None,
        block_words: int | None = None,
    ) -> dict[str, int]:
        """`memory` from the counts alone, without a build (tests check it equals `memory`);
        `block_words` is the rank-stored layouts' W (None: their default)."""

    @abstractmethod
    def list_ranges(self, grid) -> tuple[np.ndarray, np.ndarray]:
        """(begin, end) in L of every stored list head, empty lists included."""

    @abstractmethod
    def defining_arrays(self, grid) -> tuple[np.ndarray, ...]:
        """The arrays a repeated build must reproduce exactly (L's order inside a list may differ)."""

    @abstractmethod
    def export_arrays(self, grid) -> dict[str, np.ndarray]:
        """The layout's arrays in a grid export (README, "Grid files")."""
