"""Effects declared per scene in a config: parsed and checked at load, compiled and run only when
declared (a scene that declares none gets no effect code and no secondary rays), timed per frame
beside Embree's occlusion queries, and reported in the Effects section."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from harness.config import load_config
from harness.errors import GridbenchError
from harness.experiments import frames
from harness.experiments.runner import entry_scene
from harness.grids.build import build_grid
from harness.options import TraceOptions
from harness.trace.oracle import EmbreeOracle
from harness.trace.rays import camera_rays
from harness.trace.shading import Renderer

CONFIG = """[run]
frames = 2
[render]
size = 24
[[scenes]]
name = "watertight_sphere"
effects = ["diffuse", "shadows", "ao:2"]
[[scenes]]
name = "single_triangle"
"""
EFFECT_KERNELS = {"trace_occlusion", "make_shadow_rays", "make_ao_rays"}


def test_config_declares_effects_per_scene(tmp_path):
    p = tmp_path / "e.toml"
    p.write_text(CONFIG)
    cfg = load_config(p)
    assert cfg.scenes[0].effects == ("diffuse", "shadows", "ao:2") and cfg.scenes[1].effects == ("diffuse",)
    assert entry_scene(cfg.scenes[0]).effects == ("diffuse", "shadows", "ao:2")
    assert {s.effects for s in load_config("configs/paper.toml").scenes} == {("diffuse",)}
    for bad, words in (
        ('["glow"]', "unknown effect 'glow'"),
        ('["ao:0"]', "ao takes a ray count"),
        ('"shadows"', "list"),
    ):
        p.write_text(CONFIG.replace('["diffuse", "shadows", "ao:2"]', bad))
        with pytest.raises(GridbenchError, match=f"e.toml.*scenes\\[0\\].effects.*{words}"):
            load_config(p)
    p.write_text(CONFIG.replace("size = 24", 'size = 24\nlayouts = ["compressed", "two_level"]'))
    with pytest.raises(GridbenchError, match=r"e.toml: scenes\[0\].effects = .*two_level.*primary hits only"):
        load_config(p)


def test_an_undeclared_effect_is_neither_compiled_nor_run(tmp_path, device):
    """Both entries through the render experiment's frames (Embree timers stubbed): the declared
    scene's program holds the effect kernels and its frames time their stages and Embree's occlusion
    queries on the same rays; the other scene's program has none of them, and nothing is cast."""
    p = tmp_path / "e.toml"
    p.write_text(CONFIG)
    cfg = load_config(p)
    ctx = SimpleNamespace(config=cfg, device=device)
    for entry, declared in zip(cfg.scenes, (True, False), strict=False):
        scene = entry_scene(entry)
        grid = build_grid(device, scene.mesh, "compressed").grid
        rays, _ = camera_rays(scene.camera, cfg.render.size, cfg.render.size)
        reference = EmbreeOracle(scene.mesh).trace(rays)
        calls = []
        occluded = lambda kind, secondary, calls=calls: calls.append(secondary.n) or 1e-3  # noqa: E731
        rows = frames._frames(ctx, scene, "compressed", grid, TraceOptions(), reference, lambda: 1e-3, occluded)
        metrics = {r["metric"] for r in rows}
        kernels = Renderer(device, scene.mesh, grid, scene.camera, scene.light, scene.effects, 8).tracer.kernel_names
        if declared:
            assert EFFECT_KERNELS <= kernels
            assert {
                "stage_make_shadow_rays_s",
                "stage_trace_shadow_s",
                "stage_make_ao_rays_s",
                "stage_trace_ao_s",
                "rays_shadow",
                "rays_ao",
                "peer_occluded_shadow_s",
                "peer_occluded_ao_s",
            } <= metrics
            hits = next(r["value"] for r in rows if r["metric"] == "rays_shadow")
            assert hits > 0 and calls == [24 * 24, 24 * 24 * 2] * cfg.run.frames  # shadow then AO rays, per frame
        else:
            assert not EFFECT_KERNELS & kernels
            assert not [m for m in metrics if "shadow" in m or "ao" in m.split("_")] and calls == []
            assert {m for m in metrics if m.startswith("stage_")} == {"stage_trace_primary_s", "stage_shade_diffuse_s"}


