"""What a run holds at once: grids spilled to disk and mapped back, cached meshes mapped from the
file, and every build's grid handed to `keep` as its build ends."""

import numpy as np

from harness.experiments.spill import drop_scene, spill_dir, spilled
from harness.grids.layouts import layout_of
from harness.grids.resolution import grid_geometry
from harness.scenes import cache as sc
from tests.conftest import random_soup


def _reference_grid(layout: str, seed: int = 3, n: int = 200):
    mesh = random_soup(seed, n, 0.1)
    geom = grid_geometry(mesh.vertices, mesh.n_triangles, 5.0)
    return layout_of(layout).reference(geom, mesh.triangle_vertices(), "exact", "increasing")


def test_a_spilled_grid_is_the_same_grid_mapped_from_disk(tmp_path):
    for layout in ("compressed", "rank"):
        grid = _reference_grid(layout)
        back = spilled(grid, spill_dir(tmp_path, "soup"), min_bytes=64)
        assert isinstance(back.L, np.memmap) and not isinstance(
            spilled(grid, tmp_path, len(grid.L) * 4 + 1).L, np.memmap
        )
        assert type(back) is type(grid) and back.geometry == grid.geometry
        for name, value in vars(grid).items():
            if isinstance(value, np.ndarray):
                assert np.array_equal(getattr(back, name), value), name
        assert layout_of(back).memory(back) == layout_of(grid).memory(grid)
        assert back.cell_lists().equals(grid.cell_lists())
    assert any(spill_dir(tmp_path, "soup").iterdir())
    drop_scene(tmp_path, "soup")
    assert not (tmp_path / "spill").exists()  # the scene's files and the emptied root are gone


def test_a_cached_mesh_is_mapped_from_its_file(tmp_path):
    rng = np.random.default_rng(5)
    verts = rng.random((300, 3)).astype(np.float32)
    faces = rng.integers(0, 300, (500, 3)).astype(np.uint32)
    path = tmp_path / "m.npz"
    sc.store(path, verts, faces, {"name": "m"})
    v, f, meta = sc.load_cached(path)
    assert isinstance(v, np.memmap) and isinstance(f, np.memmap) and meta == {"name": "m"}
    assert v.dtype == np.float32 and f.dtype == np.uint32
    assert np.array_equal(v, verts) and np.array_equal(f, faces)
    assert not v.flags.writeable  # a mesh is never written: a write would be an error, not lost
    np.savez_compressed(path, vertices=verts, faces=faces, meta=np.array('{"name": "z"}'))
    v, f, meta = sc.load_cached(path)  # a compressed file is read, not mapped
    assert np.array_equal(v, verts) and np.array_equal(f, faces) and meta == {"name": "z"}
    path.write_bytes(path.read_bytes()[:100])
    assert sc.load_cached(path) is None  # truncated: a miss


def test_every_build_is_handed_to_keep_as_it_ends(device):
    from harness.grids.summary import summarize_build

    mesh = random_soup(4, 3000, 0.05)
    layouts = ("compressed", "compact", "rank")
    seen = []

    def keep(layout, grid):
        seen.append(layout)
        return ("kept", layout, grid.nl)

    plain, _ = summarize_build(device, mesh, layouts, repeats=1, cpu_reference=False)
    summary, grids = summarize_build(device, mesh, layouts, repeats=1, cpu_reference=False, keep=keep)
    assert seen == list(layouts)
    assert grids == {lay: ("kept", lay, plain["references"]) for lay in layouts}
    assert summary["memory"] == plain["memory"] and summary["nh"] == plain["nh"]


def test_released_pages_read_back_the_same_bytes(tmp_path):
    from harness.experiments.spill import release_pages

    grid = _reference_grid("compressed")
    back = spilled(grid, tmp_path, min_bytes=64)
    release_pages(back)
    assert np.array_equal(back.L, grid.L) and np.array_equal(back.H, grid.H)
    release_pages(grid)  # arrays in memory: nothing to release, nothing changes
    assert np.array_equal(back.L, grid.L)


def test_figure1_reads_the_kept_compressed_grid_and_builds_no_other_layout(monkeypatch):
    """Figure 1 runs after the render released every grid but the compressed one: it takes that
    grid, and where there is none (a resumed run) it builds the compressed layout alone."""
    from types import SimpleNamespace

    from harness.config import load_config
    from harness.experiments.frames import grid_of
    from harness.grids import build

    built = []

    def fake_build(device, mesh, layout, **kw):
        built.append(layout)
        return SimpleNamespace(grid=("built", layout))

    monkeypatch.setattr(build, "build_grid", fake_build)
    cfg = load_config("configs/smoke.toml")
    scene = SimpleNamespace(name="lucy", mesh=None)
    kept = ("kept", "compressed")
    ctx = SimpleNamespace(config=cfg, device=None, grids={"lucy": {"compressed": kept}})
    assert grid_of(ctx, scene, "compressed") is kept and built == []
    ctx.grids = {}
    assert grid_of(ctx, scene, "compressed") == ("built", "compressed") and built == ["compressed"]
    assert ctx.grids == {"lucy": {"compressed": ("built", "compressed")}}


