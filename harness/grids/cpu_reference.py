"""The single-threaded C++ FILLOFFSETS reference (`reference_cpu/`, module `gridbench_ref`).

This is the CPU baseline of the paper's GPU-vs-CPU FILLOFFSETS comparison: deterministic first-fit
with exactly the semantics of `harness.grids.compressed.fill_offsets` (the numpy oracle) and of the
OpenCL kernel (docs/ARCHITECTURE.md, section 2): rows in the given order (default
increasing r = y + My*z), each non-empty row gets the smallest offset o >= 0 such that no non-empty
cell x of the row lands on an occupied slot o + x; empty rows get O = 0; NH = 1 + max(o + x), 0 for
an empty grid. The slot capacity starts at `capacity` (default 2 * popcount(D), the paper's NbH)
and becomes max(2 * capacity, needed) whenever a placement needs a slot beyond it.

`seconds` is the C++ steady_clock time of the fill step itself (occupancy allocation and the row
loop), not of argument checking or conversion. Build the extension with `make bootstrap`.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import numpy as np

from harness.errors import GridbenchError

STRATEGIES = ("auto", "wordskip", "window")


@dataclass(frozen=True)
class FillOffsetsResult:
    O: np.ndarray  # uint32 (rows,)
    nh: int
    capacity: int  # final slot capacity
    seconds: float  # C++ steady_clock time of the step itself


def _extension():
    try:
        import gridbench_ref
    except ImportError as e:
        raise GridbenchError(
            "the C++ FILLOFFSETS reference (module gridbench_ref, sources in reference_cpu/) is not "
            f"built or does not load ({e}); run make bootstrap"
        ) from e
    return gridbench_ref


def _resolution(res) -> tuple[int, int, int]:
    try:
        mx, my, mz = (operator.index(v) for v in res)
    except (TypeError, ValueError):
        raise GridbenchError(f"grid resolution must be three integers (Mx, My, Mz), got {res!r}") from None
    if min(mx, my, mz) < 1:
        raise GridbenchError(f"grid resolution must be >= 1 on every axis, got {(mx, my, mz)}")
    return mx, my, mz


def popcount_cells(D: np.ndarray, cells: int) -> int:
    """Number of set bits among the first `cells` bits of D (padding bits are ignored)."""
    full, rem = divmod(cells, 32)
    n = int(np.bitwise_count(D[:full]).sum(dtype=np.int64)) if full else 0
    if rem:
        n += int(D[full] & np.uint32((1 << rem) - 1)).bit_count()
    return n


def cpu_fill_offsets(
    D: np.ndarray,
    res: tuple[int, int, int],
    order: np.ndarray | None = None,
    capacity: int | None = None,
    *,
    strategy: str = "auto",
) -> FillOffsetsResult:
    """First-fit row offsets of the domain bits D with the C++ reference.

    D: uint32 array of ceil(Mx*My*Mz/32) words; order: a permutation of range(My*Mz) (None =
    increasing r); capacity: initial slot capacity (None = max(1, 2 * popcount(D))); strategy:
    the search used inside ("auto", "wordskip", "window"; all give the same answer).
    """
    mx, my, mz = _resolution(res)
    rows, cells = my * mz, mx * my * mz
    if not isinstance(D, np.ndarray):
        raise GridbenchError(f"domain bits D must be a numpy uint32 array, got {type(D).__name__}")
    if D.dtype != np.uint32:
        raise GridbenchError(f"domain bits D must have dtype uint32, got {D.dtype}")
    if D.ndim != 1:
        raise GridbenchError(f"domain bits D must be one-dimensional, got shape {D.shape}")
    words = (cells + 31) // 32
    if len(D) != words:
        raise GridbenchError(
            f"domain bits D has {len(D)} words, expected ceil(Mx*My*Mz/32) = {words} for resolution {(mx, my, mz)}"
        )
    D = np.ascontiguousarray(D)

    if order is not None:
        order = np.asarray(order)
        if order.ndim != 1 or len(order) != rows:
            raise GridbenchError(
                f"row order must be a 1-D permutation of the {rows} rows (My*Mz), got shape {order.shape}"
            )
        if order.dtype == np.bool_ or not np.issubdtype(order.dtype, np.integer):
            raise GridbenchError(f"row order must hold integers, got dtype {order.dtype}")
        if rows and (
            int(order.min()) < 0
            or int(order.max()) >= rows
            or not np.all(np.bincount(order.astype(np.int64), minlength=rows) == 1)
        ):
            raise GridbenchError(
                f"row order is not a permutation of range({rows}) (values must be distinct row indices 0..{rows - 1})"
            )
        order = np.ascontiguousarray(order, dtype=np.uint32)

    if capacity is None:
        capacity = max(1, 2 * popcount_cells(D, cells))
    else:
        if isinstance(capacity, bool):
            raise GridbenchError(f"slot capacity must be a positive integer, got {capacity!r}")
        try:
            capacity = operator.index(capacity)
        except TypeError:
            raise GridbenchError(f"slot capacity must be a positive integer, got {capacity!r}") from None
        if capacity < 1:
            raise GridbenchError(f"slot capacity must be >= 1, got {capacity}")
    if strategy not in STRATEGIES:
        raise GridbenchError(f"unknown FILLOFFSETS strategy {strategy!r}, expected one of {STRATEGIES}")

    ext = _extension()
    O = np.zeros(rows, np.uint32)
    try:
        nh, cap, seconds = ext.fill_offsets(D, mx, my, mz, order, O, capacity, strategy)
    except (ValueError, OverflowError, TypeError, MemoryError, RuntimeError) as e:
        raise GridbenchError(f"C++ FILLOFFSETS failed for resolution {(mx, my, mz)}: {e}") from e
    return FillOffsetsResult(O=O, nh=int(nh), capacity=int(cap), seconds=float(seconds))
