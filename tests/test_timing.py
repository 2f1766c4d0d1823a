"""Timed builds warm up once per device and options (PoCL compiles at the first launch), not once
per scene, and a repeat that differs from the first build is an error, warm-up or not."""

import numpy as np
import pytest

from harness.cl import Device
from harness.grids import timing
from harness.grids.timing import time_fill_offsets
from tests.test_trace import random_soup


def _counting_builds(monkeypatch):
    calls = []
    real = timing.build_grid

    def counted(*args, **kw):
        calls.append(args[2])
        return real(*args, **kw)

    monkeypatch.setattr(timing, "build_grid", counted)
    return calls


def test_warm_up_once_per_device_and_options(monkeypatch):
    device = Device("pocl")
    calls = _counting_builds(monkeypatch)
    a = timing.timed_build(device, random_soup(0), "compressed", 2, overlap="exact")
    assert len(calls) == 3 and len(a.stage_runs) == 2  # warm-up + 2 timed
    b = timing.timed_build(device, random_soup(1), "compressed", 2, overlap="exact")
    assert len(calls) == 5 and len(b.stage_runs) == 2  # no second warm-up
    timing.timed_build(device, random_soup(1), "compressed", 2, overlap="bbox")
    assert len(calls) == 8  # other options: other kernels, warmed again
    timing.timed_build(Device("pocl"), random_soup(1), "compressed", 1, overlap="exact")
    assert len(calls) == 10  # another device (its own program cache) warms up too


def test_fill_offsets_timing_warms_up_once(device):
    from harness.grids.build import build_grid

    grid = build_grid(device, random_soup(2), "compressed").grid
    O, nh, first = time_fill_offsets(device, grid, 2)
    _O2, nh2, again = time_fill_offsets(device, grid, 2)
    assert len(first) == len(again) == 2 and nh == nh2 == grid.nh and np.array_equal(O, grid.O)


def test_a_repeat_that_differs_raises_even_without_warm_up(monkeypatch):
    device = Device("pocl")
    device.needs_warmup(("build", "compressed", (("overlap", "exact"),)))  # as if an earlier scene warmed
    real = timing.build_grid
    meshes = iter([random_soup(3), random_soup(4)])

    def drifting(dev, dmesh, layout, **kw):  # the second "repeat" builds another mesh
        return real(dev, next(meshes), layout, **kw)

    monkeypatch.setattr(timing, "build_grid", drifting)
    with pytest.raises(RuntimeError, match="repeated compressed builds differ"):
        timing.timed_build(device, random_soup(3), "compressed", 2, overlap="exact")


def test_repeats_stop_at_the_budget_after_one_run_at_least():
    more = timing.more_repeats
    assert more(0, 0.0, 3) and more(2, 1e9, 3) and not more(3, 0.0, 3)  # no budget: every repeat
    assert more(0, 0.0, 3, 60.0) and more(1, 43.0, 3, 60.0) and not more(2, 86.0, 3, 60.0)
    assert not more(1, 86.0, 3, 60.0)  # one long run is the measurement
    assert more(0, 0.0, 0, 60.0) and not more(1, 0.0, 0, 60.0)  # once, whatever the repeats


def test_a_budgeted_build_and_fill_offsets_time_fewer_runs(device, monkeypatch):
    from harness.grids import compressed
    from harness.grids.build import build_grid
    from harness.grids.summary import cpu_fill_offsets_runs

    mesh = random_soup(5)
    timing.timed_build(device, mesh, "compressed", 1)  # the warm-up out of the way
    calls = _counting_builds(monkeypatch)
    assert len(timing.timed_build(device, mesh, "compressed", 4, budget_s=1e-9).stage_runs) == 1
    assert len(calls) == 1
    assert len(timing.timed_build(device, mesh, "compressed", 4, budget_s=1e9).stage_runs) == 4
    grid = build_grid(device, mesh, "compressed").grid
    time_fill_offsets(device, grid, 1)  # its warm-up
    launches = []
    real = compressed.fill_offsets_on_device
    monkeypatch.setattr(compressed, "fill_offsets_on_device", lambda *a: launches.append(1) or real(*a))
    assert len(time_fill_offsets(device, grid, 3, budget_s=1e-9)[2]) == 1 and len(launches) == 1
    assert len(time_fill_offsets(device, grid, 3, "decreasing", budget_s=1e9)[2]) == 3
    assert len(cpu_fill_offsets_runs(grid, 3, 1e-9)) == 1 and len(cpu_fill_offsets_runs(grid, 3)) == 3


@pytest.mark.parametrize("layout", ["compressed", "uncompressed", "compact", "rank", "two_level"])
def test_the_repeat_digest_allows_any_order_inside_a_list_and_nothing_else(device, layout):
    import dataclasses

    from harness.grids.build import build_grid
    from harness.grids.layouts import layout_of

    grid = build_grid(device, random_soup(7), layout).grid
    begin, end = layout_of(grid).list_ranges(grid)
    full = np.flatnonzero(end - begin >= 2)
    a = full[0]
    b = next(j for j in full[1:] if grid.L[begin[j]] not in grid.L[begin[a] : end[a]])  # not in list a
    shuffled = grid.L.copy()
    shuffled[begin[a] : end[a]] = shuffled[begin[a] : end[a]][::-1]
    same = timing.grid_digest(grid).__eq__
    assert same(timing.grid_digest(dataclasses.replace(grid, L=shuffled)))
    moved = grid.L.copy()  # one triangle of list a swapped with one of list b: two lists changed
    moved[begin[a]], moved[begin[b]] = grid.L[begin[b]], grid.L[begin[a]]
    assert not same(timing.grid_digest(dataclasses.replace(grid, L=moved)))
    assert not same(timing.grid_digest(dataclasses.replace(grid, L=grid.L[::-1].copy())))
    defining = [
        f.name
        for f in dataclasses.fields(grid)
        if any(getattr(grid, f.name) is a for a in layout_of(grid).defining_arrays(grid))
    ]
    assert defining
    for field in defining:  # any word of a defining array
        array = getattr(grid, field)
        changed = np.array(array, copy=True)
        changed.reshape(-1)[changed.size // 2] ^= 1
        assert not same(timing.grid_digest(dataclasses.replace(grid, **{field: changed})))
