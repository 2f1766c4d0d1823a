"""Reliability: an output never destroys an input or a non-file, a run's results have sound keys,
history and configs that do not parse are named, and environments that refuse writes are clear
errors (issue 26). Each case is one line naming the file or field, exit 2, the input untouched."""

import os

import numpy as np
import pytest

from harness.cli import main
from tests.test_bad_inputs import GOOD_ROWS, HEADER, one_line_error, run_folder

# -- outputs never destroy inputs -------------------------------------------------------------


def _rays(tmp_path):
    rays = tmp_path / "S.npz"
    rays.write_bytes(b"the caller's rays")
    return rays


def _trace(rays, out):
    return main(["trace", "--scene", "single_triangle", "--rays", str(rays), "--out", str(out)])


def test_trace_refuses_to_write_its_rays(tmp_path, capsys):
    rays = _rays(tmp_path)
    assert _trace(rays, rays) == 2
    one_line_error(capsys, "--out", "same file as --rays")
    os.link(rays, tmp_path / "hard.npz")
    assert _trace(rays, tmp_path / "hard.npz") == 2  # another name, the same inode
    one_line_error(capsys, "same file as --rays")
    (tmp_path / "link.npz").symlink_to(rays)
    assert _trace(tmp_path / "link.npz", rays) == 2
    one_line_error(capsys, "same file as --rays")
    assert rays.read_bytes() == b"the caller's rays"


def test_build_scene_and_render_refuse_to_write_their_mesh(tmp_path, capsys):
    mesh = tmp_path / "m.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = mesh.read_text()
    assert main(["build", "--scene", str(mesh), "--export", str(mesh), "--repeat", "1"]) == 2
    one_line_error(capsys, "--export", "same file as --scene")
    assert main(["scene", str(mesh), "--export", str(mesh)]) == 2
    one_line_error(capsys, "--export", "same file as scene")
    png = tmp_path / "m.png"
    os.link(mesh, png)
    assert main(["render", "--scene", str(mesh), "--size", "8", "--out", str(png)]) == 2
    one_line_error(capsys, "--out", "same file as --scene")
    assert mesh.read_text() == text


@pytest.mark.parametrize("kind", ["character device", "fifo"])
def test_an_output_that_is_not_a_regular_file_is_refused(tmp_path, capsys, kind):
    if kind == "fifo":
        target = tmp_path / "pipe.npz"
        os.mkfifo(target)
    else:
        target = tmp_path / "null.npz"
        os.symlink("/dev/null", target)  # a name with the right suffix for a device node
    assert _trace(_rays(tmp_path), target) == 2
    one_line_error(capsys, "--out", "not a regular file")
    assert main(["build", "--scene", "single_triangle", "--export", str(target)]) == 2
    one_line_error(capsys, "--export", "not a regular file")
    from harness.errors import GridbenchError
    from harness.outputs import atomic_write

    with pytest.raises(GridbenchError, match="not a regular file"):  # the writes check it again
        atomic_write(target, lambda p: p.write_text("x"), "hits")
    assert not target.is_file()


def test_compare_json_may_not_be_a_runs_file(tmp_path, capsys):
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    before = (good / "results.csv").read_bytes()
    assert main(["compare", str(good), str(good), "--json", str(good / "results.csv")]) == 2
    one_line_error(capsys, "--json", "same file as")
    assert (good / "results.csv").read_bytes() == before


def test_baseline_to_may_not_hold_the_run_or_other_files(tmp_path, capsys):
    good = run_folder(tmp_path / "results", "good", HEADER + GOOD_ROWS)
    assert main(["baseline", str(good), "--to", str(good)]) == 2
    one_line_error(capsys, "--to", "holds the run")
    assert main(["baseline", str(good), "--to", str(tmp_path / "results")]) == 2
    one_line_error(capsys, "--to", "holds the run")
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    assert main(["baseline", str(good), "--to", str(other)]) == 2
    one_line_error(capsys, "--to", "not a baseline folder", "notes.txt")
    assert (good / "results.csv").exists() and (other / "notes.txt").read_text() == "keep"
    assert main(["baseline", str(good), "--to", str(tmp_path / "base")]) == 0
    assert main(["baseline", str(good), "--to", str(tmp_path / "base")]) == 0  # a baseline replaces itself


