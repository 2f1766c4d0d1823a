"""The accuracy experiment: its config section, error measures, Pareto front, and a tiny run."""

import numpy as np
import pytest

from harness.config import load_config
from harness.errors import GridbenchError
from harness.experiments.accuracy import combinations, errors
from harness.report.accuracy import pareto
from harness.trace.rays import Hits


def test_config_section(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text(
        '[[scenes]]\nname = "single_triangle"\n[experiments]\naccuracy = true\n'
        '[accuracy]\nintersections = ["mt", "watertight"]\nsize = 16\n'
    )
    cfg = load_config(p)
    assert "accuracy" in cfg.experiments.enabled() and cfg.accuracy.size == 16
    assert len(combinations(cfg.accuracy)) == 2 * 2 * 2
    p.write_text('[[scenes]]\nname = "single_triangle"\n[accuracy]\ntraversals = ["fast"]\n')
    with pytest.raises(GridbenchError, match=r"accuracy.traversals"):
        load_config(p)
    assert "accuracy" in load_config("configs/smoke.toml").experiments.enabled()


def test_errors_and_pareto():
    ref = Hits(
        np.array([1, 2, np.inf, 4], np.float32),
        np.array([0, 1, -1, 3], np.int32),
        np.zeros(4, np.float32),
        np.zeros(4, np.float32),
    )
    ours = Hits(
        np.array([1.001, 2, 5, 4], np.float32),
        np.array([0, 2, 7, 3], np.int32),
        np.zeros(4, np.float32),
        np.zeros(4, np.float32),
    )
    e = errors(ours, ref)
    assert e["differ_share"] == 0.5 and e["hit_miss_differ"] == 1 and e["prim_differ"] == 1
    assert e["t_rel_max"] == pytest.approx(1e-3, rel=1e-3)
    assert pareto([(1, 0.1), (2, 0.0), (3, 0.0), (1.5, 0.2)]) == [True, True, False, False]


def test_measure_tiny_scene(device, monkeypatch):
    """Every test on the one-ray and packet DDA and the slice walk, timed in alternating rounds; the
    packet's hits are the one-ray walk's, so its errors are too; the crack test near and far. The
    scene's triangles are made and uploaded once for both overlaps' grids."""
    if not device.has_fp64:
        pytest.skip("the float64 reference needs cl_khr_fp64")
    import dataclasses
    from types import SimpleNamespace

    from harness.config import load_config
    from harness.experiments import accuracy
    from harness.scenes import load_scene
    from harness.trace import tracer as tracer_module

    made = []
    upload = tracer_module.triangle_buffer
    monkeypatch.setattr(
        tracer_module, "triangle_buffer", lambda dev, mesh, form: made.append(mesh.name) or upload(dev, mesh, form)
    )

    cfg = load_config("configs/smoke.toml")
    acc = dataclasses.replace(
        cfg.accuracy, size=24, frames=2, traversals=("dda", "packet", "slices16+boxes"), crack_directions=1
    )
    cfg = dataclasses.replace(cfg, accuracy=acc, scenes=cfg.scenes[:1])
    ctx = SimpleNamespace(config=cfg, device=device, grids={})
    rows = accuracy.measure(ctx, load_scene(cfg.scenes[0].name, scale=cfg.scenes[0].scale))
    assert made.count(cfg.scenes[0].name) == 1, made
    by = {(r["scene"], r["variant"], r["metric"], r.get("repeat")): r["value"] for r in rows}
    one = {(k[0], k[1], k[2]): v for k, v in by.items()}
    scene = cfg.scenes[0].name
    assert one[(scene, "mt-dda-exact", "t_rel_max")] >= 0
    assert (scene, "embree-fast", "frame_s") in one and (scene, "mt-dda-bbox", "references") in one
    for v in ("mt-packet-exact", "watertight-packet-bbox", "mt64-slices16+boxes-exact"):
        assert sum(1 for k in by if k[:3] == (scene, v, "frame_s")) == 2  # one per round
    for test in ("mt", "watertight", "mt64"):
        for m in ("differ_share", "t_rel_max", "t_rel_mean"):
            assert one[(scene, f"{test}-packet-exact", m)] == one[(scene, f"{test}-dda-exact", m)]
    for walk in ("dda", "packet", "slices16+boxes"):
        for test in ("watertight", "mt64"):
            v = f"{test}-{walk}-exact"
            assert one[("watertight_sphere", v, "crack_miss_all")] == 0
            assert one[("watertight_sphere", v, "crack_far_miss_all")] == 0


def test_report_section_on_every_walk(tmp_path):
    """The section from synthetic rows: the cost-per-walk table, the pick sentence, the plot."""
    import pandas as pd

    from harness.report.accuracy import accuracy, split_variant
    from harness.report.data import RunData
    from harness.report.sections import Ctx
    from harness.results import row

    assert split_variant("mt64-slices16+boxes-bbox") == ("mt64", "slices16+boxes", "bbox")
    assert split_variant("embree-fast") == ("embree", "fast(embree)", "")
    rows, k = [], 0
    for walk, base in (("dda", 4.0), ("packet", 2.0), ("slices+boxes", 1.0)):
        for test, cost in (("mt", 1.0), ("watertight", 1.25), ("mt64", 1.5)):
            for overlap in ("bbox", "exact"):
                v = f"{test}-{walk}-{overlap}"
                for i in range(3):
                    rows.append(row("accuracy", "bunny", v, "frame_s", base * cost * (1 + 0.01 * i), "s", i))
                err = 0.0 if test == "mt64" else 1e-7 * (1 + k % 3)
                rows += [
                    row("accuracy", "bunny", v, "differ_share", 0.0 if test == "mt64" else 1e-4, "share"),
                    row("accuracy", "bunny", v, "t_rel_max", err, "ratio"),
                    row("accuracy", "bunny", v, "t_rel_mean", err / 10, "ratio"),
                ]
                rows += [
                    row("accuracy", "watertight_sphere", v, "crack_rays", 100, "count"),
                    row("accuracy", "watertight_sphere", v, "crack_miss_all", 0.0 if test != "mt" else 0.01, "share"),
                    row(
                        "accuracy", "watertight_sphere", v, "crack_far_miss_all", 0.0 if test != "mt" else 0.02, "share"
                    ),
                ]
                k += 1
    ctx = Ctx(RunData(pd.DataFrame(rows)), {}, "synthetic", tmp_path)
    html = accuracy(ctx)
    assert (tmp_path / "accuracy.png").stat().st_size > 0
    assert "<code>slices+boxes</code>" in html and "1.25× (1.25–1.25)" in html and "1.50× (1.50–1.50)" in html
    assert "for speed: <code>mt-slices+boxes-bbox</code>" in html
    assert "no crack ray missed, near or far): <code>watertight-slices+boxes-" in html
    assert "float64 hits" in html and "<code>mt64-slices+boxes-" in html
    assert "missed from 1e4 sizes away" in html


def test_the_reference_variant_is_traced_once():
    """Where the config has the float64 reference among its variants, its warm-up hits are the
    reference (no second trace: nothing else is touched, so no context or device is needed)."""
    from harness.experiments import accuracy

    hits = object()
    warm = {accuracy.variant_name(*accuracy.REFERENCE): (None, hits)}
    assert accuracy.reference_hits(None, None, None, warm, {}, {}) is hits
