"""The C++ Embree peer: same hits as the embreex oracle in every mode, occlusion, and clear errors,
each under Embree's native ISA and capped at AVX2 (GRIDBENCH_EMBREE_ISA), as an AVX2 CPU runs it."""

import re

import numpy as np
import pytest

from harness.errors import GridbenchError
from harness.scenes import load_scene
from harness.scenes.mesh import Mesh
from harness.trace.oracle import EmbreeOracle, agreement
from harness.trace.peer import (
    ALL_MODES,
    ISA_ENV,
    EmbreePeer,
    PeerMode,
    PeerScenes,
    is_peer_variant,
    measured_modes,
    native_packets,
    peer_info,
)
from harness.trace.rays import Rays, camera_rays

pytestmark = pytest.mark.usefixtures("embree_isa")  # each test at the native ISA and capped at AVX2


@pytest.fixture(scope="module")
def standin():
    """A small conference stand-in (thin walls, chairs: many near-ties) and its tile-ordered camera rays."""
    scene = load_scene("conference", scale=0.02)
    rays, _ = camera_rays(scene.camera, 96, 96)
    diag = float(np.linalg.norm(scene.mesh.vertices.max(0).astype(np.float64) - scene.mesh.vertices.min(0)))
    return scene.mesh, rays, EmbreeOracle(scene.mesh).trace(rays, 2), diag


def test_every_mode_matches_the_oracle(standin):
    mesh, rays, ref, diag = standin
    scenes = PeerScenes(mesh, ALL_MODES)
    assert len(scenes.modes) == 39
    for mode in scenes.modes:
        hits = scenes.scene(mode).run(mode, rays)
        a = agreement(hits, ref, diag)
        assert a["agree_share"] >= 0.9999, (mode.name, a)
        both = (hits.prim >= 0) & (ref.prim >= 0)
        assert np.all(np.abs(hits.t[both].astype(np.float64) - ref.t[both]) <= 1e-5 * diag), mode.name
        assert scenes.scene(mode).last_seconds > 0
    assert len(scenes.scenes) == 9  # one committed scene per (robust, quality, compact)


def test_the_fastest_mode_is_found_holding_one_bvh_at_a_time(standin):
    """`PeerScenes.fastest` times each build's modes while only that build is committed, and
    leaves none committed: the render commits the fastest again, so its peak is one BVH."""
    mesh, rays, _, _ = standin
    scenes = PeerScenes(mesh, measured_modes(["1i-robust-medium", "8c-fast-medium-compact"]))
    held = []
    best, times = scenes.fastest(rays, 1, visit=lambda key, peer: held.append((key, len(scenes.scenes))))
    assert held == [((True, "medium", False), 1), ((False, "medium", True), 1), ((False, "medium", False), 1)]
    assert not scenes.scenes and set(times) == set(scenes.modes)
    assert best == min(times, key=lambda m: times[m][0])


def test_threads_and_packets_give_identical_hits(standin):
    """Threads never change a hit. Packet widths run other SIMD code (and a width the ISA lacks is
    emulated, e.g. 16 below AVX-512), so across widths the triangles agree and t to the last bits."""
    mesh, rays, _, _ = standin
    peer = EmbreePeer(mesh, robust=True)
    for packet in (1, 4, 8, 16):
        first = peer.trace(rays, packet=packet, threads=1)
        other = peer.trace(rays, packet=packet, threads=3)
        assert np.array_equal(first.prim, other.prim) and np.array_equal(first.t, other.t), packet
    single = peer.trace(rays, packet=1)
    for packet in (4, 8, 16):
        other = peer.trace(rays, packet=packet, threads=2)
        assert np.array_equal(single.prim, other.prim), packet
        np.testing.assert_allclose(other.t, single.t, rtol=1e-5)


def test_occlusion_equals_a_closest_hit_inside_the_range(standin):
    mesh, rays, ref, _ = standin
    peer = EmbreePeer(mesh, robust=True)
    # Segments ending halfway to the closest hit are free; ones ending past it are blocked.
    t = np.where(ref.prim >= 0, ref.t, 1.0).astype(np.float32)
    short = Rays(rays.origins, rays.directions, rays.tmin, 0.5 * t)
    long = Rays(rays.origins, rays.directions, rays.tmin, 1.5 * t)
    for packet in (1, 16):
        assert not peer.occluded(short, packet).any()
        assert np.array_equal(peer.occluded(long, packet), ref.prim >= 0)