def test_baseline_write_failure_is_named_and_keeps_the_old_baseline(tmp_path, capsys, monkeypatch):
    good = run_folder(tmp_path, "good", HEADER + GOOD_ROWS)
    base = tmp_path / "base"
    assert main(["baseline", str(good), "--to", str(base)]) == 0
    import shutil

    def full(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(shutil, "copyfile", full)
    assert main(["baseline", str(good), "--to", str(base)]) == 2
    one_line_error(capsys, "--to", "Read-only file system")
    assert sorted(p.name for p in base.iterdir()) == ["meta.json", "results.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base", "good"]


# -- one reader of a run: sound keys, one run's rows, a testbed -------------------------------

READERS = {
    "compare": lambda run, tmp: ["compare", str(run), str(run)],
    "report": lambda run, tmp: ["report", str(run), "--out", str(tmp / "rep")],
    "baseline": lambda run, tmp: ["baseline", str(run), "--to", str(tmp / "base")],
    "history": lambda run, tmp: ["history", "append", str(run), "--file", str(tmp / "h.jsonl")],
}


def _finished(root, name, rows):
    from harness.results import new_run, row

    run = new_run(name, root)
    run.write_part("build", "lucy", [row("build", "lucy", "compressed", *r) for r in rows])
    return run.finish({"run_id": run.run_id, "testbed": {"cpu": "test"}, "config_hash": name})


@pytest.mark.parametrize("command", sorted(READERS))
def test_every_reader_refuses_duplicated_rows(tmp_path, capsys, command):
    doubled = run_folder(tmp_path, "doubled", HEADER + GOOD_ROWS + GOOD_ROWS)
    assert main(READERS[command](doubled, tmp_path)) == 2
    one_line_error(capsys, "doubled/results.csv", "duplicated row", "build/lucy/compressed/references repeat 0")


@pytest.mark.parametrize("command", sorted(READERS))
def test_every_reader_refuses_rows_appended_after_the_run(tmp_path, capsys, command):
    a = _finished(tmp_path / "a", "one", [("references", 1000, "count"), ("build_total_s", 0.02, "s")])
    b = _finished(tmp_path / "b", "two", [("references", 9, "count"), ("build_total_s", 0.02, "s", 1)])
    extra = (b / "results.csv").read_text().split("\n", 1)[1]  # b's rows, without the header
    with open(a / "results.csv", "a") as f:
        f.write(extra)
    assert main(READERS[command](a, tmp_path)) == 2
    one_line_error(capsys, "results.csv: changed after the run finished")


@pytest.mark.parametrize("command", sorted(READERS))
@pytest.mark.parametrize(
    "case, message",
    [
        ("header only", "results.csv: no rows, only the header"),
        ("empty meta", "meta.json: not valid JSON"),
        ("meta {}", "meta.json: no testbed"),
        ("meta without testbed", "meta.json: no testbed"),
    ],
)
def test_every_reader_refuses_an_empty_run_or_meta(tmp_path, capsys, command, case, message):
    run = run_folder(tmp_path, "r", HEADER if case == "header only" else HEADER + GOOD_ROWS)
    meta = {"empty meta": "", "meta {}": "{}", "meta without testbed": '{"run_id": "r", "versions": {}}'}
    if case in meta:
        (run / "meta.json").write_text(meta[case])
    assert main(READERS[command](run, tmp_path)) == 2
    one_line_error(capsys, message)


def test_finish_refuses_parts_with_the_same_keys(tmp_path):
    from harness.errors import GridbenchError
    from harness.results import new_run, row

    run = new_run("x", tmp_path)
    rows = [row("build", "lucy", "compressed", "references", 1, "count")]
    run.write_part("build", "lucy", rows)
    run.write_part("build", "lucy2", rows)  # a part whose rows name another scene's keys
    with pytest.raises(GridbenchError, match="duplicated row"):
        run.finish({"testbed": {"cpu": "test"}})
    assert run.dir.is_dir()


# -- history lines that do not parse are named ----------------------------------------------


def _history(tmp_path):
    """A run under results/ with one good history entry beside it."""
    run = _finished(tmp_path / "results", "one", [("references", 1000, "count")])
    assert main(["history", "append", str(run)]) == 0
    return run, tmp_path / "results" / "history.jsonl"


@pytest.mark.parametrize(
    "damage, message",
    [
        ("garbage\n", "line 2: not a history entry: not valid JSON"),
        ('{"run_id": "x", "metr', "line 2: not a history entry: a torn last line (an interrupted append)"),
        ("[1, 2]\n", "line 2: not a history entry: a JSON list"),
        ('{"run_id": "x"}\n', "line 2: not a history entry: no finished"),
    ],
)
@pytest.mark.parametrize("command", ["show", "append", "report"])
def test_history_lines_that_do_not_parse_are_named(tmp_path, capsys, damage, message, command):
    run, history = _history(tmp_path)
    with open(history, "a") as f:
        f.write(damage)
    before = history.read_bytes()
    args = {
        "show": ["history", "show", "--file", str(history)],
        "append": ["history", "append", str(run)],
        "report": ["report", str(run), "--out", str(tmp_path / "rep")],
    }[command]
    capsys.readouterr()
    assert main(args) == 2
    one_line_error(capsys, str(history), message)
    assert history.read_bytes() == before  # nothing glued onto a torn line


# -- config values kept in silence or refused late --------------------------------------------

SCENE = '[[scenes]]\nname = "single_triangle"\n'
F5_OFF = "[experiments]\nfigure5 = false\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (SCENE + 'effects = ["ao:4", "ao:8"]\n' + F5_OFF, "scenes[0].effects: effect 'ao:8': ao is already given"),
        (SCENE + 'effects = ["shadows", "shadows"]\n' + F5_OFF, "scenes[0].effects[1] = 'shadows' is listed twice"),
        (SCENE + "[figure5]\nscales = []\n", "figure5.scales = [] gives Figure 5 no sweep points"),
        (SCENE + "seed = -1\n" + F5_OFF, "scenes[0].seed must be an integer from 0 to 4294967295, got -1"),
        (SCENE + "seed = 9223372036854775807\n" + F5_OFF, "scenes[0].seed must be an integer from 0"),
        (SCENE + '[render]\nlayouts = ["compressed", "compressed"]\n' + F5_OFF, "render.layouts[1] = 'compressed' is "),
        (SCENE + "[render]\nembree_threads = [2, 2]\n" + F5_OFF, "render.embree_threads[1] = 2 is listed twice"),
        (SCENE + "[figure5]\nscales = [0.5, 0.5]\n", "figure5.scales[1] = 0.5 is listed twice"),
        (SCENE + '[accuracy]\noverlaps = ["exact", "exact"]\n' + F5_OFF, "accuracy.overlaps[1] = 'exact' is listed"),
        (SCENE + "[figure5]\nrepeats = 9223372036854775807\n", "figure5.repeats = 9223372036854775807 is more"),
        (SCENE + "[render]\nsize = -5\n" + F5_OFF, "render.size must be positive, got -5"),
        (SCENE + "[render]\nlayouts = []\n" + F5_OFF, "render.layouts = [] names nothing to measure"),
        (SCENE + "[accuracy]\ntraversals = []\n" + F5_OFF, "accuracy.traversals = [] names nothing"),
        ('[[scenes]]\nname = "buddha"\nscale = 0.0001\n' + F5_OFF, "scenes[0].scale = 0.0001 (buddha): scale"),
        (SCENE + '[figure5]\nscene = "thai_statue"\nscales = [0.00001]\n', "figure5.scales[0] = 1e-05 (thai_statue)"),
    ],
)
def test_config_values_are_checked_before_the_run(tmp_path, capsys, text, message):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nname = "c"\n' + text)
    assert main(["run", str(cfg), "--results", str(tmp_path / "r")]) == 2
    one_line_error(capsys, "c.toml", message)
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())  # nothing started


