"""One OpenCL grid build of any layout: `build_grid(device, mesh, layout)` uploads the mesh (or takes
it uploaded, `DeviceMesh`), computes the layout's geometry, runs the layout's stages
(`Layout.build` on a `harness.grids.stages.BuildState`) and returns the grid (read back into the
layout's dataclass) and the device time of every stage, from that stage's own profiling events.

The stage names are the timing keys everywhere (results, reports, perf); each layout's module
lists its own (`compressed`, `uniform`, `rank`, `two_level`).
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.cl import Device
from harness.grids.layouts import Grid, layout_of
from harness.grids.resolution import DEFAULT_RHO, GridGeometry
from harness.grids.stages import BuildState, DeviceMesh
from harness.limits import warn_candidate_cost
from harness.options import OVERLAPS, ROW_ORDERS, check_choice
from harness.scenes.mesh import Mesh


@dataclass(frozen=True, eq=False)
class BuildResult:
    grid: Grid
    stage_seconds: dict[str, float]
    launches: dict[str, int]

    @property
    def total_seconds(self) -> float:
        return sum(self.stage_seconds.values())


def build_grid(
    device: Device,
    mesh: Mesh | DeviceMesh,
    layout: str = "compressed",
    *,
    rho: float = DEFAULT_RHO,
    overlap: str = "exact",
    row_order: str = "increasing",
    geometry: GridGeometry | None = None,
) -> BuildResult:
    """Build one grid on the device; the stage times are device time from profiling events. The row
    order is the compressed build's; the other layouts ignore it."""
    kind = layout_of(layout)
    check_choice("overlap", overlap, OVERLAPS)
    check_choice("row order", row_order, ROW_ORDERS)
    dmesh = mesh if isinstance(mesh, DeviceMesh) else DeviceMesh(device, mesh)
    geom = geometry or kind.geometry(dmesh.mesh.vertices, dmesh.mesh.n_triangles, rho)
    if overlap == "bbox":  # the exact test walks only the cells near each triangle's plane
        warn_candidate_cost(dmesh.mesh, geom, id(dmesh))
    state = BuildState(dmesh, geom, overlap)
    grid = kind.build(state, row_order)
    return BuildResult(grid, state.times.seconds(), state.times.launches())
