"""Bad inputs: each gives one line naming the file, field or value and exit 2 (or, for
the performance gate, a failing comparison), before any work, with nothing half-written."""

import json

import pytest

from harness.cli import main
from harness.results import COLUMNS

HEADER = ",".join(COLUMNS) + "\n"
TESTBED = {"cpu": "Test CPU", "cl_device": "test"}  # a run the harness wrote names its testbed
GOOD_ROWS = (
    "build,lucy,compressed,references,1000.0,count,0\n"
    "build,lucy,compressed,build_total_s,0.02,s,0\n"
    "build,lucy,compressed,build_total_s,0.021,s,1\n"
)


def run_folder(root, name, csv_text, meta=None):
    """A complete run folder written by hand (the runner no longer finishes a run with no rows)."""
    d = root / name
    d.mkdir(parents=True)
    (d / "meta.json").write_text(json.dumps({"run_id": name, "testbed": TESTBED, "versions": {}, **(meta or {})}))
    data = csv_text.encode() if isinstance(csv_text, str) else csv_text
    (d / "results.csv").write_bytes(data)
    return d


def one_line_error(capsys, *words):
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    return err


# -- 1. the performance gate cannot be emptied ----------------------------------------------------


def test_baseline_refuses_a_run_with_no_rows(tmp_path, capsys):
    empty = run_folder(tmp_path, "empty", HEADER)
    assert main(["baseline", str(empty), "--to", str(tmp_path / "baseline")]) == 2
    one_line_error(capsys, "results.csv: no rows, only the header")
    assert not (tmp_path / "baseline").exists()


def test_baseline_refuses_a_run_without_its_gated_totals(tmp_path, capsys):
    ungated = run_folder(tmp_path, "ungated", HEADER + "build,lucy,compressed,references,1000.0,count,0\n")
    assert main(["baseline", str(ungated), "--to", str(tmp_path / "baseline")]) == 2
    one_line_error(capsys, "build/lucy/compressed/build_total_s is missing")
    nan_total = run_folder(
        tmp_path,
        "nan",
        HEADER + "build,lucy,compressed,references,1000.0,count,0\nbuild,lucy,compressed,build_total_s,,s,0\n",
    )
    assert main(["baseline", str(nan_total), "--to", str(tmp_path / "baseline")]) == 2
    one_line_error(capsys, "build_total_s is missing or not a number")
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    assert main(["baseline", str(good), "--to", str(tmp_path / "baseline")]) == 0


def test_compare_against_a_baseline_with_nothing_to_compare_fails(tmp_path, capsys):
    empty = run_folder(tmp_path, "empty", HEADER)
    new = run_folder(tmp_path, "new", HEADER + GOOD_ROWS)
    assert main(["compare", str(empty), str(new)]) == 2  # the run reader refuses a run with no rows
    one_line_error(capsys, "results.csv: no rows")
    # every metric of another benchmark version: not compared, so nothing was gated either
    v1 = run_folder(tmp_path, "v1", HEADER + GOOD_ROWS, {"versions": {"build": {"benchmark": "a"}}})
    v2 = run_folder(tmp_path, "v2", HEADER + GOOD_ROWS, {"versions": {"build": {"benchmark": "b"}}})
    assert main(["compare", str(v1), str(v2)]) == 1
    assert "FAILED: no metric of the baseline could be compared" in capsys.readouterr().out
    assert main(["compare", str(new), str(new)]) == 0


def test_a_run_with_every_experiment_off_is_refused_before_it_starts(tmp_path, capsys):
    cfg = tmp_path / "off.toml"
    cfg.write_text(
        '[run]\nname = "off"\n[[scenes]]\nname = "single_triangle"\n[experiments]\n'
        + "".join(
            f"{a} = false\n" for a in ("table1", "table2", "figure1", "figure3", "figure4", "figure5", "accuracy")
        )
    )
    results = tmp_path / "results"
    assert main(["run", str(cfg), "--results", str(results)]) == 2
    one_line_error(capsys, "off.toml", "switches every artefact off")
    assert not results.exists() or not any(results.iterdir())


def test_a_run_that_measured_nothing_never_finishes(tmp_path):
    from harness.errors import GridbenchError
    from harness.results import new_run

    run = new_run("x", tmp_path)
    with pytest.raises(GridbenchError, match="measured no rows"):
        run.finish({})
    assert run.dir.is_dir() and not (tmp_path / run.run_id).exists()


