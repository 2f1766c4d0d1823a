"""The HTML report, from synthetic complete runs written with harness.results (no OpenCL)."""

import html
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness.errors import GridbenchError
from harness.report import build_report
from harness.report.data import crossovers
from harness.results import new_run, row

SCENES = {"fairy_forest": 1.0, "conference": 2.0, "thai_statue": 8.0}  # size factor per scene
STAGES = {
    "compute_domain_bits": 2e-3,
    "count_nonempty_cells": 0.5e-3,
    "fill_offsets": 9e-3,
    "compute_offsets": 2e-3,
    "compute_prefix_sum": 0.4e-3,
    "insert_indices": 2.5e-3,
}
# figure5: OpenCL cost ~ constant + slow growth, C++ ~ linear in Mx, crossing between Mx 400 and 800
SWEEP_MX = [25, 50, 100, 200, 400, 800, 1600, 3200]
PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
    "1f15c4890000000d49444154789c6360000002000001e221bc330000000049454e44ae426082"
)


def opencl_s(mx):
    return 1e-3 * (mx / 600) ** 0.5


def cpp_s(mx):
    return 1e-3 * (mx / 600)


def scene_rows(scene: str, k: float, render: bool) -> dict[str, list]:
    b = []
    for i in range(3):
        for st, t in STAGES.items():
            b.append(row("build", scene, "compressed", f"stage_{st}_s", t * k * (1 + 0.1 * i), "s", i))
        b.append(row("build", scene, "compressed", "build_total_s", sum(STAGES.values()) * k * (1 + 0.1 * i), "s", i))
        b.append(row("build", scene, "uncompressed", "build_total_s", 0.01 * k, "s", i))
        b.append(row("build", scene, "cpp", "fill_offsets_s", 3e-3 * k * (1 + 0.1 * i), "s", i))
    tri = int(10_000 * k)
    b += [
        row("build", scene, "compressed", "triangles", tri, "count"),
        row("build", scene, "compressed", "mx", 50 * k, "count"),
        row("build", scene, "compressed", "bytes_total", 1_000_000 * k, "B"),
        row("build", scene, "uncompressed", "bytes_total", 4_000_000 * k, "B"),
        row("build", scene, "compact", "bytes_total", 2_500_000 * k, "B"),
        row("build", scene, "scene", "bytes_total", 240_000 * k, "B"),
    ]
    out = {"build": b}
    if render:
        r = []
        for layout, ft in (
            ("compressed", 0.05),
            ("uncompressed", 0.06),
            ("compact", 0.055),
            ("embree-1i-robust-medium", 0.2),
            ("embree-16c-fast-medium", 0.1),
        ):
            r += [row("render", scene, layout, m, ft * k, "s", i) for i in range(3) for m in ("frame_s", "trace_s")]
        for layout, ft in (("compressed", 0.05), ("uncompressed", 0.06), ("compact", 0.055)):
            r += [row("render", scene, layout, "peer_trace_s", 0.1 * k, "s", i) for i in range(3)]
            r += [row("render", scene, layout, "peer_ratio", 0.1 / ft, "ratio", i) for i in range(3)]
            r += [
                row("render", scene, layout, "agreement", 0.99995, "ratio"),
                row("render", scene, layout, "max_t_diff_rel", 1e-6, "ratio"),
                row("render", scene, layout, "rays", 4096, "count"),
                row("render", scene, layout, "cells_per_ray", 12.5, "count"),
                row("render", scene, layout, "tris_per_ray", 3.25, "count"),
            ]
        for layout, per_tri in (("compressed", 60.0), ("uncompressed", 50.0), ("compact", 40.0)):
            r.append(row("render", scene, layout, "bytes_device_per_triangle", per_tri, "ratio"))
        for mode, nbytes in (("1i-robust-medium", 900_000), ("16c-fast-medium", 800_000)):
            r += [
                row("render", scene, f"embree-{mode}", "bvh_build_s", 0.02, "s"),
                row("render", scene, f"embree-{mode}", "bytes_total", nbytes * k, "B"),
            ]
        out["render"] = r
    return out


