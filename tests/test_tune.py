"""`harness tune`: its trace variants share one upload of the mesh and grid per device (eight
copies of Lucy's per device ran two devices out of memory), hits are checked before timing, and
the command prints and writes every variant's medians with the device's default marked."""

import json

from harness.cli import main
from harness.devices import TRACE_VARIANTS, trace_variants, tune_traces
from harness.options import TraceOptions
from harness.scenes import load_scene


def test_trace_variants_upload_the_mesh_once_per_device(device, scene_cache, monkeypatch):
    import harness.trace.tracer as tracer

    uploads = []
    real = tracer.triangle_buffer
    monkeypatch.setattr(tracer, "triangle_buffer", lambda d, m, f: uploads.append(m) or real(d, m, f))
    scene = load_scene("buddha", scale=0.002)
    variants = {name: TRACE_VARIANTS[name] for name in ("dda one-ray wg64", "dda one-ray wg16")}
    variants["robust one-ray wg64"] = (TraceOptions(traversal="robust", packet=1), 64)
    out = tune_traces([device], scene, 32, 2, variants)
    mrays, default = out[device.label]
    assert set(mrays) == set(variants) and all(v > 0 for v in mrays.values())
    assert default.startswith("dda ")
    assert len(uploads) == 1  # one upload for three variants


def test_the_variants_are_the_paper_walks_and_both_slice_packets():
    v = trace_variants(4)
    assert set(TRACE_VARIANTS) < set(v)
    assert v["slices16+skip4"][0] == TraceOptions(traversal="slices", packet=16, skip=4)


def test_tune_builds_prints_and_writes_every_variant(scene_cache, tmp_path, capsys):
    out = tmp_path / "tune.json"
    rc = main(["tune", "--scene", "buddha", "--scale", "0.002", "--rounds", "1", "--no-trace", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "<- default" in text and "build, compressed + rank" in text
    got = json.loads(out.read_text())
    (dev,) = got["devices"].values()
    builds = dev["build_ms"]
    assert len(builds) >= 4  # each build work-group and each FILLOFFSETS shape
    for stages in builds.values():
        assert stages["total"] > 0 and "compressed:fill_offsets" in stages and "rank:insert_indices" in stages