def test_the_command_line_checks_effects_and_seeds_too(tmp_path, capsys):
    out = str(tmp_path / "f.png")
    assert main(["render", "--scene", "single_triangle", "--size", "8", "--effects", "ao:4,ao:8", "--out", out]) == 2
    one_line_error(capsys, "effect 'ao:8': ao is already given")
    assert main(["scene", "watertight_sphere", "--seed", "-1", "--export", str(tmp_path / "s.ply")]) == 2
    one_line_error(capsys, "seed must be an integer from 0")


def test_resume_needs_a_run_id_and_its_started_record(tmp_path, capsys):
    from harness.results import new_run

    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nname = "c"\n' + SCENE + F5_OFF)
    results = tmp_path / "r"
    for bad in ("", " ", "../x", "."):
        assert main(["run", str(cfg), "--results", str(results), "--resume", bad]) == 2
        one_line_error(capsys, "--resume", "not a run id")
    run = new_run("c", results)
    assert main(["run", str(cfg), "--results", str(results), "--resume", run.run_id]) == 2
    one_line_error(capsys, "started.json is missing")
    (run.dir / "started.json").write_text('{"config_ha')
    assert main(["run", str(cfg), "--results", str(results), "--resume", run.run_id]) == 2
    one_line_error(capsys, "started.json: not readable JSON")
    (run.dir / "started.json").write_text("[1]")
    assert main(["run", str(cfg), "--results", str(results), "--resume", run.run_id]) == 2
    one_line_error(capsys, "was started with another config")
    assert sorted(p.name for p in results.iterdir()) == [run.dir.name]  # no new run started


