"""The paper's published numbers, read from `configs/paper_reference.toml`, the one place they are written.

Every reader goes through `reference()`: the stand-ins take their triangle counts from Table 2
(`paper_triangles`), the calibration its memory ratios (`paper_memory_ratio`), the report every
column it puts beside ours (harness.report.paper). Memory figures are the paper's MB as printed.
"""

from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path

from harness import ROOT
from harness.errors import GridbenchError

REFERENCE = ROOT / "configs" / "paper_reference.toml"


@lru_cache(maxsize=4)
def reference(path: Path | None = None) -> dict:
    """The whole file (REFERENCE unless another is named) as a dict; GridbenchError naming the file
    when it is missing or not TOML."""
    path = Path(path) if path is not None else REFERENCE
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise GridbenchError(f"{path}: the paper's reference numbers are missing") from None
    except tomllib.TOMLDecodeError as exc:
        raise GridbenchError(f"{path}: {exc}") from None


def _table2_number(scene: str, key: str) -> float:
    """One number of a Table 2 scene, or GridbenchError naming the file, table and key."""
    value = reference().get("table2", {}).get(scene, {}).get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise GridbenchError(f"{REFERENCE}: [table2.{scene}] {key} must be a positive number, got {value!r}")
    return value


def paper_triangles(scene: str) -> int:
    """The paper's triangle count of a stand-in (Table 2)."""
    return int(_table2_number(scene, "triangles"))


def paper_memory_ratio(scene: str) -> float:
    """Uncompressed over compressed grid memory in the paper (Table 2; Lucy's 1.22 GB as Figure 1's 1258.48 MB)."""
    return _table2_number(scene, "uncompressed_grid_memory_mb") / _table2_number(scene, "compressed_grid_memory_mb")