# -- 4. a malformed results.csv is one line naming the file and line --------------------------------

MALFORMED = {
    "non-numeric value": (
        HEADER + GOOD_ROWS + "build,lucy,compressed,nh,lots,count,0\n",
        "line 5: value 'lots' is not a number",
    ),
    "empty file": (b"", "empty file"),
    "extra field": (
        HEADER + GOOD_ROWS + "build,lucy,compressed,nh,5,count,0,extra\n",
        "line 5: 8 fields, the header has 7",
    ),
    "truncated row": (HEADER + GOOD_ROWS + "build,lucy,compressed,nh,5\n", "line 5: 5 fields"),
    "binary file": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary data"),
    "not UTF-8": (HEADER.encode() + b"build,lucy,compr\xe9ssed,nh,5,count,0\n", "line 2: not UTF-8"),
    "bad repeat": (
        HEADER + GOOD_ROWS + "build,lucy,compressed,nh,5,count,one\n",
        "line 5: repeat 'one' is not an integer",
    ),
    "no header": (GOOD_ROWS, "line 1: missing columns"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
@pytest.mark.parametrize("command", ["compare", "report", "baseline", "history"])
def test_malformed_results_csv_is_named_with_its_line(tmp_path, capsys, case, command):
    data, message = MALFORMED[case]
    bad = run_folder(tmp_path, "bad", data)
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    argv = {
        "compare": ["compare", str(good), str(bad)],
        "report": ["report", str(bad), "--out", str(tmp_path / "rep")],
        "baseline": ["baseline", str(bad), "--to", str(tmp_path / "baseline")],
        "history": ["history", "append", str(bad)],
    }[command]
    assert main(argv) == 2
    one_line_error(capsys, str(bad / "results.csv"), message)
    assert not (tmp_path / "baseline").exists() and not (tmp_path / "rep" / "bad").exists()


def test_report_shows_a_variant_with_no_timing_number_as_missing(tmp_path):
    rows = (
        "accuracy,buddha,mt-dda-exact,frame_s,,s,0\n"
        "accuracy,buddha,mt64-dda-exact,frame_s,0.01,s,0\n"
        "accuracy,buddha,mt64-dda-exact,differ_share,0.0,share,0\n"
    )
    run = run_folder(tmp_path, "acc", HEADER + rows, {"run_id": "acc", "artefacts": ["accuracy"]})
    assert main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    assert "mt64-dda-exact" in (tmp_path / "rep" / "acc" / "index.html").read_text()


# -- 3. output paths are checked before the work; nothing half-written, no temporary file left ------


def _bad_outputs(tmp_path):
    (tmp_path / "a_file").write_text("x")
    return {
        "missing folder": (tmp_path / "missing" / "out.npz", "folder"),
        "a directory": (tmp_path, "is a folder"),
        "under a file": (tmp_path / "a_file" / "out.npz", "is not a folder"),
    }


def _no_temporaries(folder):
    left = [p.name for p in folder.rglob("*") if ".partial" in p.name or ".tmp" in p.name]
    assert not left, left


@pytest.mark.parametrize("case", ["missing folder", "a directory", "under a file"])
def test_trace_and_build_refuse_a_bad_output_before_the_work(tmp_path, capsys, case):
    out, message = _bad_outputs(tmp_path)[case]
    # the rays file does not exist either: the output is checked first, before anything is read or built
    assert main(["trace", "--scene", "single_triangle", "--rays", str(tmp_path / "none.npz"), "--out", str(out)]) == 2
    one_line_error(capsys, "--out", str(out), message)
    assert main(["build", "--scene", "no_such_scene", "--export", str(out)]) == 2
    one_line_error(capsys, "--export", str(out), message)
    _no_temporaries(tmp_path)


def test_unwritable_output_folder_is_named(tmp_path, capsys):
    import os

    target = tmp_path / "ro"
    target.mkdir()
    target.chmod(0o500)
    folder = target if os.geteuid() != 0 else __import__("pathlib").Path("/sys")  # root ignores permission bits
    assert main(["trace", "--scene", "single_triangle", "--rays", "none.npz", "--out", str(folder / "h.npz")]) == 2
    one_line_error(capsys, "--out", f"cannot write in {folder}")
    target.chmod(0o700)


def test_render_checks_both_images_first_and_writes_both_or_neither(tmp_path, capsys):
    png = tmp_path / "f.png"
    assert (
        main(
            [
                "render",
                "--scene",
                "no_such_scene",
                "--size",
                "8",
                "--out",
                str(png),
                "--exr",
                str(tmp_path / "missing" / "f.exr"),
            ]
        )
        == 2
    )
    one_line_error(capsys, "--exr", "does not exist")
    assert main(["render", "--scene", "no_such_scene", "--size", "8", "--out", str(tmp_path / "f.jpeg2")]) == 2
    one_line_error(capsys, "--out", "no image format")
    assert not png.exists()
    from harness.errors import GridbenchError
    from harness.outputs import write_all

    def fails(path):
        path.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    png.write_text("old frame")
    with pytest.raises(GridbenchError, match="No space left"):
        write_all([(png, lambda p: p.write_text("new frame")), (tmp_path / "f.exr", fails)], "image")
    assert png.read_text() == "old frame" and not (tmp_path / "f.exr").exists()
    _no_temporaries(tmp_path)


def test_render_writes_png_and_exr(tmp_path, capsys):
    png, exr = tmp_path / "f.png", tmp_path / "f.exr"
    assert main(["render", "--scene", "single_triangle", "--size", "8", "--out", str(png), "--exr", str(exr)]) == 0
    assert png.stat().st_size and exr.stat().st_size
    _no_temporaries(tmp_path)


def test_compare_json_run_results_and_report_out_are_checked_first(tmp_path, capsys):
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    assert main(["compare", str(good), str(good), "--json", str(tmp_path / "missing" / "v.json")]) == 2
    one_line_error(capsys, "--json", "does not exist")
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nname = "c"\n[[scenes]]\nname = "single_triangle"\n')
    assert main(["run", str(cfg), "--results", str(a_file)]) == 2
    one_line_error(capsys, "--results", "is a file, not a folder")
    assert main(["report", str(good), "--out", str(a_file)]) == 2
    one_line_error(capsys, "--out", "is a file, not a folder")
    assert main(["baseline", str(good), "--to", str(a_file)]) == 2
    one_line_error(capsys, "--to", "is a file")
    assert a_file.read_text() == "x"
    _no_temporaries(tmp_path)


# -- 5. options are bounded, in the config check and on the command line, before any work ----------

CONFIG = (
    '[run]\nname = "t"\nrepeats = 2\n[grid]\nrho = 5.0\n[render]\nsize = 64\n'
    '[[scenes]]\nname = "buddha"\nscale = 0.01\n'
)


@pytest.mark.parametrize(
    "edit, message",
    [
        (("size = 64", "size = 100000"), r"render\.size = 100000 is too large: a frame needs about 200 B per pixel"),
        (("repeats = 2", "repeats = 100000000000000000000"), r"run\.repeats = 100000000000000000000 is more than 1000"),
        (("repeats = 2", "repeats = 2\nframes = 5000"), r"run\.frames = 5000 is more than 1000"),
        (("rho = 5.0", "rho = inf"), r"grid\.rho must be a finite number, got inf"),
        (("scale = 0.01", "scale = inf"), r"scenes\[0\]\.scale must be a finite number, got inf"),
        (("scale = 0.01", "scale = 1e6"), r"scenes\[0\]\.scale = 1e\+06 \(buddha\) gives 1,090,000,000,000 triangles"),
        (
            ("rho = 5.0", "rho = 1e7"),
            r"grid\.rho = 1e\+07 with 10,900 triangles gives about 1.09e\+11 cells, beyond the uint32",
        ),
        (('name = "t"', 'name = "../x"'), r"run\.name = '\.\./x' must be a plain folder name"),
        (("size = 64", "size = 64\nembree_threads = [1, 100000]"), r"render\.embree_threads\[1\] = 100000 threads"),
    ],
)
def test_config_bounds_name_file_key_and_limit(tmp_path, edit, message):
    from harness.config import load_config
    from harness.errors import GridbenchError

    p = tmp_path / "c.toml"
    p.write_text(CONFIG.replace(*edit))
    with pytest.raises(GridbenchError, match=message) as e:
        load_config(p)
    assert str(e.value).startswith(str(p))


def test_config_that_is_not_utf8_is_named(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_bytes(CONFIG.encode() + b"# caf\xe9\n")
    assert main(["run", str(p), "--results", str(tmp_path / "r")]) == 2
    one_line_error(capsys, str(p), "line 11: not UTF-8")


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["render", "--scene", "single_triangle", "--size", "100000", "--out", "{tmp}/f.png"],
            "--size = 100000 is too large",
        ),
        (
            ["build", "--scene", "single_triangle", "--repeat", str(10**20)],
            "--repeat = 100000000000000000000 is more than 1000",
        ),
        (["build", "--scene", "single_triangle", "--rho", "inf"], "--rho must be a finite number, got inf"),
        (["build", "--scene", "single_triangle", "--rho", "nan"], "--rho must be a finite number, got nan"),
        (
            ["render", "--scene", "lucy", "--scale", "5", "--size", "8", "--out", "{tmp}/f.png"],
            "scene lucy: scale 5 gives 140,300,000 triangles",
        ),
    ],
)
def test_command_line_bounds_fail_before_the_work(tmp_path, capsys, monkeypatch, argv, message):
    from harness import limits

    monkeypatch.setattr(
        limits, "memory_bytes", lambda: 16 * 2**30
    )  # the bounds of a 16 GiB machine, whatever this one has
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    one_line_error(capsys, message)
    assert not list(tmp_path.iterdir())


