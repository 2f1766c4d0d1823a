"""`harness benchmark`: the render experiment's measurement on a tiny stand-in, printed as two tables."""

from harness.cli import main


def test_benchmark_prints_the_render_experiments_variants(capsys):
    argv = ["benchmark", "--scenes", "buddha", "--scale", "0.001", "--size", "16", "--layouts", "compressed",
            "rank", "--skip", "4", "--slices", "0", "--slice-packets", "8", "--slice-culls", "bounds",
            "--embree-modes", "1i-robust-medium", "16c-fast-medium"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "failed" not in out
    for variant in ("compressed", "rank", "compressed+skip4", "rank+skip4", "compressed+slices8", "rank+slices8"):
        assert any(line.split()[2:3] == [variant] for line in out.splitlines()), variant
    modes = [line.split()[1] for line in out.splitlines() if line.startswith("buddha") and "rtcIntersect" in line]
    assert sorted(m.rstrip("*") for m in modes) == ["16c-fast-medium", "1i-robust-medium"]
    assert sum(m.endswith("*") for m in modes) == 1  # the fastest mode, the peer of every ratio