def make_run(root: Path, render: bool = True, figure5: bool = True) -> Path:
    run = new_run("synthetic", root=root)
    for scene, k in SCENES.items():
        for exp, rows in scene_rows(scene, k, render).items():
            run.write_part(exp, scene, rows)
    if figure5:
        for _j, mx in enumerate(SWEEP_MX):
            p = f"thai_statue@{mx / 3200:g}"
            rows = [row("figure5", p, "opencl", "fill_offsets_s", opencl_s(mx), "s", i) for i in range(3)]
            rows += [row("figure5", p, "cpp", "fill_offsets_s", cpp_s(mx), "s", i) for i in range(3)]
            rows += [
                row("figure5", p, "grid", m, v, "count")
                for m, v in (
                    ("triangles", mx**2 * 10),
                    ("mx", mx),
                    ("rows", mx * mx),
                    ("non_empty", mx * 7),
                    ("nh", mx * 9),
                )
            ]
            run.write_part("figure5", p, rows)
    (run.files / "figure1_fairy_forest.png").write_bytes(PNG)
    # the runner files the figure1 part under the scene "figure1"; the rows name the pictured scene
    run.write_part(
        "figure1",
        "figure1",
        [
            row("figure1", "fairy_forest", "compressed", "bytes_total", 1_000_000, "B"),
            row("figure1", "fairy_forest", "uncompressed", "bytes_total", 4_000_000, "B"),
        ],
    )
    config = (
        '[run]\nname = "synthetic"\n[render]\nsize = 64\n[[scenes]]\nname = "fairy_forest"\nscale = 0.01\n# <script>\n'
    )
    meta = {
        "testbed": {
            "cpu": "Test CPU <b>",
            "cpu_cores": "2",
            "memory_gib": "7.7",
            "cl_platform": "Portable Computing Language",
            "cl_platform_version": "OpenCL 3.0 PoCL 3.0",
            "cl_device": "cpu-test",
            "cl_driver_version": "3.0",
            "version_numpy": "1.26",
            "git_commit": "abc123",
            "git_dirty": "True",
        },
        "config_path": "configs/synthetic.toml",
        "config_hash": "deadbeef",
        "config_text": config,
        "artefacts": ["table1", "table2", "figure1", "figure3", "figure4", "figure5"],
        "started": "2024-01-01T00:00:00",
    }  # the runner's layout; tiny_run uses a nested "config"
    return run.finish(meta)


def tiny_run(root: Path) -> Path:
    """A complete run with no figure to draw (agreement rows only): for the publishing tests."""
    run = new_run("tiny", root=root)
    run.write_part("render", "conference", [row("render", "conference", "compressed", "agreement", 1.0, "ratio")])
    return run.finish({"config": {"path": "tiny.toml", "hash": "0", "text": ""}, "testbed": {"cpu": "test"}})


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """One full synthetic run and its report, shared by the read-only checks (figures take seconds)."""
    tmp = tmp_path_factory.mktemp("full")
    run_dir = make_run(tmp / "results")
    index = build_report(run_dir, tmp / "reports")
    return run_dir, index, index.read_text()