# -- 2. coordinates float32 cannot trace: measured limits, refused or traced in float64, never silent --


def _sphere_file(tmp_path, name, scale=1.0, offset=0.0):
    import numpy as np
    import trimesh

    from harness.scenes.hardcases import sphere_part

    v, f = sphere_part()
    path = tmp_path / f"{name}.ply"
    trimesh.Trimesh(np.asarray(v, np.float64) * scale + offset, f, process=False).export(str(path))  # binary PLY
    return path


def test_float32_limits_match_the_measurement(device):
    """The limits in harness.trace.precision sit inside the range where the float32 tests hit every
    aimed ray, and the measured loss lies beyond them (rerun `python -m harness precision`)."""
    from harness.trace import precision, precision_study

    inside = precision_study.measure_case(device, precision.FLOAT32_MAX_COORD / 3, 0.0)  # rays start at 3 r
    assert inside == {"mt": 64, "watertight": 64, "mt64": 64}
    beyond = precision_study.measure_case(device, 2e14, 0.0)  # coordinates 6e14: the first measured loss
    assert beyond["mt"] < 64 and beyond["watertight"] < 64 and beyond["mt64"] == 64
    tiny = precision_study.measure_case(device, precision.FLOAT32_MIN_EXTENT / 2, 0.0)
    assert tiny == {"mt": 64, "watertight": 64, "mt64": 64}
    assert precision_study.measure_case(device, 5e-19, 0.0)["mt"] == 0