def test_a_spilled_grid_is_uploaded_in_chunks_word_for_word(device, tmp_path, monkeypatch):
    """`word_buffer` copies a mapped array a chunk at a time (its pages dropped after each): the
    device holds every layout array exactly as the one-shot upload did, int32 and uint32 alike."""
    from harness.trace import tracer

    monkeypatch.setattr(tracer, "GRID_CHUNK_WORDS", 5)  # short last chunks
    for layout in ("compressed", "rank", "uncompressed"):
        grid = spilled(_reference_grid(layout), spill_dir(tmp_path, layout), min_bytes=64)
        for a in (*layout_of(grid).device_arrays(grid), grid.L):
            words = np.ascontiguousarray(a, np.uint32).reshape(-1)
            buf = tracer.word_buffer(device, a)
            assert np.array_equal(device.read(buf, len(words), np.uint32), words), layout
    assert tracer.word_buffer(device, np.zeros(0, np.uint32)).size == 4  # a bound dummy word


def test_a_timed_build_holds_one_grid_at_a_time(device, monkeypatch):
    """Each repeat is checked against the first build's digest, not the first grid: a scan's grid
    is never held twice, beside the one being built, on the way to the timed repeats."""
    import weakref

    from harness.grids import timing

    real, alive, built = timing.build_grid, [], []

    def tracked(*args, **kw):
        alive.append(sum(ref() is not None for ref in built))
        out = real(*args, **kw)
        built.append(weakref.ref(out.grid))
        return out

    monkeypatch.setattr(timing, "build_grid", tracked)
    mesh = random_soup(6, 2000, 0.05)
    for layout in ("uncompressed", "compressed"):
        device.needs_warmup(("build", layout, ()))  # as if warmed: the repeats alone
        tb = timing.timed_build(device, mesh, layout, 3)
        assert len(tb.stage_runs) == 3
        assert alive[-3:] == [0, 0, 0]  # no earlier grid alive while the next was built
        del tb


def test_the_render_groups_its_variants_by_layout():
    from harness.experiments.frames import by_layout

    todo = [("c", "compressed", 0), ("u", "uncompressed", 0), ("r", "rank", 0), ("c2", "compressed", 1)]
    todo += [("r2", "rank", 1), ("c3", "compressed", 2)]
    assert [v for v, _, _ in by_layout(todo)] == ["c", "c2", "c3", "u", "r", "r2"]


def test_the_triangle_upload_drops_the_mapped_mesh_after_each_chunk(device, tmp_path, monkeypatch):
    from harness.experiments import spill
    from harness.scenes.mesh import Mesh
    from harness.trace import tracer

    soup = random_soup(8, 1000, 0.05)
    path = tmp_path / "m.npz"
    sc.store(path, soup.vertices, soup.faces, {})
    v, f, _ = sc.load_cached(path)
    mesh = Mesh("m", v, f)
    monkeypatch.setattr(tracer, "TRIANGLE_CHUNK", 300)
    for form, expect in (("flat", tracer.flat_triangles(soup)), ("indexed", tracer.indexed_triangles(soup))):
        dropped: list = []
        monkeypatch.setattr(spill, "release_pages", dropped.append)
        buf = tracer.triangle_buffer(device, mesh, form)
        assert np.array_equal(device.read(buf, len(expect), np.float32).view(np.uint32), expect.view(np.uint32))
        assert len(dropped) >= 4 and all(d is mesh for d in dropped), form  # 1000 triangles, 300 a chunk


def test_triangles_in_a_form_the_next_variants_do_not_read_are_dropped():
    """frames.forms_ahead: the paper's walk on indexed triangles, the slice walks on flat ones; a
    form is kept only while the rest of the layout, or the layout traced next, reads it."""
    from harness.experiments.frames import by_layout, forms_ahead
    from harness.options import TraceOptions

    i, f = TraceOptions(triangles="indexed"), TraceOptions(traversal="slices", packet=8)
    todo = by_layout([("c+i", "compressed", i), ("u+i", "uncompressed", i), ("c+s", "compressed", f)])
    todo += [("r+i", "rank", i), ("r+s", "rank", f)]
    assert [v for v, _, _ in todo] == ["c+i", "c+s", "u+i", "r+i", "r+s"]
    ahead = [forms_ahead(todo, k) for k in range(len(todo))]
    assert ahead == [{"tris_flat"}, {"tris_indexed"}, {"tris_indexed", "tris_flat"}, {"tris_flat"}, set()]