def test_memory_and_build_time_come_from_embree(standin):
    mesh = standin[0]
    peer = EmbreePeer(mesh, robust=False, quality="high")
    # At least the vertex and index buffers Embree holds; a BVH adds tens of bytes per triangle.
    assert peer.memory_bytes > 12 * len(mesh.vertices) + 12 * mesh.n_triangles
    assert peer.peak_memory_bytes >= peer.memory_bytes
    assert peer.build_seconds > 0


def test_the_faces_are_shared_with_embree_and_counted(standin):
    """Embree reads an aligned index buffer in place (its count then lacks it, the peer's adds it)
    and copies an unaligned one; the hits are the same either way."""
    import dataclasses

    mesh, rays = standin[0], standin[1]
    mesh = dataclasses.replace(mesh, faces=np.array(mesh.faces))  # an allocation: aligned
    shared = EmbreePeer(mesh)
    assert shared._scene.shared_bytes == 12 * mesh.n_triangles
    assert shared.memory_bytes == shared._scene.memory_bytes + 12 * mesh.n_triangles
    raw = np.empty(mesh.faces.nbytes + 1, np.uint8)[1:]  # the faces one byte off alignment
    raw[:] = mesh.faces.view(np.uint8).reshape(-1)
    copied = EmbreePeer(dataclasses.replace(mesh, faces=raw.view(np.uint32).reshape(-1, 3)))
    assert copied._scene.shared_bytes == 0 and copied._scene.memory_bytes >= 12 * mesh.n_triangles
    a, b = shared.trace(rays), copied.trace(rays)
    assert np.array_equal(a.prim, b.prim) and np.array_equal(a.t, b.t)


def test_hits_are_those_of_a_known_quad():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    quad = Mesh.checked("quad", v, [[0, 1, 2], [0, 2, 3]])
    rays = Rays.checked(
        [[0.7, 0.2, 1], [0.2, 0.7, 1], [2, 2, 1], [0.7, 0.2, 1]],
        [[0, 0, -1]] * 4,
        tmin=[0, 0, 0, 1.5],
        tmax=[np.inf, np.inf, np.inf, 3],
    )
    for packet in (1, 4, 8, 16):  # 4 rays: one partial packet for 8 and 16
        h = EmbreePeer(quad).trace(rays, packet=packet)
        assert h.prim.tolist() == [0, 1, -1, -1]
        np.testing.assert_allclose(h.t[:2], [1, 1])
        np.testing.assert_allclose([h.u[0], h.v[0]], [0.5, 0.2], atol=1e-6)


def test_bad_calls_give_clear_errors():
    import gridbench_embree

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    with pytest.raises(GridbenchError, match="empty: the Embree peer needs at least one triangle"):
        EmbreePeer(Mesh("empty", v, np.zeros((0, 3), np.uint32)))
    # The C++ layer checks for itself what the wrapper does not.
    with pytest.raises(ValueError, match="the mesh has no triangles"):
        gridbench_embree.Scene(v, np.zeros((0, 3), np.uint32), True, "medium")
    with pytest.raises(ValueError, match="face 0 names vertex 7 of 3"):
        gridbench_embree.Scene(v, np.array([[0, 1, 7]], np.uint32), True, "medium")
    tri = Mesh.checked("tri", v, [[0, 1, 2]])
    peer = EmbreePeer(tri)
    nan = Rays.checked([[0.2, 0.2, 1], [0.2, 0.2, 1]], [[0, 0, -1], [np.nan, 0, -1]])
    with pytest.raises(GridbenchError, match="ray 1 has a non-finite origin, direction or tmin"):
        peer.trace(nan)
    inf_origin = Rays.checked([[np.inf, 0.2, 1]], [[0, 0, -1]])
    with pytest.raises(GridbenchError, match="ray 0 has a non-finite origin"):
        peer.occluded(inf_origin)
    # An empty t range is an inactive ray (a secondary ray of a pixel that hit nothing), not an error.
    empty = Rays.checked([[0.2, 0.2, 1]] * 2, [[0, 0, -1]] * 2, tmin=[2.0, 0.0], tmax=[-1.0, 2.0])
    for packet in (1, 16):
        assert peer.trace(empty, packet).prim.tolist() == [-1, 0]
        assert peer.occluded(empty, packet).tolist() == [False, True]
    with pytest.raises(GridbenchError, match="packet must be 1, 4, 8 or 16"):
        peer.trace(Rays.checked([[0.2, 0.2, 1]], [[0, 0, -1]]), packet=2)
    with pytest.raises(GridbenchError, match="build quality must be one of low, medium, high"):
        EmbreePeer(tri, quality="best")