def test_render_beyond_float32_switches_to_mt64_and_says_so(tmp_path, capsys):
    big = _sphere_file(tmp_path, "big", scale=1e15)
    png = tmp_path / "big.png"
    assert main(["render", "--scene", str(big), "--size", "16", "--out", str(png)]) == 0
    cap = capsys.readouterr()
    assert "beyond 1e+14 the float32 mt test overflows" in cap.err and "tracing with mt64 instead" in cap.err
    assert "mt64/dda" in cap.out
    from harness.trace.images import read_image

    px, _ = read_image(png)
    assert px.reshape(-1, px.shape[-1]).max() > 0  # not a blank frame
    assert main(["render", "--scene", str(big), "--size", "16", "--intersect", "watertight", "--out", str(png)]) == 2
    one_line_error(capsys, "beyond 1e+14 the float32 watertight test", "use --intersect mt64")


def test_trace_beyond_float32_hits_every_aimed_ray(tmp_path, capsys):
    import numpy as np

    from harness.scenes.hardcases import sphere_part
    from harness.trace.precision_study import aimed_rays

    v, f = sphere_part()
    big = _sphere_file(tmp_path, "big", scale=1e15)
    o, d = aimed_rays(np.asarray(v, np.float64) * 1e15, np.asarray(f), np.zeros(3), 2e15)
    np.savez(tmp_path / "rays.npz", origins=o, directions=d)
    assert (
        main(["trace", "--scene", str(big), "--rays", str(tmp_path / "rays.npz"), "--out", str(tmp_path / "h.npz")])
        == 0
    )
    assert "tracing with mt64" in capsys.readouterr().err
    assert (np.load(tmp_path / "h.npz")["prim"] >= 0).all()
    # a float32 test through the library is refused, not wrong
    from harness.errors import GridbenchError
    from harness.options import TraceOptions
    from harness.scenes import load_scene
    from harness.trace.tracer import GridTracer

    with pytest.raises(GridbenchError, match="float32 mt test overflows"):
        GridTracer(None, load_scene(str(big)).mesh, None, TraceOptions("mt"))