def text_of(page: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


def test_report_has_every_section(report):
    _, index, page = report
    assert index.name == "index.html" and index.is_file()
    for heading in (
        "Run",
        "Testbed",
        "How this run differs from the paper",
        "Table 2",
        "Table 1",
        "Figure 3",
        "Figure 4",
        "Figure 5",
        "Figure 1",
        "Agreement with Embree",
        "Memory against speed",
        "Raw results",
    ):
        assert re.search(rf"<h2>{re.escape(html.escape(heading))}", page), heading
    assert "Not in this run" not in page
    assert "<table" in page and page.count("<img") == 5 + len(SCENES)  # a memory-speed picture per scene


def test_links_and_images_resolve_inside_the_report(report):
    _, index, page = report
    refs = re.findall(r'<img src="([^"]+)"', page) + re.findall(r'<a href="([^"#][^"]*)"', page)
    assert {"results.csv", "meta.json", "config.toml", "figure1_fairy_forest.png"} <= set(refs)
    for ref in refs:
        target = (index.parent / html.unescape(ref)).resolve()
        assert target.is_file() and index.parent.resolve() in target.parents, ref


def test_text_is_escaped(report):
    _, _, page = report
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert "Test CPU &lt;b&gt;" in page


def test_tables_hold_the_expected_numbers(report):
    _, _, page = report
    text = text_of(page)
    assert "4.00 ×" in text  # uncompressed / compressed of the synthetic bytes
    assert "2.50 ×" in text and "0.800 ×" in text  # compact / compressed, fastest Embree / compressed
    # The headline opens the page, before the testbed, with ours against the fastest Embree (paired):
    # compressed 0.1 / 0.05 = 2.00, the fastest of ours (compressed) and the fastest mode named.
    glance = text[text.index("At a glance") :]
    assert text.index("At a glance") < text.index("Testbed") or "Testbed" not in text
    assert "2.00 ×" in glance[:2000] and "16c-fast-medium" in glance[:2000]
    assert "16c-fast-medium (fastest)" in text and "1i-robust-medium" in text
    assert f"{11.22 / 5.41:.3g} ×" in text  # the paper's Fairy Forest ratio
    assert "64.77 ms" in text and "28.30 fps" in text  # paper's Table 2 beside ours
    # Fairy Forest (k = 1): medians are repeat 1 (x 1.1): total 16.4 ms x 1.1, OpenCL fill 9.9, C++ fill 3.3
    assert "18.0 ms" in text
    assert f"{(18.04 - 9.9 + 3.3):.3g} ms" in text  # the C++ column: total - OpenCL fill + C++ fill
    assert "20.0 fps" in text  # 1 / 0.05 s
    assert "(dirty working tree)" in text and "abc123" in text
    assert "99.995 %" in text and "1.00e-06" in text
    assert "deadbeef" in text and "configs/synthetic.toml" in text
    assert "Fairy Forest at 0.01 of the paper's triangle count" in text
    assert "0.95 MB" in text and "3.81 MB" in text  # figure 1 caption: 1e6 and 4e6 bytes


def test_crossover_names_the_right_range(report):
    _, _, page = report
    text = text_of(page)
    assert "C++ is faster below and OpenCL above Mx ≈ 600" in text
    assert "between measured Mx 400 and 800" in text


def test_crossover_interpolates_in_log_space():
    mx = [100, 1000]
    (c,) = crossovers(mx, [1, 100], [2.0, 1.0], [1.0, 2.0])  # ratio 2 -> 0.5: midpoint in log
    assert c.mx == pytest.approx(316.2277, rel=1e-4) and c.triangles == pytest.approx(10.0)
    assert c.cpp_wins_below and c.between == (100, 1000)
    assert crossovers(mx, [1, 2], [1.0, 1.0], [2.0, 3.0]) == []


def test_no_crossover_says_who_wins(tmp_path):
    run = new_run("nocross", root=tmp_path / "results")
    for mx in (10, 100, 1000):
        p = f"s@{mx}"
        run.write_part(
            "figure5",
            p,
            [
                row("figure5", p, "opencl", "fill_offsets_s", 1.0, "s"),
                row("figure5", p, "cpp", "fill_offsets_s", 2.0, "s"),
                row("figure5", p, "grid", "mx", mx, "count"),
                row("figure5", p, "grid", "triangles", mx * 5, "count"),
            ],
        )
    page = build_report(run.finish({"testbed": {"cpu": "test"}}), tmp_path / "reports").read_text()
    assert "No crossover: OpenCL is faster at every measured size" in text_of(page)
    assert "Not in this run" in page and "Table 2" in text_of(page.split("Not in this run")[1])


def test_run_without_render_rows_says_frame_rates_are_missing(tmp_path):
    run_dir = make_run(tmp_path / "results", render=False)
    page = build_report(run_dir, tmp_path / "reports").read_text()
    assert "Frame rates are missing" in page
    assert "<h2>Agreement with Embree" not in page
    assert "<h2>Table 2" in page
    assert "Agreement with Embree" in text_of(page.split("Not in this run")[1])


def test_partial_run_is_an_error(tmp_path):
    run = new_run("partial", root=tmp_path / "results")
    run.write_part("build", "x", [row("build", "x", "compressed", "build_total_s", 1, "s")])
    with pytest.raises(GridbenchError, match="interrupted"):
        build_report(run.dir, tmp_path / "reports")


def test_latest_points_at_the_new_report_and_rerun_replaces_it(tmp_path):
    reports = tmp_path / "reports"
    a = tiny_run(tmp_path / "results")
    first = build_report(a, reports)
    assert (reports / "latest").resolve() == first.parent.resolve()
    again = build_report(a, reports)  # same run: replaced in place
    assert again == first and again.is_file()
    b = tiny_run(tmp_path / "results")
    second = build_report(b, reports)
    assert second.parent.name == b.name != a.name
    assert (reports / "latest").resolve() == second.parent.resolve()
    assert first.is_file()
    assert not [p for p in reports.iterdir() if p.name.startswith(".")]  # no temporary folders left


def test_never_overwrites_another_runs_report(tmp_path):
    a = tiny_run(tmp_path / "r1")
    other = tmp_path / "r2" / a.name
    shutil.copytree(a, other)
    (other / "meta.json").write_text('{"status": "complete", "other": true, "testbed": {"cpu": "test"}}\n')
    build_report(a, tmp_path / "reports")
    with pytest.raises(GridbenchError, match="different run"):
        build_report(other, tmp_path / "reports")


def test_cli_prints_the_report_path(tmp_path, capsys):
    from harness.cli import main

    run_dir = tiny_run(tmp_path / "results")
    assert main(["report", str(run_dir), "--out", str(tmp_path / "reports")]) == 0
    out = capsys.readouterr().out.strip()
    assert out.endswith("index.html") and Path(out).is_file()


def test_report_imports_no_opencl():
    code = (
        "import sys, harness.report.publish, harness.report.commands; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pyopencl', 'embreex')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


CHROMIUM = Path("/usr/bin/chromium")


def test_page_renders_in_headless_chromium(report, tmp_path):
    """Writes the screenshot to $GRIDBENCH_SCREENSHOT too when set, for a person to look at."""
    if not CHROMIUM.exists():
        pytest.skip("Chromium is not installed (/usr/bin/chromium); apt-get install chromium to run this check")
    _, index, _ = report
    shot = tmp_path / "page.png"
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'chrome'}",
        f"--screenshot={shot}",
        "--window-size=1280,4000",
        index.resolve().as_uri(),
    ]
    subprocess.run(cmd, capture_output=True, timeout=60, env=dict(os.environ, HOME=str(tmp_path)))
    assert shot.is_file() and shot.stat().st_size > 10_000
    if os.environ.get("GRIDBENCH_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["GRIDBENCH_SCREENSHOT"])


def test_latest_is_a_copy_where_symlinks_fail(tmp_path, monkeypatch):
    def refuse(self, *args, **kwargs):
        raise OSError("symlinks not supported here")

    monkeypatch.setattr(Path, "symlink_to", refuse)
    reports = tmp_path / "reports"
    for _ in range(2):  # the second replaces the first copy
        index = build_report(tiny_run(tmp_path / "results"), reports)
        latest = reports / "latest"
        assert latest.is_dir() and not latest.is_symlink()
        assert (latest / "index.html").read_text() == index.read_text()
    assert not [p for p in reports.iterdir() if p.name.startswith(".")]


def two_level_run(root: Path) -> Path:
    """Lucy with the compressed grid and the opt-in two-level grid, built and traced, with counters."""
    s, r = "lucy", []
    r += [
        row("build", s, "compressed", m, v, "count") for m, v in (("triangles", 1000), ("references_per_triangle", 2.5))
    ]
    r += [row("build", s, "compressed", "bytes_total", 20_000, "B")]
    r += [row("build", s, "two_level", m, v, "count") for m, v in (("top_non_empty", 40), ("leaf_cells", 900))]
    r += [row("build", s, "two_level", m, v, "count") for m, v in (("leaf_non_empty", 300), ("references", 4000))]
    r += [row("build", s, "two_level", f"m{a}", m, "count") for a, m in zip("xyz", (4, 5, 6), strict=True)]
    parts = {"bits": 1000, "offsets": 500, "cells": 2500, "references": 16000}
    r += [row("build", s, "two_level", f"bytes_{p}", b, "B") for p, b in parts.items()]
    r += [row("build", s, "two_level", "bytes_total", sum(parts.values()), "B")]
    for i in range(3):
        r += [row("build", s, "compressed", "build_total_s", 0.010, "s", i)]
        r += [row("build", s, "two_level", "build_total_s", 0.025, "s", i)]
        r += [row("build", s, "two_level", "stage_sub_resolutions_s", 0.002, "s", i)]
    run = new_run("two", root=root)
    run.write_part("build", s, r)
    r = []
    for v, t, cells, leaves, entries, tests in (
        ("compressed", 0.04, 20.0, 0.0, 9.0, 9.0),
        ("two_level", 0.02, 14.0, 8.0, 5.0, 5.0),
        ("embree-16c-fast-medium", 0.01, None, None, None, None),
    ):
        r += [row("render", s, v, m, t, "s", i) for i in range(3) for m in ("frame_s", "trace_s")]
        r += [row("render", s, v, "rays", 4096, "count")]
        if cells is not None:
            r += [row("render", s, v, "peer_ratio", 0.01 / t, "ratio", i) for i in range(3)]
            for m, x in (("cells", cells), ("leaf_cells", leaves), ("entries", entries), ("loaded", entries)):
                r.append(row("render", s, v, f"{m}_per_ray", x, "mean"))
            r.append(row("render", s, v, "tris_per_ray", tests, "mean"))
    run.write_part("render", s, r)
    return run.finish({"config": {"path": "two.toml", "hash": "0", "text": ""}, "testbed": {"cpu": "test"}})


def test_two_level_and_counters_sections(tmp_path):
    page = build_report(two_level_run(tmp_path / "results"), tmp_path / "reports").read_text()
    assert "<h2>Beyond the paper: the two-level grid" in page and "<h2>Where the time goes" in page
    text = text_of(page)
    two = text[text.index("Beyond the paper: the two-level grid") :]
    assert "4 x 5 x 6" in two and "20.0 B" in two  # 20,000 B over 1,000 triangles
    assert "1.00 ×" in two  # 20,000 B against the compressed grid's 20,000
    assert "2.50 ×" in two  # build 25 ms against 10 ms
    assert "25.0 ms 0.0400 M/s 10.0 ms" in " ".join(two.split())  # 1,000 triangles in 25 ms
    # twice the paper's walk (the fastest one-level variant here too), half the fastest Embree
    assert "two_level 0.205 M/s 0.102 M/s 2.00 × compressed 0.102 M/s 2.00 × 0.500 ×" in " ".join(two.split())
    where = " ".join(text[text.rindex("Where the time goes") :].split())
    assert "Lucy two_level 0.205 M/s 0.500 × 6.00 8.00 5.00 5.00 5.00" in where  # top = 14 - 8 leaves
    assert "Lucy compressed 0.102 M/s 0.250 × 20.0 0 9.00 9.00 9.00" in where


def test_wall_summary_adds_parts_up_per_measurement():
    from harness.report.sections import wall_summary

    walls = {"render/lucy": 600.0, "render/buddha": 120.0, "scene/lucy": 60.0, "build/lucy": 300.0}
    assert wall_summary(walls) == "18.0 min: render 12.0 min, build 5.0 min, scenes 1.0 min"
    assert wall_summary({}) == "—"


def test_memory_speed_front_and_device_columns(report):
    """The Pareto front keeps exactly the undominated points; Table 2 and the headline give the
    device bytes per triangle of ours beside the fastest and the smallest Embree's."""
    from harness.report.memory_speed import Point, pareto

    pts = [Point("a", 40, 5.0), Point("b", 50, 4.0), Point("c", 60, 9.0), Point("d", 60, 8.0), Point("e", 90, 9.0)]
    assert [p.variant for p in pareto(pts)] == ["a", "c"]
    _, _, page = report
    text = text_of(page)
    other = text[text.index("Other structures") :][:1500]
    # Fairy Forest (k = 1): the paper's walk 60 B, our smallest (compact) 40 B, fastest Embree
    # 16c 800 KB / 10 K = 80 B, smallest Embree the same mode
    assert "60.0 B" in other and "compact" in other and "40.0 B" in other and "80.0 B" in other
    glance = text[text.index("At a glance") :][:3000]
    assert "60.0 B" in glance and "80.0 B" in glance
    section = text[text.index("Memory against speed") :]
    assert "Pareto front" in section
    # each scene says which of ours holds it in the least memory, and at what speed against the rest
    assert "Least memory of ours (the fastest within 5.0 % of the least, 40.0 B): compact, 40.0 B" in section
    assert "Embree's smallest, 16c" in section and "x its memory at" in section
    from harness.report.memory_speed import least_memory

    near = least_memory([Point("small", 20.0, 1.0), Point("near", 20.9, 4.0), Point("far", 60.0, 8.0)], None)
    assert near.startswith("Least memory of ours (the fastest within 5.0 % of the least, 20.0 B): near, 20.9 B")
    assert "0.50x the speed of our fastest (far, 60.0 B)" in near and "Embree" not in near


def test_skip_table_takes_the_paper_forms_only():
    """The skipping table compares <layout>+skip<B> with the paper's walk in the same triangle and
    list forms: a run that also traced +indexed or +runs forms (configs/large.toml) still reports."""
    from harness.report.variants import _skip_variants

    class Rows:
        def variants(self, *_):
            return ["rank", "rank+skip8", "rank+skip8+indexed", "rank+skip2", "rank+skip8+runs", "compressed+skip4"]

    assert _skip_variants(Rows(), "lucy", "rank") == ["rank+skip2", "rank+skip8"]


def test_the_paper_walk_is_found_under_either_triangle_form():
    """A run whose paper's walk traced indexed triangles only (render.paper_walk_triangles) has its
    rows under <layout>+indexed; the report's paper-walk columns read those, a flat run its own."""
    import pandas as pd

    from harness.report.data import RunData, paper_walk

    rows = [
        row("render", "lucy", "compressed+indexed", "frame_s", 0.5, "s"),
        row("render", "lucy", "rank+indexed", "frame_s", 0.4, "s"),
        row("render", "lucy", "rank+slices8+skip4", "frame_s", 0.2, "s"),
        row("render", "thai", "compressed", "frame_s", 0.3, "s"),
        row("render", "thai", "compressed+indexed", "frame_s", 0.35, "s"),
    ]
    d = RunData(pd.DataFrame(rows))
    assert paper_walk(d, "lucy") == "compressed+indexed" and paper_walk(d, "lucy", "rank") == "rank+indexed"
    assert paper_walk(d, "thai") == "compressed"  # both traced: the flat one keeps the plain name
    assert paper_walk(d, "thai", "rank") == "rank"  # neither: the plain name (its rows are missing)
