"""Scenes: stand-in counts, determinism, cache, hard-case properties, mesh files and their errors."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.scenes import HARD_CASES, SCENES, STANDINS, load_scene, standin_count

pytestmark = pytest.mark.usefixtures("scene_cache")


def _edges(faces: np.ndarray) -> np.ndarray:
    f = faces.astype(np.int64)
    return np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def assert_closed_and_oriented(mesh) -> None:
    """Every undirected edge in exactly two faces, and each directed edge exactly once (consistent winding)."""
    e = _edges(mesh.faces)
    und = np.sort(e, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    assert (counts == 2).all()
    _, dcounts = np.unique(e, axis=0, return_counts=True)
    assert (dcounts == 1).all()
    # outward: positive signed volume
    t = mesh.triangle_vertices().astype(np.float64)
    c = t.mean(axis=(0, 1))
    vol = np.einsum("ij,ij->i", t[:, 0] - c, np.cross(t[:, 1] - c, t[:, 2] - c)).sum() / 6
    assert vol > 0


def test_names():
    assert STANDINS == ("fairy_forest", "conference", "buddha", "thai_statue", "lucy")
    assert set(SCENES) == set(STANDINS) | set(HARD_CASES)


@pytest.mark.parametrize("scale", [0.01, 0.02])
@pytest.mark.parametrize("name", STANDINS)
def test_standin_counts(name, scale):
    s = load_scene(name, scale=scale, cache=False)
    target = standin_count(name, scale)
    assert abs(s.mesh.n_triangles - target) <= 0.005 * target
    assert s.mesh.vertices.dtype == np.float32 and s.mesh.faces.dtype == np.uint32
    assert s.effects == ("diffuse",) and s.description and len(s.light) == 3


def test_paper_counts_at_full_scale():
    from harness.scenes import paper_triangles
    from harness.scenes.primitives import lattice_for

    assert paper_triangles("lucy") == 28_060_000
    for name in ("buddha", "thai_statue", "lucy"):  # statues: the lattice count, without generating
        from harness.scenes.statues import SHAPES

        n = lattice_for(paper_triangles(name), SHAPES[name].dims)
        t = 4 * (n[0] * n[1] + n[1] * n[2] + n[2] * n[0])
        assert abs(t - paper_triangles(name)) <= 0.005 * paper_triangles(name)
    for name in ("fairy_forest", "conference"):
        assert load_scene(name, cache=False).mesh.n_triangles == paper_triangles(name)


@pytest.mark.parametrize("name", STANDINS)
def test_determinism(name):
    a = load_scene(name, scale=0.01, seed=3, cache=False).mesh
    b = load_scene(name, scale=0.01, seed=3, cache=False).mesh
    c = load_scene(name, scale=0.01, seed=4, cache=False).mesh
    assert a.vertices.tobytes() == b.vertices.tobytes() and a.faces.tobytes() == b.faces.tobytes()
    assert a.vertices.tobytes() != c.vertices.tobytes()


def test_cache_reuse(tmp_path):
    first = load_scene("buddha", scale=0.01, seed=1)
    assert not first.from_cache and first.cache_path.is_file()
    assert str(first.cache_path).startswith(str(tmp_path))
    mtime = os.stat(first.cache_path).st_mtime_ns
    time.sleep(0.01)
    second = load_scene("buddha", scale=0.01, seed=1)
    assert second.from_cache and second.generation_seconds is None
    assert os.stat(first.cache_path).st_mtime_ns == mtime
    assert second.mesh.vertices.tobytes() == first.mesh.vertices.tobytes()
    assert np.array_equal(second.mesh.faces, first.mesh.faces)
    other = load_scene("buddha", scale=0.01, seed=2)  # another key, another file
    assert not other.from_cache and other.cache_path != first.cache_path
    assert not list(first.cache_path.parent.glob("*.tmp"))  # atomic writes leave nothing behind
    # mapped in place, each array's data at an aligned file offset (Embree shares aligned faces only)
    assert isinstance(second.mesh.faces.base, np.memmap) or isinstance(second.mesh.faces, np.memmap)
    assert second.mesh.faces.ctypes.data % 64 == 0 and second.mesh.vertices.ctypes.data % 64 == 0
    with np.load(second.cache_path) as z:  # still a plain .npz for numpy
        assert np.array_equal(z["faces"], first.mesh.faces)


def test_an_unaligned_cache_file_is_rewritten_aligned(tmp_path, monkeypatch):
    import json

    from harness.scenes import cache

    v = np.random.default_rng(0).random((101, 3), dtype=np.float32)
    f = np.random.default_rng(1).integers(0, 101, (203, 3)).astype(np.uint32)
    path = tmp_path / "old.npz"
    np.savez(path, vertices=v, faces=f, meta=np.array(json.dumps({"a": 1})))  # the format before alignment
    first = cache.load_cached(path)
    assert first is not None and first[2] == {"a": 1}
    assert all(a.ctypes.data % cache.ALIGN == 0 for a in first[:2])
    assert np.array_equal(first[0], v) and np.array_equal(first[1], f)
    again = cache.load_cached(path)  # rewritten once: now read as it is
    assert again is not None and np.array_equal(again[1], f)
    np.savez(path, vertices=v, faces=f, meta=np.array(json.dumps({"a": 1})))
    monkeypatch.setattr(cache, "store", _refuse)  # a cache that cannot be written: still read
    kept = cache.load_cached(path)
    assert kept is not None and np.array_equal(kept[1], f)


def _refuse(*args):
    from harness.errors import GridbenchError

    raise GridbenchError("scene cache: cannot write: Read-only file system")


def test_corrupt_cache_is_regenerated():
    s = load_scene("fairy_forest", scale=0.01)
    s.cache_path.write_bytes(b"not an npz")
    again = load_scene("fairy_forest", scale=0.01)
    assert not again.from_cache and again.mesh.n_triangles == s.mesh.n_triangles


def test_statues_are_closed_scans():
    m = load_scene("buddha", scale=0.01, cache=False).mesh
    assert_closed_and_oriented(m)
    assert m.n_vertices == m.n_triangles // 2 + 2
    lo, hi = m.bounds
    ext = hi - lo
    assert ext[1] == ext.max()  # tall
    t = m.triangle_vertices().astype(np.float64)
    area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2
    assert np.percentile(area, 95) / np.percentile(area, 5) < 20  # similar areas


def test_gamelike_areas_vary_widely():
    m = load_scene("conference", scale=0.05, cache=False).mesh
    t = m.triangle_vertices().astype(np.float64)
    area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2
    assert area.max() / np.median(area) > 1e4


# --- hard cases -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", HARD_CASES)
def test_hard_cases_small(name):
    s = load_scene(name)
    assert 1 <= s.mesh.n_triangles < 50_000 and s.kind == "hard case"


def test_flat_plane():
    lo, hi = load_scene("flat_plane").mesh.bounds
    ext = hi - lo
    assert (ext == 0).sum() == 1 and ext[1] == 0


def test_single_triangle():
    assert load_scene("single_triangle").mesh.n_triangles == 1


def test_cell_plane_triangles():
    from harness.grids.resolution import grid_geometry

    m = load_scene("cell_plane_triangles").mesh
    geom = grid_geometry(m.vertices, m.n_triangles)
    lo, cs = geom.lo, geom.cell_size
    planes = [lo[a] + np.arange(geom.res[a] + 1, dtype=np.float32) * cs[a] for a in range(3)]
    t = m.triangle_vertices()[2:]  # the first two fix the box
    on = 0
    for tri in t:
        axis = [a for a in range(3) if tri[0, a] == tri[1, a] == tri[2, a]]
        assert len(axis) == 1
        a = axis[0]
        assert np.isin(tri[0, a], planes[a].astype(np.float32))
        for b in range(3):  # corners on cell planes of the other axes too
            assert np.isin(tri[:, b], planes[b].astype(np.float32)).all()
        on += 1
    assert on == 180 and {tuple(np.ptp(tri, axis=0) == 0) for tri in t} == {
        (True, False, False),
        (False, True, False),
        (False, False, True),
    }


def test_needles_slivers():
    t = load_scene("needles_slivers").mesh.triangle_vertices().astype(np.float64)
    e = np.stack([t[:, 1] - t[:, 0], t[:, 2] - t[:, 1], t[:, 0] - t[:, 2]], axis=1)
    longest = np.linalg.norm(e, axis=2).max(axis=1)
    area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    altitude = area2 / longest
    assert (altitude > 0).all()
    assert (longest / altitude > 1e4).all()


def test_zero_area():
    m = load_scene("zero_area").mesh
    t = m.triangle_vertices()  # exact in float32 arithmetic too
    cross = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    zero = (cross == 0).all(axis=1)
    assert zero.sum() == 2 * m.n_triangles // 3
    assert not zero[: m.n_triangles // 3].any()


def test_watertight_sphere():
    assert_closed_and_oriented(load_scene("watertight_sphere").mesh)


def test_offset_and_scaled():
    base = load_scene("watertight_sphere").mesh
    off = load_scene("offset_1e6").mesh
    sc = load_scene("scaled_1e-6").mesh
    for m in (off, sc):
        assert_closed_and_oriented(m)
        assert np.array_equal(m.faces, base.faces)
        assert len(np.unique(m.vertices, axis=0)) == m.n_vertices  # float32 resolves every vertex
    lo, hi = off.bounds
    assert lo.min() >= 1e6 - 1001 and hi.max() <= 1e6 + 1001 and (hi - lo).min() > 1000
    lo, hi = sc.bounds
    assert np.allclose(hi - lo, 2e-6, rtol=1e-3)
    np.testing.assert_allclose(sc.vertices, base.vertices * np.float32(1e-6), rtol=1e-6)


def test_teapot_stadium():
    m = load_scene("teapot_stadium").mesh
    lo, hi = m.bounds
    box = np.prod((hi - lo).astype(np.float64))
    small = np.linalg.norm(m.vertices, axis=1) < 2
    obj = m.vertices[small]
    obj_box = np.prod(np.ptp(obj, axis=0).astype(np.float64))
    assert obj_box / box < 1e-6 and small.sum() > 0.9 * m.n_vertices


# --- mesh files -------------------------------------------------------------------------------


def _tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], np.float64) * [1, 2, 3]
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [1, 4, 2], [3, 1, 4]])
    return v, f


@pytest.mark.parametrize("ext", ["ply", "obj", "stl", "glb"])
def test_load_mesh_files(tmp_path, ext):
    import trimesh

    v, f = _tetra()
    path = tmp_path / f"m.{ext}"
    trimesh.Trimesh(v, f, process=False).export(str(path))
    s = load_scene(str(path))
    assert s.kind == "file" and s.mesh.n_triangles == len(f)
    got = s.mesh.vertices[s.mesh.faces]
    np.testing.assert_allclose(got, v[f].astype(np.float32), rtol=1e-6)  # face order and corners kept
    if ext != "stl":  # STL stores triangle soup: vertex order is per face
        np.testing.assert_allclose(s.mesh.vertices, v, rtol=1e-6)
        assert np.array_equal(s.mesh.faces, f)


def test_normals_kept_when_present(tmp_path):
    import trimesh

    v, f = _tetra()
    n = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    path = tmp_path / "n.ply"
    trimesh.Trimesh(v, f, vertex_normals=n, process=False).export(str(path), include_attributes=True)
    m = load_scene(str(path)).mesh
    assert m.normals is not None
    np.testing.assert_allclose(m.normals, n, atol=1e-6)
    plain = tmp_path / "plain.ply"
    header = (
        f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{x} {y} {z}\n" for x, y, z in v) + "".join(f"3 {a} {b} {c}\n" for a, b, c in f)
    plain.write_text(header + body)
    assert load_scene(str(plain)).mesh.normals is None


def test_bad_files(tmp_path):
    import trimesh

    with pytest.raises(GridbenchError, match=r"missing.ply.*not found"):
        load_scene(str(tmp_path / "missing.ply"))
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\ngarbage\n\x00\x01")
    with pytest.raises(GridbenchError, match=r"bad.ply"):
        load_scene(str(bad))
    bad_glb = tmp_path / "bad.glb"
    bad_glb.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(GridbenchError, match=r"bad.glb"):
        load_scene(str(bad_glb))
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((10, 3))).export(str(cloud))
    with pytest.raises(GridbenchError, match=r"cloud.ply.*(no triangle|not a triangle|no faces)"):
        load_scene(str(cloud))
    empty_obj = tmp_path / "lines.obj"
    empty_obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\n")
    with pytest.raises(GridbenchError, match=r"lines.obj"):
        load_scene(str(empty_obj))


def test_unknown_scene():
    with pytest.raises(GridbenchError, match=r"unknown scene 'nope'.*fairy_forest.*teapot_stadium"):
        load_scene("nope")


# --- cameras and CLI --------------------------------------------------------------------------


def test_statue_cameras_cover_half_the_image():
    embreex = pytest.importorskip("embreex")  # noqa: F841
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    for name in ("buddha", "thai_statue", "lucy"):
        s = load_scene(name, scale=0.01 if name != "buddha" else 0.05)
        es = rtcs.EmbreeScene()
        TriangleMesh(es, s.mesh.vertices, s.mesh.faces)
        o, d = s.camera.primary_rays(96, 96)
        hit = es.run(o, d) >= 0
        assert hit.mean() >= 0.5, (name, hit.mean())


def test_cli_list_and_export(tmp_path, capsys):
    from harness.cli import main

    assert main(["scenes", "--scale", "0.01", "--no-generate"]) == 0
    out = capsys.readouterr().out
    for name in SCENES:
        assert name in out
    ply = tmp_path / "ff.ply"
    assert main(["scene", "fairy_forest", "--scale", "0.01", "--export", str(ply)]) == 0
    back = load_scene(str(ply)).mesh
    assert back.n_triangles == standin_count("fairy_forest", 0.01)
    assert main(["scene", "nope", "--export", str(ply)]) == 2


def test_small_scales_that_the_fixed_parts_exceed_are_named():
    """A game-like stand-in has fixed parts (walls, a fairy, tables): a scale whose triangle count they
    alone exceed is a clear error naming the scene, not a numpy traceback; the scales around work."""
    for name, scale in (("fairy_forest", 0.006), ("conference", 0.008)):
        with pytest.raises(GridbenchError, match=f"scene {name}: scale {scale:g}: .*fixed parts.*larger scale"):
            load_scene(name, scale=scale, cache=False)
    assert load_scene("conference", scale=0.007, cache=False).mesh.n_triangles == 1979
