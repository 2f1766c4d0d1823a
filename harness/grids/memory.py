"""Memory accounting per array, from the sizes of the arrays the build allocated (docs/ARCHITECTURE.md, section 2).

Each layout's formula is its `Layout.memory` / `memory_from_counts` (in the layout's module):

compressed   = D (bits) + O (offsets) + H (cells) + L (references)
uncompressed = 8 bytes per cell (KS09 begin/end pair) + L
compact      = 4 (M + 1) (Lagae–Dutré offsets) + L
rank         = D (bits) + R (offsets: ceil(words / W) + 1 prefix counts) + C (cells: nonEmpty + 1) + L
scene        = 12 B per triangle + 12 B per vertex (+ 12 B per vertex normal)
"""

from __future__ import annotations

from harness.grids.layouts import Grid, layout_of
from harness.grids.resolution import GridGeometry


def grid_bytes(grid: Grid) -> dict[str, int]:
    """Bytes per component of one built grid."""
    return layout_of(grid).memory(grid)


def layout_bytes(
    layout: str,
    geom: GridGeometry,
    nl: int,
    nh: int | None = None,
    *,
    non_empty: int | None = None,
    block_words: int | None = None,
) -> dict[str, int]:
    """Bytes per component of a layout from its counts alone, without building it.

    The uncompressed and compact layouts are fully determined by M and NL, so their memory can
    be stated next to a compressed build without running their builds (tests check that this
    equals `grid_bytes` of the real builds); `block_words` is the rank layout's W (None: its default)."""
    return layout_of(layout).memory_from_counts(geom, nl, nh, non_empty, block_words)


def total(parts: dict[str, int]) -> int:
    return sum(parts.values())
