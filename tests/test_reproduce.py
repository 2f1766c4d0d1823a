"""End to end: the smoke config into a temporary results folder, then its report."""

import dataclasses
import re
from pathlib import Path

import pytest

from harness.config import config_path, load_config
from harness.errors import GridbenchError
from harness.experiments.runner import run_config
from harness.results import load_run
from harness.scenes import load_scene
from harness.trace.peer import measured_modes

EXPECTED = {
    "build": {
        "stage_fill_offsets_s",
        "build_total_s",
        "bytes_total",
        "nh",
        "non_empty",
        "references",
        "fill_offsets_s",
        "mx",
        "stage_count_block_bits_s",
    },
    "render": {
        "frame_s",
        "trace_s",
        "agreement",
        "cells_per_ray",
        "leaf_cells_per_ray",
        "entries_per_ray",
        "loaded_per_ray",
        "tris_per_ray",
        "bvh_build_s",
        "peer_ratio",
    },
    "figure5": {"fill_offsets_s", "mx", "triangles"},
    "figure1": {"bytes_total"},
}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """The smoke config end to end, on two of its scenes (a game-like one and a scan) and three of
    its Figure 5 scales: every experiment and variant but the accuracy experiment, whose 36
    variants test_accuracy measures on a tiny scene (CI's perf-check runs the smoke config whole)."""
    root = tmp_path_factory.mktemp("results")
    cfg = load_config(config_path("smoke"))
    cfg = dataclasses.replace(
        cfg,
        scenes=(cfg.scenes[0], cfg.scenes[-1]),
        figure5=dataclasses.replace(cfg.figure5, scales=cfg.figure5.scales[:3]),
        experiments=dataclasses.replace(cfg.experiments, accuracy=False),
    )
    return cfg, run_config(cfg, root=root, progress=False)


