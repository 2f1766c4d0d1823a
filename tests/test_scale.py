"""The scale experiment: one structure at a time per size, its rows, the steps that do not fit,
the config's checks and the report's budget table."""

import re
from types import SimpleNamespace

import pytest

from harness import limits
from harness.config import Config, ScaleSection, load_config
from harness.errors import GridbenchError
from harness.experiments import scale
from harness.report.data import RunData
from harness.report.scale import largest_within

VARIANTS = ("compressed", "rank+slices8+skip4+indexed+runs")


def _config(**kw) -> Config:
    section = ScaleSection(scene="lucy", triangles=(2000, 4000), variants=VARIANTS, size=16, frames=1, **kw)
    return Config("test", "", scale=section)


def _measure(device, cfg, point):
    import pandas as pd

    ctx = SimpleNamespace(config=cfg, device=device, progress=False, absent=frozenset())
    return RunData(pd.DataFrame(scale.measure_point(ctx, point)))


@pytest.fixture(scope="module")
def measured(device):
    cfg = _config(embree_modes=("16c-fast-medium",))
    return {p: _measure(device, cfg, p) for p in scale.sweep_points(cfg)}


def test_every_structure_is_measured_alone_at_every_size(measured):
    for point, d in measured.items():
        n = d.med("scale", point, "scene", "triangles")
        assert n and abs(n - scale.parse_point(point)[1]) < 0.05 * n
        for s in (*VARIANTS, "compressed-build", "rank-build", "embree-medium"):
            peak, start = d.med("scale", point, s, "host_peak_bytes"), d.med("scale", point, s, "host_start_bytes")
            assert peak and start, (point, s)  # a step's peak may be below the size's start: memory freed
        for v in VARIANTS:
            assert d.med("scale", point, v, "rays") == 16 * 16
            total = d.med("scale", point, v, "bytes_device_total")
            comps = d.df[(d.df.variant == v) & d.df.metric.str.startswith("bytes_device_") & (d.df.scene == point)]
            assert total == comps[comps.metric != "bytes_device_total"].value.sum()
            assert d.med("scale", point, v, "agreement") >= 0.99
            assert d.med("scale", point, v, "hits") == d.med("scale", point, "embree-medium", "hits")
        assert d.med("scale", point, "compressed", "bytes_device_triangles_flat") == 48 * n
        assert d.med("scale", point, VARIANTS[1], "bytes_device_triangles_indexed") < 48 * n
        assert d.med("scale", point, "compressed-build", "stage_fill_offsets_s") > 0
        assert d.med("scale", point, "embree-medium", "fastest_packet") in (4, 8, 16)
        assert d.med("scale", point, "machine", "memory_bytes") == limits.memory_bytes()


def test_a_step_that_does_not_fit_is_not_run_and_its_line_ends(device, monkeypatch):
    """With the rank build's measured cost beyond this machine at 4,000 triangles, that size has a
    does_not_fit row for the build and its variant, and neither a build nor a trace row."""
    cfg = _config(embree_modes=())
    point = scale.point_name("lucy", 4000)
    monkeypatch.setitem(limits.STEPS, "build (rank)", (limits.memory_bytes() / 3000, 0))
    d = _measure(device, cfg, point)
    assert d.med("scale", point, "rank-build", "does_not_fit") == limits.step_bytes("build (rank)", 4000)
    assert d.med("scale", point, VARIANTS[1], "does_not_fit")
    assert (
        d.med("scale", point, "rank-build", "build_s") is None and d.med("scale", point, VARIANTS[1], "trace_s") is None
    )
    assert d.med("scale", point, "compressed", "trace_s")  # the smaller steps still ran


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('variants = ["rank+slices5"]', "scale.variants[0] = 'rank+slices5' is not a render variant"),
        ('scene = "teapot_stadium"', "scale.scene = 'teapot_stadium' is not a stand-in"),
        ("triangles = []", "scale.triangles = [] gives the scale experiment no sizes"),
        ("triangles = [500]", "scale.triangles[0] = 500 (lucy)"),
        ('embree_modes = ["32c-fast"]', "scale.embree_modes[0]"),
    ],
)
def test_the_scale_section_is_checked_before_the_run(tmp_path, text, message):
    path = tmp_path / "s.toml"
    body = "[experiments]\ntable1 = false\ntable2 = false\nfigure1 = false\nfigure3 = false\nfigure4 = false\n"
    body += "figure5 = false\nscale = true\n[scale]\n" + ("" if "triangles" in text else "triangles = [2000]\n")
    path.write_text(body + text + "\n")
    with pytest.raises(GridbenchError, match=re.escape(message)):
        load_config(path)


def test_a_size_whose_scene_cannot_be_made_here_is_refused_naming_the_step(tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "memory_bytes", lambda: 2**30)
    path = tmp_path / "s.toml"
    path.write_text(
        "[experiments]\ntable1 = false\ntable2 = false\nfigure5 = false\nfigure1 = false\n"
        "figure3 = false\nfigure4 = false\nscale = true\n[scale]\ntriangles = [100_000_000]\n"
    )
    with pytest.raises(GridbenchError, match="'scene generation or loading' alone would hold"):
        load_config(path)


def test_the_scale_config_lists_no_scenes_and_loads():
    cfg = load_config("configs/scale.toml")
    assert cfg.experiments.enabled() == ("scale",) and not cfg.scenes
    assert cfg.scale.triangles[0] == 1_000_000 and "compressed" in cfg.scale.variants
    from harness.trace.peer import PeerMode

    builds = [scale.embree_structure(PeerMode.parse(m)) for m in cfg.scale.embree_modes]
    assert builds == ["embree-medium", "embree-medium-compact"]  # Embree's default and compact BVHs


def test_the_budget_is_solved_on_the_line_through_the_two_largest_sizes():
    pts = [(1e6, 5e8), (2e6, 3e8), (4e6, 5e8)]  # 100 B per triangle plus 100 MB
    assert largest_within(pts, 1e9) == pytest.approx(9e6)
    assert largest_within([(2e6, 2e8)], 1e9) == pytest.approx(1e7)  # one size: through the origin
    assert largest_within([], 1e9) is None


def test_the_report_shows_the_figure_and_the_budget_table(measured, tmp_path):
    import pandas as pd

    from harness.report.scale import scale as section

    df = pd.concat([d.df for d in measured.values()])
    ctx = SimpleNamespace(data=RunData(df), out=tmp_path, device="the device")
    html = section(ctx)
    assert html and (tmp_path / "scale.png").is_file()
    assert "At a memory budget" in html and "Embree default BVH (medium)" in html and "compressed build" in html
    assert "compressed (the paper&#x27;s walk)" in html  # html.escape with quote=True
    assert html.count("(projected)") >= 4  # 2 GiB from a few thousand triangles is a projection


def test_the_paper_config_leaves_the_scale_experiment_out():
    assert not load_config("configs/paper.toml").experiments.scale