def test_mode_names_round_trip():
    assert {PeerMode.parse(m).name for m in ALL_MODES} == set(ALL_MODES)
    m = PeerMode.parse("16c-fast-high")
    assert (m.packet, m.coherent, m.robust, m.quality, m.compact) == (16, True, False, "high", False)
    c = PeerMode.parse("8c-fast-medium-compact")
    assert c.compact and c.name == "8c-fast-medium-compact"
    assert c.scene_key != PeerMode.parse("8c-fast-medium").scene_key
    assert is_peer_variant(m.variant) and not is_peer_variant("embree_2t") and not is_peer_variant("compressed")
    for bad in ("16x-fast-high", "2c-fast-medium", "16c-robust", "", "8c-fast-medium-small"):
        with pytest.raises(GridbenchError, match=re.escape("is not <packet><c|i>")):
            PeerMode.parse(bad)


def test_peer_info_names_version_and_isa(embree_isa):
    info = peer_info()
    assert info["version"].startswith("4.") and info["isa"] and info["tasking"] and info["isa_target"]
    assert native_packets() and set(native_packets()) <= {4, 8, 16}
    if embree_isa == "avx2":  # below AVX-512, Embree has no native 16-wide packets
        assert info["device_config"] == "max_isa=avx2" and 16 not in native_packets()
        assert "AVX512" not in info["targets"]


def test_the_native_widths_are_always_measured():
    modes = measured_modes(["1i-robust-medium", "16c-fast-high"])
    for quality in ("medium", "high"):  # every build the configured modes make
        widths = {m.packet for m in modes if m.coherent and not m.robust and m.quality == quality}
        assert set(native_packets()) <= widths and {4, 8, 16} <= widths
    assert modes[:2] == [PeerMode.parse("1i-robust-medium"), PeerMode.parse("16c-fast-high")]
    assert len(modes) == len(set(modes))
    compact = measured_modes(["8c-fast-medium-compact"])
    assert {m.name for m in compact} == {f"{p}c-fast-medium-compact" for p in (4, 8, 16)}


def test_an_unknown_isa_is_a_clear_error(monkeypatch):
    monkeypatch.setenv(ISA_ENV, "avx9")
    with pytest.raises(GridbenchError, match="GRIDBENCH_EMBREE_ISA='avx9' is not one of"):
        EmbreePeer(Mesh.checked("tri", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]))


def test_compact_mode_holds_less_than_the_default(standin):
    mesh = standin[0]
    default, compact = EmbreePeer(mesh), EmbreePeer(mesh, compact=True)
    assert compact.compact and compact.memory_bytes < default.memory_bytes


def test_peer_sweep_prints_every_mode_and_each_configs_pick(capsys):
    from harness.cli import main

    argv = ["peer-sweep", "--scene", "buddha", "--scale", "0.001", "--size", "16", "--rounds", "1"]
    assert main([*argv, "--quality", "medium"]) == 0
    out = capsys.readouterr().out
    swept = [line.split()[0] for line in out.splitlines() if "Mrays/s" in line]
    assert {m for m in ALL_MODES if "medium" in m} <= set(swept)
    for config in ("smoke", "paper"):
        assert re.search(rf"^{config}: picks \S+ at [\d.]+% of the sweep's best", out, re.M), out
