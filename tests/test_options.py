"""harness.options: one vocabulary for configs, command lines, the build and the tracer, and
`TraceOptions`, whose construction checks every value and combination and which makes the defines."""

import dataclasses

import pytest

from harness import options
from harness.cli import parser
from harness.config import CHOICES
from harness.errors import GridbenchError
from harness.grids.layouts import LAYOUT_TYPES, layout_of
from harness.options import TraceOptions


def _choices(command: str) -> dict[str, tuple]:
    sub = next(a for a in parser()._actions if a.dest == "command").choices[command]
    return {a.dest: tuple(a.choices) for a in sub._actions if a.choices is not None}


def test_every_layout_is_registered_under_its_name():
    assert tuple(LAYOUT_TYPES) == options.ALL_LAYOUTS == options.LAYOUTS + options.VARIANT_LAYOUTS
    assert all(layout_of(name).name == name for name in options.ALL_LAYOUTS)
    assert [name for name in options.ALL_LAYOUTS if layout_of(name).paper] == list(options.LAYOUTS)
    with pytest.raises(GridbenchError, match="unknown layout 'hashed'; choose one of compressed, uncompressed"):
        layout_of("hashed")
    with pytest.raises(GridbenchError, match="unknown layout a NoneType"):
        layout_of(None)


def test_configs_and_command_lines_take_the_vocabulary():
    assert CHOICES["render.layouts"] == options.ALL_LAYOUTS and CHOICES["accuracy.layout"] == options.LAYOUTS
    assert CHOICES["accuracy.traversals"] == tuple(options.WALKS)
    assert CHOICES["render.slices"] == options.SKIP_BLOCKS and 0 not in CHOICES["render.skip"]
    trace = _choices("trace")
    assert trace["layout"] == options.ALL_LAYOUTS and trace["traversal"] == options.TRAVERSALS
    assert trace["intersect"] == options.INTERSECTIONS and trace["skip"] == options.SKIP_BLOCKS
    assert trace["packet"] == options.SLICE_PACKETS and trace["cull"] == options.SLICE_CULLS
    build = _choices("build")
    assert build["overlap"] == options.OVERLAPS and build["row_order"] == options.ROW_ORDERS
    bench = _choices("benchmark")
    assert bench["layouts"] == options.ALL_LAYOUTS and bench["slice_culls"] == options.SLICE_CULLS


def test_trace_options_are_frozen_and_checked():
    o = TraceOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.skip = 4
    with pytest.raises(GridbenchError, match="unknown traversal 'bfs'; choose one of dda, robust, slices"):
        TraceOptions(traversal="bfs")
    with pytest.raises(GridbenchError, match="unknown intersection 'pluecker'"):
        TraceOptions("pluecker")
    with pytest.raises(GridbenchError, match="mt64 needs a device with cl_khr_fp64"):
        TraceOptions("mt64", packet=8).defines(fp64=False)
    with pytest.raises(GridbenchError, match="resolve them with on_device"):
        TraceOptions().defines(fp64=True)
    assert TraceOptions().on_device(None).packet == options.DEFAULT_PACKET  # no tuning: 8 float8 lanes
    assert TraceOptions("watertight", packet=1).defines(True) == {
        "INTERSECT_WATERTIGHT": True,
        "TRAVERSAL_DDA": True,
        "TR_FP64": True,
    }


def test_each_walk_of_the_accuracy_experiment_is_a_valid_configuration():
    for name, (traversal, packet, cull) in options.WALKS.items():
        o = TraceOptions.walk(name, "mt")
        assert (o.traversal, o.packet, o.cull) == (traversal, packet, cull)
    with pytest.raises(GridbenchError, match="unknown walk 'zigzag'"):
        TraceOptions.walk("zigzag")
