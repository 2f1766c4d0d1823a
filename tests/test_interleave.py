"""`python -m harness interleave` (harness/trace/interleave.py): every named variant and Embree in one
process's rounds, each variant's figures against the process's fastest and against Embree, the
device bytes from the tracer's own buffers, and the medians and ranges over fresh processes."""

import numpy as np
import pytest

from harness.cl import default_device
from harness.cli import main
from harness.experiments.render_variants import variant_table
from harness.grids.build import build_grid
from harness.scenes import load_scene
from harness.trace.interleave import EMBREE, Measured, best_within, measure_scene, spread
from harness.trace.tracer import GridTracer

VARIANTS = ["compressed", "rank+slices8+skip4+boxes", "rank+slices16+skip4+bins+indexed+runs"]
ARGV = ["interleave", "--scenes", "buddha", "--scale", "0.005", "--size", "32", "--rounds", "2"]


def test_one_process_measures_every_variant_and_embree():
    rows = measure_scene(default_device(), "buddha", 0.005, 32, VARIANTS, rounds=2)
    assert [r.variant for r in rows] == [*VARIANTS, EMBREE]
    ours = rows[:-1]
    assert max(r.of_fastest for r in ours) == 1.0 and all(0 < r.of_fastest <= 1.0 for r in ours)
    fastest = min(ours, key=lambda r: r.seconds)
    assert all(r.of_fastest == pytest.approx(fastest.seconds / r.seconds) for r in ours)
    embree = rows[-1]
    assert embree.mode and embree.mode.endswith("c-fast-medium") and embree.of_fastest is None
    assert all(r.vs_embree == pytest.approx(embree.seconds / r.seconds) for r in rows)
    assert all(r.agreement is not None and 0.99 <= r.agreement <= 1.0 for r in ours)
    # the device bytes are the tracer's buffers', as a tracer of the same variant holds them
    scene = load_scene("buddha", scale=0.005)
    layout, options = variant_table()[VARIANTS[1]]
    tracer = GridTracer(default_device(), scene.mesh, build_grid(default_device(), scene.mesh, layout).grid, options)
    assert rows[1].bytes_per_triangle == sum(tracer.footprint().values()) / scene.mesh.n_triangles


def _row(variant, seconds, b, of=1.0):
    return Measured("s", variant, None, seconds, 1.0 / seconds, of, 1.0, b, 1.0)


def test_the_fastest_within_a_budget_and_the_spread():
    rows = [_row("big", 1.0, 60.0), _row("small", 2.0, 20.0, 0.5), _row("smaller", 3.0, 10.0, 0.33)]
    assert best_within(rows, 24).variant == "small"
    assert best_within(rows, 60).variant == "big"
    assert best_within(rows, 5) is None
    assert spread([0.7, 0.9, 0.8]) == (0.8, 0.7, 0.9)


def test_the_command_refuses_bad_flags_before_any_work(capsys):
    for extra, words in (
        (["--variants", "rank+slices5"], "is not a render variant"),
        (["--variants"], "at least one render variant"),
        (["--rounds", "0"], "--rounds must be at least 1"),
        (["--processes", "0"], "--processes must be at least 1"),
        (["--budget", "0"], "--budget must be positive"),
        (["--budget", "nan"], "--budget must be a finite number"),
        (["--scale", "-1"], "--scale must be positive"),
        (["--scenes", "buddha", "nosuch"], "'nosuch' is not a stand-in"),
    ):
        assert main([*ARGV, *extra]) == 2, extra
        assert words in capsys.readouterr().err, extra


def test_two_processes_print_the_median_and_range_of_each_figure(capsys):
    assert main([*ARGV, "--variants", *VARIANTS[:2], "--processes", "2", "--budget", "100000"]) == 0
    out = capsys.readouterr().out
    assert "2 processes: median [least, greatest] over them" in out
    lines = {v: next(line for line in out.splitlines() if f" {v} " in line) for v in [*VARIANTS[:2], EMBREE]}
    for v in VARIANTS[:2]:
        figures = lines[v].replace("[", " ").replace("]", " ").replace(",", " ").split()
        of, lo, hi = (float(x) for x in figures[4:7])
        assert lo <= of <= hi <= 1.0
    assert "c-fast-medium" in lines[EMBREE]
    within = next(line for line in out.splitlines() if "fastest within 100000 B per triangle: " in line)
    assert any(v in within for v in VARIANTS[:2])  # every variant fits: the faster one in each process
    assert np.isfinite(float(lines[VARIANTS[0]].split()[2]))


def test_a_scene_that_fails_is_named_and_the_others_measured(monkeypatch, capsys):
    import harness.trace.interleave as il

    def measure(device, name, *rest):
        if name == "conference":
            raise MemoryError("no room")
        return [Measured(name, "compressed", None, 1.0, 1.0, 1.0, 0.5, 60.0, 1.0)]

    monkeypatch.setattr(il, "measure_scene", measure)
    assert main([*ARGV[:2], "buddha", "conference", "fairy_forest", *ARGV[3:]]) == 0
    captured = capsys.readouterr()
    assert "[conference: failed: MemoryError: no room]" in captured.err
    rows = [line.split()[0] for line in captured.out.splitlines() if " compressed " in line]
    assert rows == ["buddha", "fairy_forest"]
