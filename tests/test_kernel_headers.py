"""Every kernel header compiles on its own: it includes what it uses, so a program (or a new
kernel) can include any one of them without knowing the others' order. Each header is compiled
as the only line of a program, with the defines the host would pass for the programs that use it."""

import warnings

import pyopencl as cl
import pytest

from harness import KERNELS
from harness.cl import BASE_OPTIONS

TRACE = {
    "LAYOUT_COMPRESSED": True,
    "INTERSECT_WATERTIGHT": True,
    "TR_FP64": True,
    "EFFECT_SHADOWS": True,
    "EFFECT_AO": True,
    "AO_SAMPLES": 2,
    "TR_SKIP": 2,
}
DDA_PACKET = {**TRACE, "TRAVERSAL_DDA": True, "TR_PACKET": 8}
SLICES = {**TRACE, "TRAVERSAL_SLICES": True, "TR_PACKET": 16, "TR_REFBOX": True}
TWO_LEVEL_SLICES = {
    **{k: v for k, v in TRACE.items() if k not in ("LAYOUT_COMPRESSED", "TR_SKIP")},
    "LAYOUT_TWO_LEVEL": True,
    "TL_TOP_SKIP": 1,
    "TRAVERSAL_SLICES": True,
    "TR_PACKET": 8,
}
TWO_LEVEL_PACKET = {
    **{k: v for k, v in TRACE.items() if k not in ("LAYOUT_COMPRESSED", "TR_SKIP")},
    "LAYOUT_TWO_LEVEL": True,
    "TRAVERSAL_ROBUST": True,
    "TR_PACKET": 8,
}
BUILD = {"OVERLAP_EXACT": True}
# header: (defines, text the including file puts before it); a header not listed gets DEFAULT
DEFAULT = ({**TRACE, **BUILD, "TRAVERSAL_DDA": True}, "")
HEADERS = {
    "grid_params.h": ({}, ""),
    "rank.h": ({}, ""),
    "scan.h": ({}, ""),
    "common.h": (BUILD, ""),
    "build_stages.h": (BUILD, "#define SLOT_OF(cid, cell) (cid)\n"),
    "trace_math.h": ({}, ""),
    "trace_grid.h": (TRACE, ""),
    "intersect.h": (TRACE, ""),
    "dda.h": ({**TRACE, "TRAVERSAL_DDA": True}, ""),
    "skip.h": ({**TRACE, "TRAVERSAL_DDA": True}, ""),
    "walk.h": ({**TRACE, "TRAVERSAL_ROBUST": True, "TR_SKIP": None}, ""),
    "shading.h": ({**TRACE, "TRAVERSAL_DDA": True}, ""),
    "ref_boxes.h": (SLICES, ""),
    "lanes.h": (SLICES, ""),
    "intersect_lanes.h": (SLICES, ""),
    "dda_lanes.h": (DDA_PACKET, ""),
    "packet_dda.h": (DDA_PACKET, ""),
    "packet_two_level.h": (TWO_LEVEL_PACKET, ""),
    "slices.h": (SLICES, ""),
    "slice_packet.h": (SLICES, ""),
    "slices_two_level.h": (TWO_LEVEL_SLICES, ""),
}


@pytest.mark.parametrize("header", sorted(p.name for p in KERNELS.glob("*.h")))
def test_header_compiles_alone(device, header):
    defines, before = HEADERS.get(header, DEFAULT)
    if not device.has_fp64:
        defines = {**defines, "TR_FP64": None}
    opts = [*BASE_OPTIONS, f"-I{KERNELS}"]
    opts += [f"-D{k}" if v is True else f"-D{k}={v}" for k, v in sorted(defines.items()) if v is not None]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cl.CompilerWarning)
        cl.Program(device.context, f'{before}#include "{header}"\n').build(options=opts)
