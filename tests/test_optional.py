"""A run without the optional parts (harness.optional): an error by default, a stated skip in
"skip" mode. A part is made absent by putting None in sys.modules under its module's name, which
makes its import fail as it does where the package is not installed."""

import dataclasses
import json
import sys

import numpy as np
import pytest

from harness import optional
from harness.config import config_path, load_config
from harness.errors import GridbenchError
from harness.experiments.runner import run_config
from harness.report.publish import build_report
from harness.results import load_run

ALL = tuple(p.name for p in optional.PARTS)


def hide(monkeypatch, *parts):
    for name in parts:
        monkeypatch.setitem(sys.modules, optional.BY_NAME[name].module, None)


def test_every_part_is_present_here_and_none_is_listed(monkeypatch):
    monkeypatch.delenv(optional.ENV, raising=False)
    assert all(optional.why_absent(p) is None for p in optional.PARTS)
    assert optional.absent_parts(["build", "render", "figure1", "figure5", "accuracy"]) == []


def test_an_absent_part_is_an_error_by_default(monkeypatch):
    monkeypatch.delenv(optional.ENV, raising=False)
    hide(monkeypatch, "peer")
    with pytest.raises(GridbenchError, match=r"absent: peer .*gridbench_embree.*GRIDBENCH_OPTIONAL=skip"):
        optional.absent_parts(["build", "render"])
    assert optional.absent_parts(["build", "figure5"]) == []  # measurements that do not use the peer


def test_skip_mode_lists_what_each_absent_part_leaves_out(monkeypatch):
    monkeypatch.setenv(optional.ENV, "skip")
    hide(monkeypatch, "oracle", "images")
    absent = optional.absent_parts(["build", "render", "figure1"])
    assert [a["part"] for a in absent] == ["oracle", "images"]
    assert [a["module"] for a in absent] == ["embreex", "OpenImageIO"]
    assert all(a["reason"] and a["left_out"] for a in absent)
    assert [a["part"] for a in optional.absent_parts(["figure1"])] == ["images"]


def test_a_bad_mode_names_the_variable(monkeypatch):
    monkeypatch.setenv(optional.ENV, "maybe")
    with pytest.raises(GridbenchError, match=r"GRIDBENCH_OPTIONAL='maybe': expected one of require, skip"):
        optional.absent_parts(["render"])


def test_a_png_without_openimageio_has_the_same_pixels(monkeypatch, tmp_path):
    from PIL import Image

    from harness.trace.images import write_png

    rgba = np.random.default_rng(3).integers(0, 256, (5, 7, 4), dtype=np.uint8)
    write_png(tmp_path / "oiio.png", rgba)
    hide(monkeypatch, "images")
    write_png(tmp_path / "pillow.png", rgba)
    for name in ("oiio.png", "pillow.png"):
        with Image.open(tmp_path / name) as im:
            assert im.mode == "RGB"
            assert np.array_equal(np.asarray(im), rgba[..., :3]), name


@pytest.fixture(scope="module")
def bare_config():
    """configs/gpu_check.toml's render, build and Figure 1: every experiment an optional part touches
    but the accuracy one (test_accuracy covers its variants)."""
    cfg = load_config(config_path("gpu_check"))
    return dataclasses.replace(
        cfg, experiments=dataclasses.replace(cfg.experiments, figure5=False, figure3=False, accuracy=False)
    )


def test_a_run_without_a_part_fails_before_it_starts(monkeypatch, tmp_path, bare_config):
    monkeypatch.delenv(optional.ENV, raising=False)
    hide(monkeypatch, "oracle")
    with pytest.raises(GridbenchError, match="absent: oracle"):
        run_config(bare_config, root=tmp_path / "results", progress=False)
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").iterdir())


def test_a_run_without_the_optional_parts_skips_their_rows_and_says_so(monkeypatch, tmp_path, bare_config):
    monkeypatch.setenv(optional.ENV, "skip")
    hide(monkeypatch, *ALL)
    run_dir = run_config(bare_config, root=tmp_path / "results", progress=False)
    df, meta = load_run(run_dir)
    assert [a["part"] for a in meta["absent"]] == list(ALL)
    render = df[df.experiment == "render"]
    assert not render.variant.str.startswith("embree-").any()
    assert not {"agreement", "peer_ratio", "peer_trace_s"} & set(render.metric)
    assert {"frame_s", "trace_s", "cells_per_ray"} <= set(render.metric)
    assert (run_dir / "files" / "figure1_fairy_forest.png").is_file()
    index = build_report(run_dir, tmp_path / "reports")
    page = index.read_text()
    assert "This run went without optional parts" in page
    for a in meta["absent"]:
        assert f"<b>{a['part']}</b> ({a['module']}" in page
    assert "&lt;span" not in page  # the missing mark is HTML, not escaped text
    assert json.loads((run_dir / "meta.json").read_text())["absent"] == meta["absent"]
