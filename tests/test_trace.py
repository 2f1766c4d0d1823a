"""The OpenCL tracer against Embree, across layouts, with hand-counted counters and the effects rule."""

import numpy as np
import pytest

from harness.cl import StageTimes
from harness.errors import GridbenchError
from harness.grids.build import build_grid
from harness.grids.compressed import build_compressed
from harness.grids.resolution import GridGeometry, grid_geometry
from harness.grids.uniform import build_uniform
from harness.scenes.mesh import Mesh
from harness.trace.oracle import EmbreeOracle, agreement
from harness.trace.rays import Rays, load_rays, tile_order
from harness.trace.shading import Effects, Renderer
from harness.trace.tracer import GridTracer

LAYOUTS = ("compressed", "uncompressed", "compact")


def reference_grids(mesh, geom=None):
    geom = geom or grid_geometry(mesh.vertices, mesh.n_triangles)
    tris = mesh.triangle_vertices()
    return {
        "compressed": build_compressed(geom, tris),
        "uncompressed": build_uniform(geom, tris, "uncompressed"),
        "compact": build_uniform(geom, tris, "compact"),
    }


def random_soup(seed, n=2000, spread=0.08):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (n, 1, 3)) * rng.uniform(0.2, 1.5, 3)
    tri = c + rng.normal(scale=spread, size=(n, 3, 3))
    return Mesh.checked(f"soup{seed}", tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def random_rays(mesh, seed, n=40000):
    """Origins inside and outside the box; axis-parallel rays, 0 and -0.0 components, t ranges, NaN."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    ctr, ext = (lo + hi) / 2, (hi - lo)
    o = (ctr + rng.uniform(-1, 1, (n, 3)) * ext).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    k = n // 10
    d[:k, 1:] = 0
    d[k : 2 * k, 0] = -0.0
    d[2 * k : 3 * k, :2] = np.float32(-0.0)
    d[3 * k : 3 * k + 50] = np.nan
    o[3 * k + 50 : 3 * k + 100] = np.inf
    d[3 * k + 100 : 3 * k + 110] = 0  # zero direction: misses
    o[4 * k : 4 * k + 200] = mesh.vertices[rng.integers(0, mesh.n_vertices, 200)]  # origins on vertices,
    tmin = np.zeros(n, np.float32)
    tmin[4 * k : 4 * k + 200] = 1e-3 * float(np.linalg.norm(ext))  # which skip the self-hit at t ~ 0
    tmax = np.full(n, np.inf, np.float32)
    tmin[5 * k : 6 * k] = rng.uniform(0, 0.5, k)
    tmax[6 * k : 7 * k] = rng.uniform(0.1, 1.0, k)
    return Rays.checked(o, d, tmin, tmax)


def check_against_embree(device, mesh, rays, grids):
    ref = EmbreeOracle(mesh).trace(rays, threads=2)
    diag = float(np.linalg.norm(mesh.bounds[1].astype(np.float64) - mesh.bounds[0]))
    hits = {}
    for layout, grid in grids.items():
        hits[layout] = h = GridTracer(device, mesh, grid).trace(rays)
        a = agreement(h, ref, diag)
        assert a["agree_share"] >= 0.999, (layout, a)
        assert a["hit_miss_differ"] == 0, (layout, a)
        assert a["max_dt_rel_diagonal"] <= 1e-4, (layout, a)
        assert np.all(h.prim[h.prim >= 0] < mesh.n_triangles)
        assert np.all(np.isinf(h.t[h.prim < 0]))
    first = hits["compressed"]
    for layout, h in hits.items():  # the three layouts give identical hits
        for f in ("t", "prim", "u", "v", "cells", "tests", "leaf_cells", "entries"):
            assert np.array_equal(getattr(h, f), getattr(first, f)), (layout, f)
    return first, ref


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_soups_agree_with_embree(device, seed):
    mesh = random_soup(seed)
    rays = random_rays(mesh, seed + 10)
    h, ref = check_against_embree(device, mesh, rays, reference_grids(mesh))
    assert (ref.prim >= 0).mean() > 0.1
    bad = ~np.isfinite(rays.origins).all(1) | ~np.isfinite(rays.directions).all(1)
    assert np.all(h.prim[bad] == -1) and np.all(h.cells[bad] == 0)
    both = (h.prim == ref.prim) & (h.prim >= 0)
    np.testing.assert_allclose(h.u[both], ref.u[both], atol=1e-3)
    np.testing.assert_allclose(h.v[both], ref.v[both], atol=1e-3)


def test_closed_sphere_from_far_has_no_cracks(device):
    """Rays through shared edges of a fine closed mesh seen from afar must not slip through."""
    trimesh = pytest.importorskip("trimesh")
    from harness.scenes.camera import framing_camera
    from harness.trace.rays import camera_rays

    tm = trimesh.creation.icosphere(subdivisions=5)
    mesh = Mesh.checked("sphere", tm.vertices, tm.faces)
    rays, _ = camera_rays(framing_camera(*mesh.bounds, margin=2.0), 192, 192)
    rays = Rays.checked(rays.origins, rays.directions * np.float32(1.7))  # unnormalised is legal
    check_against_embree(device, mesh, rays, {"compressed": build_grid(device, mesh, "compressed").grid})


@pytest.mark.parametrize("name", ["fairy_forest", "conference", "buddha", "thai_statue", "lucy"])
def test_standins_agree_with_embree(device, name):
    scenes = pytest.importorskip("harness.scenes")
    from harness.trace.rays import camera_rays

    scene = scenes.load_scene(name, scale=min(1.0, 20000 / scenes.paper_triangles(name)))
    rays, _ = camera_rays(scene.camera, 128, 128)
    extra = random_rays(scene.mesh, 5, 8000)
    both = Rays.checked(
        np.vstack([rays.origins, extra.origins]),
        np.vstack([rays.directions, extra.directions]),
        np.concatenate([rays.tmin, extra.tmin]),
        np.concatenate([rays.tmax, extra.tmax]),
    )
    grids = {layout: build_grid(device, scene.mesh, layout).grid for layout in LAYOUTS}
    check_against_embree(device, scene.mesh, both, grids)


def hand_scene():
    """A 4 x 1 x 1 grid over [0,4] x [0,1] x [0,1]: triangle 0 lies in cell 2 only (the plane
    x = 2.5); triangle 1 slants from cell 1 into cell 2 and is hit by the +x ray at x = 2.75."""
    v = np.array(
        [[2.5, -0.1, -0.1], [2.5, 1.1, 0.45], [2.5, 0.45, 1.1], [1.75, 0.0, 0.0], [2.75, 0.9, 0.1], [2.75, 0.1, 0.9]],
        np.float32,
    )
    mesh = Mesh.checked("hand", v, [[0, 1, 2], [3, 4, 5]])
    geom = GridGeometry(np.zeros(3, np.float32), np.array([4, 1, 1], np.float32), (4, 1, 1))
    return mesh, geom


def test_counters_by_hand(device):
    """Ray 0 (+x at y = z = 0.3): cell 0 (empty), cell 1 (tests 1, hit at x = 2.35 lies beyond the
    cell: go on), cell 2 (tests 0 at x = 2.5 and 1 at 2.35): 3 cells, 3 tests, triangle 1."""
    mesh, geom = hand_scene()
    grids = reference_grids(mesh, geom)
    lists = grids["compressed"].cell_lists()
    assert [lists.of_cell(c).tolist() for c in range(4)] == [[], [1], [0, 1], []]
    o = [[-1, 0.3, 0.3], [5, 0.3, 0.3], [-1, 0.9, 0.95], [1.2, 0.3, 0.3], [3.5, 0.3, 0.3], [0.5, 0.5, 0.5]]
    d = [[1, 0, 0], [-1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, -1]]
    rays = Rays.checked(o, d)
    for layout, grid in grids.items():
        h = GridTracer(device, mesh, grid).trace(rays)
        assert h.prim.tolist() == [1, 0, -1, 1, -1, -1], layout
        assert h.cells.tolist() == [3, 2, 4, 2, 1, 1], layout
        assert h.tests.tolist() == [3, 2, 3, 3, 0, 0], layout
        assert h.entries.tolist() == h.tests.tolist() and not h.leaf_cells.any(), (
            layout
        )  # one level, every entry tested
        np.testing.assert_allclose(h.t[[0, 1, 3]], [3.35, 2.5, 1.15], rtol=1e-5)


def test_a_hit_beyond_the_cell_does_not_end_the_walk(device):
    """Triangle 1 (x = 2.8 - y - z, spanning cells 1 and 2) is found first, in cell 1, at x = 2.4;
    triangle 0 (x = 2.3, cell 2 only) is closer and must win."""
    v = np.array(
        [[2.3, -0.1, -0.1], [2.3, 1.1, 0.45], [2.3, 0.45, 1.1], [2.8, 0.0, 0.0], [1.8, 1.0, 0.0], [1.8, 0.0, 1.0]],
        np.float32,
    )
    mesh = Mesh.checked("order", v, [[0, 1, 2], [3, 4, 5]])
    geom = GridGeometry(np.zeros(3, np.float32), np.array([4, 1, 1], np.float32), (4, 1, 1))
    grids = reference_grids(mesh, geom)
    assert [grids["compact"].cell_lists().of_cell(c).tolist() for c in range(4)] == [[], [1], [0, 1], []]
    rays = Rays.checked([[-1, 0.2, 0.2]], [[1, 0, 0]])
    for layout, grid in grids.items():
        h = GridTracer(device, mesh, grid).trace(rays)
        assert h.prim.tolist() == [0] and h.cells.tolist() == [3] and h.tests.tolist() == [3], layout
        np.testing.assert_allclose(h.t, [3.3], rtol=1e-6)


def test_rays_validation_and_files(tmp_path):
    np.savez(tmp_path / "bad.npz", origins=np.zeros((3, 3)))
    with pytest.raises(GridbenchError, match="directions"):
        load_rays(tmp_path / "bad.npz")
    np.savez(tmp_path / "shape.npz", origins=np.zeros((3, 2)), directions=np.zeros((3, 2)))
    with pytest.raises(GridbenchError, match=r"\(N, 3\)"):
        load_rays(tmp_path / "shape.npz")
    np.savez(tmp_path / "t.npz", origins=np.zeros((3, 3)), directions=np.ones((3, 3)), tmin=np.zeros(2))
    with pytest.raises(GridbenchError, match="tmin"):
        load_rays(tmp_path / "t.npz")
    with pytest.raises(GridbenchError, match="no such file"):
        load_rays(tmp_path / "missing.npz")
    r = load_rays(_write_rays(tmp_path / "ok.npz", 5))
    assert r.n == 5 and r.tmin.dtype == np.float32 and np.all(np.isinf(r.tmax))
    order = tile_order(40, 20)
    assert sorted(order.tolist()) == list(range(800)) and order[256] == 16  # 16 x 16 tiles
    assert order[:8].tolist() == [0, 1, 40, 41, 2, 3, 42, 43]  # Z order inside: 8 rays are a 4 x 2 block
    odd = tile_order(20, 20, 10)  # a tile that is not a power of two keeps its rays together
    assert sorted(odd.tolist()) == list(range(400))
    assert np.all((odd[:100] % 20 < 10) & (odd[:100] // 20 < 10))


def _write_rays(path, n):
    rng = np.random.default_rng(0)
    o = rng.uniform(-2, 2, (n, 3)).astype(np.float32)
    np.savez(path, origins=o, directions=-o)
    return path


def test_effects_are_compiled_and_cast_only_when_declared(device):
    trimesh = pytest.importorskip("trimesh")
    from harness.scenes.camera import framing_camera

    tm = trimesh.creation.icosphere(subdivisions=3)
    v = np.vstack([tm.vertices, tm.vertices * 0.3 + [1.6, 0, 0]])
    f = np.vstack([tm.faces, tm.faces + len(tm.vertices)])
    mesh = Mesh.checked("two", v, f)
    grid = build_grid(device, mesh, "compressed").grid
    cam = framing_camera(*mesh.bounds)
    plain = Renderer(device, mesh, grid, cam, (5, 0, 0), ("diffuse",), 48)
    full = Renderer(device, mesh, grid, cam, (5, 0, 0), ("diffuse", "shadows", "ao:2"), 48)
    assert {"make_shadow_rays", "make_ao_rays", "trace_occlusion"}.isdisjoint(plain.tracer.kernel_names)
    assert {"make_shadow_rays", "make_ao_rays", "trace_occlusion"} <= full.tracer.kernel_names
    t1, t2 = StageTimes(), StageTimes()
    a, b = plain.render(t1), full.render(t2)
    assert set(t1.launches()) == {"trace_primary", "shade_diffuse"} and a.rays == {"primary": 48 * 48}
    assert {"trace_shadow", "trace_ao", "make_shadow_rays", "make_ao_rays"} <= set(t2.launches())
    hits = int((b.hits.prim >= 0).sum())
    assert b.rays == {"primary": 48 * 48, "shadow": hits, "ao": 2 * hits} and hits > 0
    assert np.array_equal(a.hits.prim, b.hits.prim)
    miss = a.hits.prim < 0
    assert np.array_equal(a.rgba.reshape(-1, 4)[miss], b.rgba.reshape(-1, 4)[miss])
    # the small sphere at +x shadows part of the big one from the light at x = 5
    shadows = Renderer(device, mesh, grid, cam, (5, 0, 0), ("shadows",), 48).render()
    assert np.all(shadows.rgba <= a.rgba) and np.any(shadows.rgba < a.rgba) and shadows.rays["shadow"] == hits
    with pytest.raises(GridbenchError, match="unknown effect"):
        Effects.parse(["diffuse", "caustics"])
    assert Effects.parse(["ao"]).ao_samples == 8 and Effects.parse(None) == Effects()


def test_images_round_trip(tmp_path):
    from harness.trace.images import read_image, write_exr, write_png

    rgba = np.random.default_rng(0).integers(0, 255, (8, 12, 4), dtype=np.uint8)
    write_png(tmp_path / "f.png", rgba)
    px, names = read_image(tmp_path / "f.png")
    assert names == ["R", "G", "B"] and np.allclose(px * 255, rgba[..., :3], atol=0.5)
    depth = np.full((8, 12), np.inf, np.float32)
    depth[2, 3] = 1.5
    prim = np.full((8, 12), -1, np.int32)
    prim[2, 3] = 12345
    write_exr(tmp_path / "f.exr", depth, prim)
    px, names = read_image(tmp_path / "f.exr")
    assert names == ["Z", "id"] and px[2, 3].tolist() == [1.5, 12345.0] and np.isinf(px[0, 0, 0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.exr", "f.png"]


def test_cli_trace_and_render(tmp_path, capsys):
    """The commands in-process (harness.cli.main, as `python -m harness` runs them): exit status and stderr."""
    from types import SimpleNamespace

    from harness.cli import main

    rays = _write_rays(tmp_path / "rays.npz", 300)

    def run(*argv):
        code = main(list(argv))
        return SimpleNamespace(returncode=code, stderr=capsys.readouterr().err)

    r = run(
        "trace",
        "--scene",
        "watertight_sphere",
        "--rays",
        str(rays),
        "--out",
        str(tmp_path / "hits.npz"),
        "--layout",
        "compact",
    )
    assert r.returncode == 0, r.stderr
    with np.load(tmp_path / "hits.npz") as z:
        assert z["t"].shape == (300,) and z["prim"].dtype == np.int32 and {"u", "v"} <= set(z.files)
        assert np.all(np.isinf(z["t"][z["prim"] < 0]))
    r = run("render", "--scene", "watertight_sphere", "--size", "32", "--skip", "4", "--out", str(tmp_path / "f.png"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "f.png").stat().st_size > 0
    r = run(
        "render",
        "--scene",
        "watertight_sphere",
        "--size",
        "32",
        "--skip",
        "4",
        "--traversal",
        "robust",
        "--out",
        str(tmp_path / "g.png"),
    )
    assert r.returncode == 2 and "needs traversal dda" in r.stderr and not (tmp_path / "g.png").exists()
    r = run(
        "render",
        "--scene",
        "watertight_sphere",
        "--size",
        "32",
        "--traversal",
        "slices",
        "--packet",
        "16",
        "--out",
        str(tmp_path / "s.png"),
    )
    assert r.returncode == 0 and (tmp_path / "s.png").stat().st_size > 0, r.stderr
    r = run(
        "render", "--scene", "watertight_sphere", "--size", "32", "--packet", "16", "--out", str(tmp_path / "p.png")
    )
    assert (
        r.returncode == 2 and "--packet 16 needs --traversal slices" in r.stderr and not (tmp_path / "p.png").exists()
    )
    r = run(
        "render",
        "--scene",
        "watertight_sphere",
        "--size",
        "32",
        "--traversal",
        "slices",
        "--cull",
        "boxes",
        "--out",
        str(tmp_path / "b.png"),
    )
    assert r.returncode == 0 and (tmp_path / "b.png").stat().st_size > 0, r.stderr
    r = run(
        "render", "--scene", "watertight_sphere", "--size", "32", "--cull", "boxes", "--out", str(tmp_path / "c.png")
    )
    assert (
        r.returncode == 2 and "--cull boxes needs --traversal slices" in r.stderr and not (tmp_path / "c.png").exists()
    )
    np.savez(tmp_path / "bad.npz", origins=np.zeros((2, 3)))
    r = run(
        "trace", "--scene", "watertight_sphere", "--rays", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "h.npz")
    )
    assert r.returncode == 2 and "directions" in r.stderr and not (tmp_path / "h.npz").exists()
