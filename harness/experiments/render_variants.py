"""The render experiment's variants: their names and trace options, one vocabulary for the render,
the scale sweep, the cost ladder, the warm-up and the benchmark.

A variant is a layout's grid traced one way: the layout's name alone is the paper's walk (the
device's packet); beyond the paper the compressed and rank grids (`SKIP_LAYOUTS`) are also traced
with empty-space skipping (`<layout>+skip<b>`) and by the slice walk
(`<layout>+slices<p>[+skip<b>][+boxes|+bins]`), each in every triangle form (`+indexed`) and, where it
reads them, every list form (`+runs`).
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

from harness import options as opts
from harness.options import TraceOptions

SKIP_LAYOUTS = ("compressed", "rank")  # the layouts also traced with empty-space skipping and slices


def skip_variant(layout: str, block: int) -> str:
    """The render variant of a layout's grid traced with empty-space skipping over block^3 cells."""
    return f"{layout}+skip{block}"


def slices_variant(layout: str, block: int, packet: int, cull: str = "bounds") -> str:
    """The render variant of a layout's grid traced by the slice walk in packets of `packet` rays
    (skipping block^3 cells if block > 0; culling by boxed or binned references if `cull` is "boxes"
    or "bins")."""
    return f"{layout}+slices{packet}" + (f"+skip{block}" if block else "") + ("" if cull == "bounds" else f"+{cull}")


def triangles_variant(variant: str, form: str) -> str:
    """The render variant of `variant` with its triangles in `form` (flat: the variant itself)."""
    return variant if form == "flat" else f"{variant}+{form}"


def lists_variant(variant: str, form: str) -> str:
    """The render variant of `variant` with its reference lists in `form` (plain: the variant itself)."""
    return variant if form == "plain" else f"{variant}+{form}"


def has_run_lists(layout: str, options: TraceOptions) -> bool:
    """Whether a variant can read run lists: a layout with them and a walk that reads them."""
    from harness.grids.layouts import layout_of

    return layout_of(layout).list_starts_arg is not None and options.cull != "boxes"


def variants(render) -> list[tuple[str, str, TraceOptions]]:
    """(variant name, layout, trace options) of every traced variant a [render] section asks for:
    each layout with the paper's walk (the device's packet), then, beyond the paper, the same
    grids of `SKIP_LAYOUTS` with empty-space skipping and by the slice walk, and the two-level grid
    by its slice walk in each packet size (which skips its empty top blocks itself and culls by
    bounds: kernels/slices_two_level.h) where the section asks for slice walks; each in every form
    of `render.triangles` (`triangles_variant`; the paper's walk in those of
    `render.paper_walk_triangles` where that is set) and, where it has them (`has_run_lists`), each
    of `render.lists` (`lists_variant`)."""
    out = [(layout, layout, TraceOptions()) for layout in render.layouts]
    for layout in (lay for lay in SKIP_LAYOUTS if lay in render.layouts):
        out += [(skip_variant(layout, b), layout, TraceOptions(skip=b)) for b in render.skip]
        out += [
            (slices_variant(layout, b, p, c), layout, TraceOptions(traversal="slices", packet=p, skip=b, cull=c))
            for c in render.slice_culls
            for p in render.slice_packets
            for b in render.slices
        ]
    if "two_level" in render.layouts and render.slices:
        out += [
            (slices_variant("two_level", 0, p), "two_level", TraceOptions(traversal="slices", packet=p))
            for p in render.slice_packets
        ]
    paper_walks = len(render.layouts)  # the first entries of `out`: each layout by the device's packet
    paper_forms = getattr(render, "paper_walk_triangles", ()) or render.triangles
    formed = [
        (triangles_variant(v, form), layout, dataclasses.replace(o, triangles=form))
        for form in dict.fromkeys((*paper_forms, *render.triangles))
        for i, (v, layout, o) in enumerate(out)
        if form in (paper_forms if i < paper_walks else render.triangles)
    ]
    return [
        (lists_variant(v, lists), layout, dataclasses.replace(o, lists=lists))
        for lists in render.lists
        for v, layout, o in formed
        if lists == "plain" or has_run_lists(layout, o)
    ]


def checked_variants(what: str, names) -> dict[str, tuple[str, TraceOptions]]:
    """`variant_table()`, after refusing any of `names` (the flag `what`'s) that is not in it."""
    from harness.errors import GridbenchError

    table = variant_table()
    for v in names:
        if v not in table:
            raise GridbenchError(f"{what}: {v!r} is not a render variant of a one-level grid")
    return table


def variant_table() -> dict[str, tuple[str, TraceOptions]]:
    """Every variant of the one-level layouts a config or command may name: name -> (layout,
    trace options), as `variants` names and traces them."""
    every = SimpleNamespace(  # a [render] section that asks for every variant
        layouts=tuple(lay for lay in opts.ALL_LAYOUTS if lay != "two_level"),
        skip=tuple(b for b in opts.SKIP_BLOCKS if b),
        slices=opts.SKIP_BLOCKS,
        slice_packets=opts.SLICE_PACKETS,
        slice_culls=opts.SLICE_CULLS,
        triangles=opts.TRIANGLE_FORMS,
        lists=opts.LIST_FORMS,
    )
    return {name: (layout, o) for name, layout, o in variants(every)}
