"""`harness calibrate` and `harness pictures`: the stand-ins' grid statistics against the numpy build,
the memory formulas of harness.grids.memory, and the commands' one-line errors."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pytest

from harness.cli import main
from harness.grids import memory
from harness.grids.compressed import build_compressed
from harness.scenes import load_scene
from harness.scenes.calibrate import grid_stats

pytestmark = pytest.mark.usefixtures("scene_cache")


def test_grid_stats_equal_the_numpy_build():
    mesh = load_scene("fairy_forest", scale=0.01).mesh
    stats = grid_stats(mesh, chunk=500)  # four chunks: their references add up
    grid = build_compressed(stats.geometry, mesh.vertices[mesh.faces], "exact")
    assert (stats.non_empty, stats.refs, stats.nh) == (grid.non_empty, len(grid.L), len(grid.H) - 1)
    assert stats.compressed_bytes == memory.total(memory.grid_bytes(grid))
    cells, refs = stats.geometry.cells, len(grid.L)
    assert stats.uncompressed_bytes == 8 * cells + 4 * refs
    assert stats.ratio == stats.uncompressed_bytes / stats.compressed_bytes


def test_estimated_nh_is_the_non_empty_count():
    stats = grid_stats(load_scene("fairy_forest", scale=0.01).mesh, nh=False)
    assert stats.nh == stats.non_empty and stats.nh_source.startswith("estimate")


def test_calibrate_prints_the_paper_ratio(capsys):
    assert main(["calibrate", "--scale", "0.01", "--no-nh", "conference"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[-3:] == ["ratio", "paper", "diff"]
    row = out[2].split()
    assert row[0] == "conference" and row[-2] == f"{15.44 / 5.44:.2f}"


def test_calibrate_refuses_what_is_not_a_stand_in(capsys):
    assert main(["calibrate", "flat_plane"]) == 2
    assert "flat_plane is not a stand-in" in capsys.readouterr().err


def test_pictures_writes_one_png_per_scene(tmp_path, capsys):
    assert main(["pictures", "--size", "16", "--out", str(tmp_path), "single_triangle", "watertight_sphere"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["single_triangle.png", "watertight_sphere.png"]
    assert plt.imread(tmp_path / "watertight_sphere.png").shape[:2] == (16, 16)
    assert "of pixels hit" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["pictures", "--size", "0"], "--size must be positive"),
        (["pictures", "nowhere_scene"], "unknown scene 'nowhere_scene'"),
    ],
)
def test_pictures_errors_are_one_line(tmp_path, capsys, argv, message):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
