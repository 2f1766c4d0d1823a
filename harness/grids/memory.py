"""Memory accounting per array, from the sizes of the arrays the build allocated (docs/ARCHITECTURE.md, section 2).

compressed   = D (bits) + O (offsets) + H (cells) + L (references)
uncompressed = 8 bytes per cell (KS09 begin/end pair) + L
compact      = 4 (M + 1) (Lagae–Dutré offsets) + L
rank         = D (bits) + R (offsets: ceil(words / W) + 1 prefix counts) + C (cells: nonEmpty + 1) + L
scene        = 12 B per triangle + 12 B per vertex (+ 12 B per vertex normal)
"""

from __future__ import annotations

from harness.grids.layouts import RANK_BLOCK_WORDS, CompressedGrid, RankGrid, UniformGrid
from harness.grids.resolution import GridGeometry

U32 = 4


def grid_bytes(grid: CompressedGrid | UniformGrid | RankGrid) -> dict[str, int]:
    """Bytes per component of one built grid."""
    if isinstance(grid, CompressedGrid):
        return {"bits": grid.D.nbytes, "offsets": grid.O.nbytes, "cells": grid.H.nbytes,
                "references": grid.L.nbytes}
    if isinstance(grid, RankGrid):
        return {"bits": grid.D.nbytes, "offsets": grid.R.nbytes, "cells": grid.C.nbytes,
                "references": grid.L.nbytes}
    return {"cells": grid.cells.nbytes, "references": grid.L.nbytes}


def layout_bytes(layout: str, geom: GridGeometry, nl: int, nh: int | None = None, *,
                 non_empty: int | None = None, block_words: int = RANK_BLOCK_WORDS) -> dict[str, int]:
    """Bytes per component of a layout from its counts alone, without building it.

    The uncompressed and compact layouts are fully determined by M and NL, so their memory can
    be stated next to a compressed build without running their builds (tests check that this
    equals `grid_bytes` of the real builds)."""
    m = geom.cells
    if layout == "uncompressed":
        return {"cells": 2 * U32 * m, "references": U32 * nl}
    if layout == "compact":
        return {"cells": U32 * (m + 1), "references": U32 * nl}
    if layout == "compressed":
        if nh is None:
            raise ValueError("the compressed layout's memory needs NH")
        return {"bits": U32 * ((m + 31) // 32), "offsets": U32 * geom.rows, "cells": U32 * (nh + 1),
                "references": U32 * nl}
    if layout == "rank":
        if non_empty is None:
            raise ValueError("the rank layout's memory needs the non-empty cell count")
        words = (m + 31) // 32
        return {"bits": U32 * words, "offsets": U32 * (-(-words // block_words) + 1),
                "cells": U32 * (non_empty + 1), "references": U32 * nl}
    raise ValueError(f"unknown layout {layout!r}")


def total(parts: dict[str, int]) -> int:
    return sum(parts.values())