def test_models_float32_cannot_hold_are_refused_at_load(tmp_path, capsys):
    import numpy as np

    from harness.errors import GridbenchError
    from harness.scenes.hardcases import sphere_part
    from harness.scenes.mesh import Mesh

    v, f = sphere_part()
    v = np.asarray(v, np.float64)
    with pytest.raises(GridbenchError, match=r"collapses to the single float32 point .* extent 2"):
        Mesh.checked("far", v + 1e8, f)  # distinct in float64, one point in float32
    far = _sphere_file(tmp_path, "far", offset=1e8)  # the PLY itself holds float32: one point already
    assert main(["build", "--scene", str(far)]) == 2
    one_line_error(capsys, "every vertex is the same point", "zero-size bounding box")
    off = _sphere_file(tmp_path, "off", offset=3e6)  # ratio 1.5e6: beyond the measured 1e6
    assert (
        main(["render", "--scene", str(off), "--size", "8", "--intersect", "mt64", "--out", str(tmp_path / "o.png")])
        == 2
    )
    one_line_error(capsys, "beyond 1e+06 float32 vertices lose the shape")
    Mesh.checked("near", v + 1e6, f)  # accepted, with a warning: some corners merge
    assert "48 of 4800 triangles lose a corner in float32" in capsys.readouterr().err


# -- 6. mesh files trimesh would take in silence; run names that would escape results/ -------------

VERTS = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
PLY_HEAD = (
    "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n"
)


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("zero.obj", VERTS + "f 1 2 3\nf 0 1 2\n", "line 6: face index 0: OBJ indices start at 1"),
        ("float.obj", VERTS + "f 1 2 3\nf 1.5 2 4\n", "line 6: face index '1.5' is not an integer"),
        ("count.ply", PLY_HEAD + "255 1 2 3\n", "line 14: face declares 255 indices but lists 3"),
        ("float.ply", PLY_HEAD + "3 1.7 2 3\n", "line 14: face index '1.7' is not an integer"),
        ("broken.gltf", '{"asset": {"version": "2.0"}, "meshes": [', "line 1: not valid glTF JSON"),
        (
            "nobuffer.gltf",
            '{"asset": {"version": "2.0"}, "buffers": [{"byteLength": 36, "uri": "data.bin"}]}',
            "buffers[0].uri 'data.bin'",
        ),
        (
            "cut.stl",
            b"\0" * 80 + (100).to_bytes(4, "little") + b"\1" * 1000,
            "header says 100 triangles (5084 bytes) but the file has 1084",
        ),
    ],
)
def test_mesh_files_trimesh_would_misread_are_named(tmp_path, capsys, name, text, message):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert main(["build", "--scene", str(path)]) == 2
    one_line_error(capsys, str(path), message)


def test_dropped_faces_are_reported(tmp_path, capsys):
    from harness.scenes import load_scene

    path = tmp_path / "two.obj"
    path.write_text(VERTS + "f 1 2 3\nf 1 2\nf 2 3 4\n")
    assert load_scene(str(path)).mesh.n_triangles == 2
    assert "1 face(s) with fewer than 3 corners dropped (first at line 6)" in capsys.readouterr().err


def test_a_run_name_cannot_leave_results(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nname = "../x"\n[[scenes]]\nname = "single_triangle"\n')
    assert main(["run", str(cfg), "--results", str(tmp_path / "r")]) == 2
    one_line_error(capsys, "run.name = '../x' must be a plain folder name")


# -- beyond the issue -----------------------------------------------------------------------------


def test_more_bad_inputs_are_named(tmp_path, capsys):
    path = tmp_path / "neg.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -10 1 2\n")
    assert main(["build", "--scene", str(path)]) == 2
    one_line_error(capsys, "line 4: face index -10 counts back past the 3 vertices")
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    assert main(["compare", str(good), str(good), "--effect", "-1"]) == 2
    one_line_error(capsys, "--effect must be a finite share")
    assert main(["compare", str(good), str(good), "--alpha", "nan"]) == 2
    one_line_error(capsys, "--alpha must lie in (0, 1)")
    bad_meta = run_folder(tmp_path, "meta", HEADER + GOOD_ROWS)
    (bad_meta / "meta.json").write_text("{bad")
    assert main(["compare", str(good), str(bad_meta)]) == 2
    one_line_error(capsys, "meta.json: not valid JSON")