def test_secondary_rays_are_the_frames(device):
    """Renderer.secondary_rays: the shadow rays of the last frame, from just off each hit towards the light."""
    scene = entry_scene(SimpleNamespace(name="watertight_sphere", scale=1.0, seed=0, effects=("shadows",)))
    grid = build_grid(device, scene.mesh, "compressed").grid
    r = Renderer(device, scene.mesh, grid, scene.camera, scene.light, scene.effects, 16)
    f = r.render()
    s = r.secondary_rays("shadow")
    hit = (f.prim.ravel() >= 0)[r.order]  # ray i (tile order) is pixel order[i]
    assert s.n == r.n and np.all(s.tmax[hit] > 0) and np.all(s.tmax[~hit] < 0)
    to_light = np.asarray(scene.light, np.float32) - s.origins[hit]
    np.testing.assert_allclose(s.directions[hit], to_light, rtol=1e-5, atol=1e-5)
    with pytest.raises(GridbenchError, match="no ao rays"):
        r.secondary_rays("ao")


def test_effects_section():
    from harness.report.data import RunData
    from harness.report.effects import effects
    from harness.report.sections import Ctx
    from harness.results import row

    rows = []
    for v, k in (("compressed", 1.0), ("rank+slices16+boxes+skip4", 0.5)):
        for i in range(3):
            rows += [
                row("render", "fairy_forest", v, "frame_s", 0.1 * k, "s", i),
                row("render", "fairy_forest", v, "stage_trace_primary_s", 0.04 * k, "s", i),
                row("render", "fairy_forest", v, "stage_make_shadow_rays_s", 0.001, "s", i),
                row("render", "fairy_forest", v, "stage_trace_shadow_s", 0.019, "s", i),
                row("render", "fairy_forest", v, "stage_shade_diffuse_s", 0.002, "s", i),
                row("render", "fairy_forest", v, "peer_occluded_shadow_s", 0.01, "s", i),
                row("render", "buddha", v, "stage_trace_primary_s", 0.03, "s", i),
            ]
        rows.append(row("render", "fairy_forest", v, "rays_shadow", 1e6, "count"))
    for mode, t in (("1i-fast-medium", 0.02), ("16i-fast-medium", 0.01), ("16c-fast-medium", 0.015)):
        rows += [row("render", "fairy_forest", f"embree-{mode}", "occluded_shadow_s", t, "s", i) for i in range(3)]
    html = effects(Ctx(RunData(pd.DataFrame(rows)), {}, "synthetic", "."))
    assert "<code>rank+slices16+boxes+skip4</code>" in html and "20.0 ms" in html and "buddha" not in html.lower()
    assert "20.0 %" in html and "40.0 %" in html  # the shadow stages' share of each variant's frame
    assert "10.0 ms (100, 16i-fast-medium)" in html  # Embree: 1e6 rays in 10 ms, in its fastest occlusion mode
    assert effects(Ctx(RunData(pd.DataFrame([r for r in rows if "shadow" not in r["metric"]])), {}, "s", ".")) is None


def test_embree_occlusion_runs_in_its_fastest_mode_for_each_ray_kind():
    """The render experiment's occlusion timer: each candidate mode measured once per ray kind on the
    first rays it is given (rows embree-<mode> occluded_<kind>_s), then one query per call."""
    from harness.trace.peer import PeerMode, PeerScenes
    from harness.trace.rays import Rays

    mesh = entry_scene(SimpleNamespace(name="watertight_sphere", scale=1.0, seed=0, effects=("diffuse",))).mesh
    best = PeerMode.parse("16c-fast-medium")
    timer = frames._FastestOcclusion(PeerScenes(mesh, [best]), best, "sphere", 2)
    rng = np.random.default_rng(1)
    rays = Rays.checked(rng.uniform(-3, 3, (500, 3)), rng.normal(size=(500, 3)), tmin=0.0, tmax=10.0)
    assert timer("shadow", rays) > 0 and timer("shadow", rays) > 0
    assert len(timer.rows) == 7 * 2 and {r["metric"] for r in timer.rows} == {"occluded_shadow_s"}
    assert {r["variant"] for r in timer.rows} == {"embree-1i-fast-medium"} | {
        f"embree-{p}{c}-fast-medium" for p in (4, 8, 16) for c in "ic"
    }
    timer("ao", rays)
    assert len(timer.rows) == 28 and set(timer.mode) == {"shadow", "ao"}