# -- an environment that refuses writes ----------------------------------------------------------


def test_a_scene_cache_that_is_a_file_or_refuses_writes_is_named(tmp_path, capsys, monkeypatch):
    a_file = tmp_path / "cache"
    a_file.write_text("x")
    monkeypatch.setenv("GRIDBENCH_CACHE", str(a_file))
    assert main(["scene", "buddha", "--scale", "0.002", "--export", str(tmp_path / "b.ply")]) == 2
    one_line_error(capsys, f"GRIDBENCH_CACHE={a_file}: is a file")
    monkeypatch.setenv("GRIDBENCH_CACHE", str(a_file / "sub"))  # under a file: no folder can be made
    assert main(["scene", "buddha", "--scale", "0.002", "--export", str(tmp_path / "b.ply")]) == 2
    one_line_error(capsys, "cannot write the scene cache: Not a directory")
    import tempfile

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setenv("GRIDBENCH_CACHE", str(tmp_path / "ro"))
    monkeypatch.setattr(tempfile, "mkstemp", read_only)  # root ignores permission bits; a read-only mount
    assert main(["scene", "buddha", "--scale", "0.002", "--export", str(tmp_path / "b.ply")]) == 2
    one_line_error(capsys, "GRIDBENCH_CACHE=", "cannot write the scene cache: Read-only file system")
    assert not (tmp_path / "b.ply").exists()


def test_a_full_disk_at_the_cache_write_is_named(tmp_path, monkeypatch):
    import numpy as np

    from harness.errors import GridbenchError
    from harness.scenes import cache as sc

    monkeypatch.setenv("GRIDBENCH_CACHE", str(tmp_path))

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np.lib.format, "write_array", full)  # the member writes of cache.write_aligned_npz
    with pytest.raises(GridbenchError, match=r"cannot write x\.npz: No space left on device"):
        sc.store(tmp_path / "x.npz", np.zeros((3, 3)), np.zeros((1, 3)), {})
    assert list(tmp_path.iterdir()) == []


