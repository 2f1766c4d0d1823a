"""The accuracy experiment: its config section, error measures, Pareto front, and a tiny run."""

import numpy as np
import pytest

from harness.config import load_config
from harness.errors import GridbenchError
from harness.experiments.accuracy import REFERENCE, combinations, errors
from harness.report.accuracy import pareto
from harness.trace.rays import Hits


def test_config_section(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('[[scenes]]\nname = "single_triangle"\n[experiments]\naccuracy = true\n'
                 '[accuracy]\nintersections = ["mt", "watertight"]\nsize = 16\n')
    cfg = load_config(p)
    assert "accuracy" in cfg.experiments.enabled() and cfg.accuracy.size == 16
    assert len(combinations(cfg.accuracy)) == 2 * 2 * 2
    p.write_text('[[scenes]]\nname = "single_triangle"\n[accuracy]\ntraversals = ["fast"]\n')
    with pytest.raises(GridbenchError, match="accuracy.traversals"):
        load_config(p)
    assert "accuracy" in load_config("configs/smoke.toml").experiments.enabled()


def test_errors_and_pareto():
    ref = Hits(np.array([1, 2, np.inf, 4], np.float32), np.array([0, 1, -1, 3], np.int32),
               np.zeros(4, np.float32), np.zeros(4, np.float32))
    ours = Hits(np.array([1.001, 2, 5, 4], np.float32), np.array([0, 2, 7, 3], np.int32),
                np.zeros(4, np.float32), np.zeros(4, np.float32))
    e = errors(ours, ref)
    assert e["differ_share"] == 0.5 and e["hit_miss_differ"] == 1 and e["prim_differ"] == 1
    assert e["t_rel_max"] == pytest.approx(1e-3, rel=1e-3)
    assert pareto([(1, 0.1), (2, 0.0), (3, 0.0), (1.5, 0.2)]) == [True, True, False, False]


def test_measure_tiny_scene(device):
    if not device.has_fp64:
        pytest.skip("the float64 reference needs cl_khr_fp64")
    from types import SimpleNamespace
    from harness.config import load_config
    from harness.experiments import accuracy
    from harness.scenes import load_scene
    import dataclasses
    cfg = load_config("configs/smoke.toml")
    cfg = dataclasses.replace(cfg, accuracy=dataclasses.replace(cfg.accuracy, size=24, frames=1),
                              scenes=cfg.scenes[:1])
    ctx = SimpleNamespace(config=cfg, device=device, grids={})
    rows = accuracy.measure(ctx, load_scene(cfg.scenes[0].name, scale=cfg.scenes[0].scale))
    by = {(r["scene"], r["variant"], r["metric"]): r["value"] for r in rows}
    ref = "-".join(REFERENCE)
    scene = cfg.scenes[0].name
    assert by[(scene, ref, "differ_share")] == 0 and by[(scene, ref, "t_rel_max")] == 0
    assert (scene, "embree-fast", "frame_s") in by and (scene, "mt-dda-bbox", "references") in by
    assert by[("watertight_sphere", "watertight-robust-exact", "crack_miss_all")] == 0
