"""The Figure 5 sweep: a point that is also a configured scene takes the build experiment's
FILLOFFSETS timings of that grid instead of building and timing it again; any other point is
built and timed; both give the same grid counts."""

import dataclasses

from harness.config import load_config
from harness.experiments import builds, sweep
from harness.experiments.runner import RunContext
from harness.results import new_run
from harness.scenes import load_scene

CONFIG = """
[run]
name = "sweep"
repeats = 2
frames = 1

[[scenes]]
name = "fairy_forest"
scale = 0.01

[experiments]
table1 = false
table2 = false
figure1 = false
figure3 = false
figure4 = false
figure5 = true

[figure5]
scene = "fairy_forest"
scales = [0.01, 0.012]
repeats = 2
"""


def _context(tmp_path, device, text=CONFIG):
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    cfg = load_config(path)
    return RunContext(cfg, device, new_run(cfg.run.name, tmp_path / "results"))


def _by_metric(rows, variant):
    return {r["metric"]: r["value"] for r in rows if r["variant"] == variant}


def test_a_point_that_is_a_scene_reuses_its_build(tmp_path, device):
    ctx = _context(tmp_path, device)
    assert sweep.shared_build_scene(ctx.config, "fairy_forest", 0.01) == "fairy_forest"
    assert sweep.shared_build_scene(ctx.config, "fairy_forest", 0.012) is None
    scene = load_scene("fairy_forest", scale=0.01)
    build_rows = builds.measure(ctx, scene)
    ctx.run.write_part("build", "fairy_forest", build_rows)
    shared = sweep.measure_point(ctx, "fairy_forest@0.01")
    opencl = [r["value"] for r in shared if r["variant"] == "opencl"]
    build_fill = [
        r["value"] for r in build_rows if r["variant"] == "compressed" and r["metric"] == "stage_fill_offsets_s"
    ]
    assert opencl == build_fill and len(opencl) == 2  # the build's own runs, not new ones
    cpp = [r["value"] for r in shared if r["variant"] == "cpp"]
    assert cpp == [r["value"] for r in build_rows if r["variant"] == "cpp"] and len(cpp) == 2
    # The same point measured afresh (repeats differ, so nothing is shared): the same grid.
    other = dataclasses.replace(ctx.config, figure5=dataclasses.replace(ctx.config.figure5, repeats=1))
    assert sweep.shared_build_scene(other, "fairy_forest", 0.01) is None
    fresh = sweep.measure_point(dataclasses.replace(ctx, config=other), "fairy_forest@0.01")
    assert _by_metric(fresh, "grid") == _by_metric(shared, "grid")
    assert set(_by_metric(shared, "grid")) == {"triangles", "mx", "rows", "non_empty", "nh"}
    assert len([r for r in fresh if r["variant"] == "opencl"]) == 1


def test_no_reuse_without_the_cpp_reference(tmp_path, device):
    ctx = _context(tmp_path, device, CONFIG.replace("frames = 1", "frames = 1\ncpu_reference = false"))
    assert sweep.shared_build_scene(ctx.config, "fairy_forest", 0.01) is None