def test_an_image_write_on_a_full_disk_says_why(tmp_path, capsys, monkeypatch):
    """OpenImageIO fails a write to a full disk with no message; the error gives the errno text."""
    import numpy as np
    import OpenImageIO as oiio

    from harness.trace import images

    class FullDisk:  # what OpenImageIO does on a full disk: open succeeds, the write fails, no error text
        def open(self, *args):
            return True

        def write_image(self, *args):
            return False

        def close(self):
            return True

    def no_space(fd, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(oiio.ImageOutput, "create", lambda *a: FullDisk())
    monkeypatch.setattr(images.os, "write", no_space)
    from harness.errors import GridbenchError

    with pytest.raises(GridbenchError, match=r"image .*f\.exr: cannot write: No space left on device"):
        images.write_exr(tmp_path / "f.exr", np.zeros((4, 4)), np.zeros((4, 4)))
    assert list(tmp_path.iterdir()) == []


def test_random_bytes_named_obj_are_not_a_valid_obj(tmp_path, capsys):
    import numpy as np

    path = tmp_path / "noise.obj"
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    assert main(["build", "--scene", str(path)]) == 2
    one_line_error(capsys, str(path), "binary data, not text: not a valid OBJ file")


# -- blow-ups: a build refuses references it cannot hold, before L -------------------------------


def _spanning(path, n):
    """n triangles that each span the box: with --overlap bbox every one is in every cell."""
    import numpy as np

    base = np.array([[0, 0, 0], [1, 1, 0], [0, 1, 1]], float)
    v = (base[None] + 0.01 * np.random.default_rng(0).random((n, 3, 3))).reshape(-1, 3)
    path.write_text(
        "".join(f"v {a:.6f} {b:.6f} {c:.6f}\n" for a, b, c in v)
        + "".join(f"f {3 * i + 1} {3 * i + 2} {3 * i + 3}\n" for i in range(n))
    )
    return path


@pytest.mark.parametrize("layout", ["compressed", "uncompressed", "two_level"])
def test_a_build_past_memory_is_refused_before_l_naming_count_and_bound(tmp_path, capsys, monkeypatch, layout):
    from harness import limits

    mesh = _spanning(tmp_path / "span.obj", 100)  # 100 triangles in each of 343 cells: 34,300 references
    monkeypatch.setattr(limits, "memory_bytes", lambda: 500_000)  # room for 17,857 references
    args = ["build", "--scene", str(mesh), "--overlap", "bbox", "--layout", layout, "--repeat", "1"]
    assert main([*args, "--no-cpu-reference"]) == 2
    err = one_line_error(capsys, "span: the grid counts", "triangle references", "at most 17,857 references")
    if layout != "two_level":  # its leaves count their own references
        assert "counts 34,300 triangle references" in err


def test_a_build_past_the_devices_largest_allocation_is_refused(tmp_path, capsys, monkeypatch):
    from harness import limits

    mesh = _spanning(tmp_path / "span.obj", 100)
    monkeypatch.setattr(limits, "device_max_alloc", lambda device: 100_000)  # 25,000 references of L
    assert main(["build", "--scene", str(mesh), "--overlap", "bbox", "--repeat", "1", "--no-cpu-reference"]) == 2
    one_line_error(capsys, "counts 34,300 triangle references", "CL_DEVICE_MAX_MEM_ALLOC_SIZE", "at most 25,000")
    assert main(["build", "--scene", str(mesh), "--repeat", "1", "--no-cpu-reference"]) == 0  # exact: fewer


@pytest.mark.parametrize("data", [b"hello", b"", b"\x93NUMPY"])
def test_a_rays_file_that_is_not_npz_says_so(tmp_path, capsys, data):
    rays = tmp_path / "r.npz"
    rays.write_bytes(data)
    assert _trace(rays, tmp_path / "h.npz") == 2
    err = one_line_error(capsys, str(rays), "not an .npz file")
    assert "pickle" not in err


def test_a_build_whose_boxes_span_the_grid_says_what_it_will_visit(tmp_path, capsys):
    """Stacked copies of one large triangle: every copy's box is the whole grid, which the bbox test
    visits; the exact test walks only the cells near the plane, and does not warn."""
    one = "v 0 0 0\nv 1 0 0.3\nv 0.2 1 1\n"
    n = 500
    faces = "".join(f"f {3 * i + 1} {3 * i + 2} {3 * i + 3}\n" for i in range(n))
    (tmp_path / "stacked.obj").write_text(one * n + faces)
    build = ["build", "--scene", str(tmp_path / "stacked.obj"), "--repeat", "2", "--no-cpu-reference"]
    assert main([*build, "--overlap", "bbox"]) == 0
    err = capsys.readouterr().err
    assert err.count("warning: stacked: the build visits 1,098,500 candidate cells (2,197 per triangle") == 1, err
    assert main(build) == 0
    assert "candidate cells" not in capsys.readouterr().err
    assert main(["build", "--scene", "watertight_sphere", "--repeat", "1", "--no-cpu-reference"]) == 0
    assert "candidate cells" not in capsys.readouterr().err


def test_the_candidate_count_of_a_large_mesh_is_an_even_sample_of_it():
    """Exact up to the sample size; beyond it, every k-th triangle scaled up: exact on stacked
    copies, within a few percent on a random soup."""
    from harness.grids.resolution import grid_geometry
    from harness.limits import candidate_cells
    from tests.conftest import random_soup

    soup = random_soup(3, 6000, 0.2)
    geom = grid_geometry(soup.vertices, soup.n_triangles)
    exact = candidate_cells(soup.vertices, soup.faces, geom)
    tris = soup.triangle_vertices()
    boxes = [np.floor((t - geom.lo) * geom.inv_cell_size).clip(0, np.array(geom.res) - 1) for t in tris]
    assert exact == sum(int(np.prod(b.max(0) - b.min(0) + 1)) for b in boxes)
    assert abs(candidate_cells(soup.vertices, soup.faces, geom, sample=1000) / exact - 1) < 0.05
    stacked = np.tile(soup.faces[:1], (5000, 1))
    one = candidate_cells(soup.vertices, soup.faces[:1], geom)
    assert candidate_cells(soup.vertices, stacked, geom, sample=64) == 5000 * one


def test_history_file_may_not_be_the_runs_file_or_a_fifo(tmp_path, capsys):
    run = _finished(tmp_path / "results", "one", [("references", 1000, "count")])
    before = (run / "results.csv").read_bytes()
    assert main(["history", "append", str(run), "--file", str(run / "results.csv")]) == 2
    one_line_error(capsys, "history file", "same file as the run's")
    assert (run / "results.csv").read_bytes() == before
    os.mkfifo(tmp_path / "h.jsonl")
    assert main(["history", "append", str(run), "--file", str(tmp_path / "h.jsonl")]) == 2  # not a blocked read
    one_line_error(capsys, "history file", "not a regular file")
