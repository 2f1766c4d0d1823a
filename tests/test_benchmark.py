"""`harness benchmark`: the render experiment's measurement on a tiny stand-in, printed as two tables."""

from harness.cli import main


def test_benchmark_prints_the_render_experiments_variants(capsys, monkeypatch):
    import harness.trace.tracer as tracer

    meshes, grids = [], []
    real_tris, real_params = tracer.triangle_buffer, tracer.tracer_grid_params
    monkeypatch.setattr(tracer, "triangle_buffer", lambda d, m, f: meshes.append(m) or real_tris(d, m, f))
    monkeypatch.setattr(tracer, "tracer_grid_params", lambda geom: grids.append(geom) or real_params(geom))
    argv = [
        "benchmark",
        "--scenes",
        "buddha",
        "--scale",
        "0.001",
        "--size",
        "16",
        "--layouts",
        "compressed",
        "rank",
        "two_level",
        "--skip",
        "4",
        "--slices",
        "0",
        "--slice-packets",
        "8",
        "--slice-culls",
        "bounds",
        "--embree-modes",
        "1i-robust-medium",
        "16c-fast-medium",
    ]
    assert main(argv) == 0
    # the render experiment's variants share their uploads: the triangles once, each grid once
    # (two_level's top grid has a geometry of its own), not once per variant
    assert len(meshes) == 1 and len(grids) == 3
    out = capsys.readouterr().out
    assert "failed" not in out
    rows = {line.split()[2]: line.split() for line in out.splitlines() if line.startswith("buddha ")}
    for variant in ("compressed", "rank", "compressed+skip4", "rank+skip4", "compressed+slices8", "rank+slices8"):
        assert variant in rows and float(rows[variant][12]) == 0, variant  # no leaf cells on a one-level grid
        assert float(rows[variant][7]) > 48, variant  # device B/tri: 48 B of flat triangles and a grid
    for variant in ("two_level", "two_level+slices8"):  # its sub-grids' cells, counted apart from the top grid's
        assert float(rows[variant][12]) > 0, variant
    modes = [line.split()[1] for line in out.splitlines() if line.startswith("buddha") and "rtcIntersect" in line]
    # the configured modes and the searched coherent widths of the BVH they build
    assert sorted(m.rstrip("*") for m in modes) == sorted(
        ["16c-fast-medium", "1i-robust-medium", "4c-fast-medium", "8c-fast-medium"]
    )
    assert sum(m.endswith("*") for m in modes) == 1  # the fastest mode, the peer of every ratio


def test_benchmark_rows_pair_every_variant_with_the_fastest_mode(device):
    from harness.cli import parser
    from harness.experiments.runner import RunContext
    from harness.trace import benchmark

    args = parser().parse_args(
        [
            "benchmark",
            "--layouts",
            "compressed",
            "--size",
            "32",
            "--skip",
            "--slices",
            "--embree-modes",
            "1i-robust-medium",
            "16c-fast-medium",
        ]
    )
    cfg = benchmark.render_config(args)
    assert cfg.run.frames == 5 and cfg.render.layouts == ("compressed",)
    ours, theirs = benchmark.bench_scene(RunContext(cfg, device, run=None), "buddha", 0.01)
    assert [r["mode"] for r in theirs] == [
        "1i-robust-medium",
        "16c-fast-medium",
        "4c-fast-medium",
        "8c-fast-medium",
    ] and sum(r["best"] for r in theirs) == 1
    best = next(r["mode"] for r in theirs if r["best"])
    assert [r["layout"] for r in ours] == ["compressed"] and ours[0]["build_s"] > 0
    assert all(r["embree_mode"] == best and r["ratio_best"] > 0 and r["agree"] >= 0.9999 for r in ours)