def test_smoke_run_has_every_artefact(smoke_run):
    cfg, run_dir = smoke_run
    df, meta = load_run(run_dir)
    assert meta["status"] == "complete" and meta["config_hash"] == cfg.text_hash
    assert "cl_device" in meta["testbed"]
    for experiment, metrics in EXPECTED.items():
        assert metrics <= set(df[df.experiment == experiment].metric), experiment
    scenes = {s.name for s in cfg.scenes}
    for experiment in ("build", "render"):
        assert set(df[df.experiment == experiment].scene) == scenes
    # where the run's minutes went: every scene's loading and measurements, every Figure 5 point
    parts = {f"{m}/{s}" for m in ("scene", "build", "render") for s in scenes}
    parts |= {f"figure5/{p}" for p in df[df.experiment == "figure5"].scene}
    assert parts <= set(meta["wall_s"]) and all(v >= 0 for v in meta["wall_s"].values())
    # and where its memory went: every part's peak, a layout's build and the render's steps inside it
    peaks, starts = meta["peak_rss_bytes"], meta["start_rss_bytes"]
    inner = {f"{m}/{s}/{x}" for s in scenes for m, x in (("build", "rank"), ("render", "oracle"), ("render", "peer"))}
    assert parts | inner <= set(peaks) and all(peaks[k] >= starts[k] > 0 for k in peaks)
    assert meta["triangles"] == {
        f"scene/{s.name}": load_scene(s.name, scale=s.scale).mesh.n_triangles for s in cfg.scenes
    }
    assert df[df.experiment == "figure5"].scene.nunique() == len(cfg.figure5.scales) == 3
    ffd = df[(df.experiment == "build") & (df.variant == "compressed_decreasing")]
    assert {"nh", "bytes_total", "stage_fill_offsets_s"} <= set(ffd.metric)
    assert set(ffd.scene) == scenes
    render = df[(df.experiment == "render") & (df.metric == "agreement")]
    assert (render.value >= 0.999).all(), render
    # Every configured Embree mode and the searched packet widths ran on every scene, with its
    # build and Embree's own memory count.
    peer = df[(df.experiment == "render") & df.variant.str.startswith("embree-")]
    assert set(peer.variant) == {m.variant for m in measured_modes(cfg.render.embree_modes)}
    assert {f"embree-{m}" for m in cfg.render.embree_modes} < set(peer.variant)
    assert {"trace_s", "bvh_build_s", "bytes_total"} <= set(peer.metric) and set(peer.scene) == scenes
    assert (peer[peer.metric == "bytes_total"].value > 0).all()
    for variant in ("compressed+skip8", "rank+skip8", "compressed+slices8+skip4", "rank+slices16+skip4"):  # smoke.toml
        skip = df[(df.experiment == "render") & (df.variant == variant)]
        assert {"trace_s", "block_bits_s", "bytes_block_bits", "agreement"} <= set(skip.metric), variant
        assert set(skip.scene) == scenes, variant
    bins = df[(df.experiment == "render") & (df.variant == "rank+slices8+skip4+bins")]
    assert {"trace_s", "ref_boxes_s", "bytes_ref_boxes", "agreement"} <= set(bins.metric) and set(bins.scene) == scenes
    refs = (
        df[(df.experiment == "build") & (df.variant == "compressed") & (df.metric == "references")]
        .groupby("scene")
        .value.max()
    )
    rb = bins[bins.metric == "bytes_ref_boxes"].groupby("scene").value.max()
    assert (rb == 4 + 2 * refs.loc[rb.index]).all() and len(rb) == len(scenes)  # a header word, 2 B a reference
    # The two-level grid (opt-in, smoke.toml's render.layouts) is built, timed and traced beside the others.
    assert {"two_level+slices8", "two_level+slices16"} <= set(df[df.experiment == "render"].variant)
    two = df[df.variant == "two_level"]
    assert {"build_total_s", "bytes_total", "top_non_empty", "leaf_cells"} <= set(two[two.experiment == "build"].metric)
    traced = two[two.experiment == "render"]
    assert {"trace_s", "peer_ratio", "agreement"} <= set(traced.metric) and set(traced.scene) == scenes
    assert (traced[traced.metric == "leaf_cells_per_ray"].value > 0).all()
    assert (traced[traced.metric == "agreement"].value >= 0.999).all()
    assert (run_dir / "files" / "figure1_lucy.png").stat().st_size > 1000
    assert not (run_dir / "parts").exists() and not (run_dir / "spill").exists()


def test_report_files_and_links(smoke_run, tmp_path):
    from harness.report import build_report

    _, run_dir = smoke_run
    index = Path(build_report(run_dir, tmp_path))
    html = index.read_text()
    for section in (
        "Table 1",
        "Table 2",
        "Figure 1",
        "Figure 3",
        "Figure 4",
        "Figure 5",
        "Embree",
        "Beyond the paper: build and trace speed",
        "skipping / fastest Embree",
        "slice walk / fastest Embree",
        "At a glance",
        "The speed peer: Embree from C++",
        "boxed references build",
        "Beyond the paper: the two-level grid",
        "two-level grid (ours)",
        "Where the time goes: counters per ray",
    ):
        assert section in html, section
    links = re.findall(r'(?:src|href)="([^"#]+)"', html)
    assert links
    for link in links:
        assert (index.parent / link).is_file(), link


def test_resume_redoes_only_missing_parts(tmp_path):
    from harness.results import new_run

    cfg = load_config(config_path("smoke"))
    run = new_run(cfg.run.name, tmp_path)
    (run.dir / "started.json").write_text(f'{{"config_hash": "{cfg.text_hash}"}}')
    run.write_part("figure5", "marker", [])
    out = run_config(cfg, only=["figure3"], resume=run.run_id, root=tmp_path, progress=False)
    df, _ = load_run(out)
    assert set(df.experiment) == {"build"}


def test_resume_refuses_another_config(tmp_path):
    from harness.results import new_run

    cfg = load_config(config_path("smoke"))
    run = new_run(cfg.run.name, tmp_path)
    (run.dir / "started.json").write_text('{"config_hash": "different"}')
    with pytest.raises(GridbenchError, match="another config"):
        run_config(cfg, resume=run.run_id, root=tmp_path, progress=False)
