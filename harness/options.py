"""The options' vocabulary: every allowed value of a grid or tracer option, defined once.

The configs (`harness.config.CHOICES`), the command lines (`choices=`), the build, the tracer and
the experiments all take their allowed values from here, so a new value is added in one place
(and in the kernels that implement it). Each set is a `Literal` for type checkers and the tuple of
its values (`typing.get_args`) for everything that checks at run time.

`TraceOptions` is one tracer configuration (intersection test, walk, rays per work-item, skipping
block, slice cull): constructing it checks every value and every combination the kernels lack,
and `defines` gives the program's -D defines for it, so no other module spells a define name.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, get_args

from harness.errors import GridbenchError

Layout = Literal["compressed", "uncompressed", "compact", "rank", "two_level"]
ALL_LAYOUTS: tuple[str, ...] = get_args(Layout)
LAYOUTS = ALL_LAYOUTS[:3]  # the paper's, which every table and figure shows
VARIANT_LAYOUTS = ALL_LAYOUTS[3:]  # ours (rank: no FILLOFFSETS; two_level), opted into where supported
# variants that the build experiment leaves out unless a run names them (the two-level grid is
# beyond the paper: no table of the paper's shows it by default)
OPT_IN_LAYOUTS: tuple[str, ...] = ("two_level",)
BUILT_LAYOUTS = tuple(name for name in ALL_LAYOUTS if name not in OPT_IN_LAYOUTS)

Overlap = Literal["bbox", "exact"]  # a triangle's cells: its grown bounding box, or the exact SAT test
OVERLAPS: tuple[str, ...] = get_args(Overlap)
RowOrder = Literal["increasing", "decreasing"]  # FILLOFFSETS's row order: the paper's, first-fit-decreasing
ROW_ORDERS: tuple[str, ...] = get_args(RowOrder)

Intersection = Literal["mt", "watertight", "mt64"]  # Moller-Trumbore f32 (the paper), Woop et al. 2013, MT f64
INTERSECTIONS: tuple[str, ...] = get_args(Intersection)
# incremental Amanatides-Woo (the paper), recomputed and monotonic, and the packet's slice walk
# (kernels/slices.h: 8 or 16 coherent rays through the grid slice by slice; beyond the paper)
Traversal = Literal["dda", "robust", "slices"]
TRAVERSALS: tuple[str, ...] = get_args(Traversal)
# the slice walk's cull of a cell's triangles: their bounds against the slice's box (loads each
# triangle), or boxed references (8 B per reference: the id and its bounds in the cell, a copy of L),
# or binned references (2 B per reference beside L, plain or run lists: coarser bins of those bounds)
SliceCull = Literal["bounds", "boxes", "bins"]
SLICE_CULLS: tuple[str, ...] = get_args(SliceCull)
BOXED_CULLS = ("boxes", "bins")  # the culls that read a reference's bins instead of its triangle

# how the tracer stores the triangles (kernels/trace_grid.h tr_corners): 3 float4 per triangle in id
# order (the default), or the mesh's own index and vertex arrays (TR_INDEXED, the paper's scene memory)
TriangleForm = Literal["flat", "indexed"]
TRIANGLE_FORMS: tuple[str, ...] = get_args(TriangleForm)

# how a grid's reference lists are stored (kernels/trace_grid.h tr_ref_next): triangle ids as built
# (the paper's), or runs of consecutive ids, one word each (TR_RUNS, harness.grids.runs)
ListForm = Literal["plain", "runs"]
LIST_FORMS: tuple[str, ...] = get_args(ListForm)

DDA_PACKETS = (1, 8)  # rays per work-item of the DDA walks: one ray, or 8 in float8 lanes
SLICE_PACKETS = (8, 16)  # rays per work-item of the slice walk (float8 or float16 lanes)
DEFAULT_PACKET = 8  # where no device tuning says otherwise
SKIP_BLOCKS = (0, 2, 4, 8, 16)  # empty-space skipping: block edge in cells (0: off, the paper's walk)

# The accuracy experiment's walks (config accuracy.traversals): name -> (traversal, packet, cull).
WALKS: dict[str, tuple[Traversal, int, SliceCull]] = {
    "dda": ("dda", 1, "bounds"),
    "robust": ("robust", 1, "bounds"),
    "packet": ("dda", 8, "bounds"),
    "slices": ("slices", 8, "bounds"),
    "slices+boxes": ("slices", 8, "boxes"),
    "slices16": ("slices", 16, "bounds"),
    "slices16+boxes": ("slices", 16, "boxes"),
    "slices+bins": ("slices", 8, "bins"),
    "slices16+bins": ("slices", 16, "bins"),
}


def check_choice(what: str, value, allowed) -> None:
    """Raise naming the option, the value and what is allowed, unless `value` is one of `allowed`."""
    if value not in allowed:
        raise GridbenchError(f"unknown {what} {value!r}; choose one of {', '.join(map(str, allowed))}")


@dataclass(frozen=True)
class TraceOptions:
    """How `harness.trace.tracer.GridTracer` traces: the program it compiles and the work it launches.

    `packet` is the rays per work-item: 1 or 8 on the DDA walks (8: float8 lanes, hits bit for bit
    the one-ray kernel's), 8 or 16 on the slice walk; None leaves it to the device (`on_device`).
    `skip` > 0 is empty-space skipping over blocks of skip^3 cells (dda or slices); `cull` "boxes"
    is the slice walk's cull by boxed references, "bins" by binned ones; `triangles` the triangles'
    form on the device (`TRIANGLE_FORMS`: every walk and test reads the same corner values from
    either); `lists` the reference lists' form (`LIST_FORMS`: runs on the compressed and rank
    grids, every walk and test but the boxes cull, whose entries replace plain L; the same ids, so
    the same hits and counters)."""

    intersect: Intersection = "mt"
    traversal: Traversal = "dda"
    packet: int | None = None
    skip: int = 0
    cull: SliceCull = "bounds"
    triangles: TriangleForm = "flat"
    lists: ListForm = "plain"

    def __post_init__(self):
        check_choice("intersection", self.intersect, INTERSECTIONS)
        check_choice("traversal", self.traversal, TRAVERSALS)
        check_choice("skip", self.skip, SKIP_BLOCKS)  # block edge in cells, 0: off
        check_choice("cull", self.cull, SLICE_CULLS)
        check_choice("triangle form", self.triangles, TRIANGLE_FORMS)
        check_choice("list form", self.lists, LIST_FORMS)
        if self.packet is not None:
            packets = SLICE_PACKETS if self.traversal == "slices" else DDA_PACKETS
            if self.packet not in packets:
                raise GridbenchError(
                    f"packet {self.packet!r}: traversal {self.traversal} takes "
                    f"{' or '.join(map(str, packets))} rays per work-item"
                )
        if self.cull != "bounds" and self.traversal != "slices":
            raise GridbenchError(
                f"cull {self.cull!r} is the slice walk's: use traversal slices, not {self.traversal!r}"
            )
        if self.lists == "runs" and self.cull == "boxes":
            raise GridbenchError(
                "lists 'runs': the boxes cull holds one boxed entry per id of plain lists; use cull bounds or bins"
            )
        if self.skip and self.traversal == "robust":
            raise GridbenchError(f"skip {self.skip}: empty-space skipping needs traversal dda or slices, not robust")

    @classmethod
    def walk(cls, name: str, intersect: Intersection = "mt") -> TraceOptions:
        """The options of one of the accuracy experiment's `WALKS`."""
        check_choice("walk", name, tuple(WALKS))
        traversal, packet, cull = WALKS[name]
        return cls(intersect, traversal, packet, cull=cull)

    def on_device(self, device) -> TraceOptions:
        """These options with the packet the device's tuning picks where none was given
        (`harness.cl.Tuning`: the DDA walks' 8 float8 lanes on PoCL, one ray per work-item where the
        runtime vectorises across work-items itself, and the slice walk's width)."""
        if self.packet is not None:
            return self
        tuning = getattr(device, "tuning", None)
        if tuning is None:
            return dataclasses.replace(self, packet=DEFAULT_PACKET)
        packet = tuning.slice_packet if self.traversal == "slices" else tuning.dda_packet
        return dataclasses.replace(self, packet=packet)

    def defines(self, fp64: bool) -> dict[str, object]:
        """The program's -D defines (kernels/trace.cl); `fp64` (the device has cl_khr_fp64) is required
        by mt64 and gives the watertight test its float64 fallback for edge functions that round to 0."""
        if self.intersect == "mt64" and not fp64:
            raise GridbenchError("intersection mt64 needs a device with cl_khr_fp64")
        if self.packet is None:
            raise GridbenchError("trace options without a packet have no program: resolve them with on_device")
        d: dict[str, object] = {
            f"INTERSECT_{self.intersect.upper()}": True,
            f"TRAVERSAL_{self.traversal.upper()}": True,
        }
        if fp64 and self.intersect == "watertight":
            d["TR_FP64"] = True
        if self.packet > 1:
            d["TR_PACKET"] = self.packet
        if self.skip:
            d["TR_SKIP"] = self.skip.bit_length() - 1
        if self.cull == "boxes":
            d["TR_REFBOX"] = True
        if self.cull == "bins":
            d["TR_REFBINS"] = True
        if self.triangles == "indexed":
            d["TR_INDEXED"] = True
        if self.lists == "runs":
            d["TR_RUNS"] = True  # the tracer adds TR_ID_BITS, which follows from the mesh
        return d
