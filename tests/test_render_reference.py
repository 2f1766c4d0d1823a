"""The render experiment's agreement reference: Embree's robust one-ray mode from the C++ peer gives
the embreex oracle's hits bit for bit, so the oracle's own upload and BVH build are not needed; at
Embree's native ISA and with the peer capped at AVX2, whose reference is built apart at the native
ISA (the oracle's)."""

import numpy as np
import pytest

from harness.experiments.frames import REFERENCE_MODE, reference_hits
from harness.scenes import load_scene
from harness.trace.oracle import EmbreeOracle
from harness.trace.peer import PeerScenes, device_config
from harness.trace.rays import camera_rays

pytestmark = pytest.mark.usefixtures("embree_isa")  # each test at the native ISA and capped at AVX2


@pytest.mark.parametrize(("name", "scale"), [("conference", 0.02), ("buddha", 0.01), ("teapot_stadium", 1.0)])
def test_reference_hits_are_the_oracles(name, scale):
    scene = load_scene(name, scale=scale)
    rays, _ = camera_rays(scene.camera, 64, 64)
    ref = EmbreeOracle(scene.mesh).trace(rays, 2)
    peers = PeerScenes(scene.mesh, ["16c-fast-medium"])  # a run's modes need not include the reference's
    hits = reference_hits(peers, rays, 2)
    assert (ref.prim >= 0).any()
    assert np.array_equal(hits.prim, ref.prim) and np.array_equal(hits.t, ref.t)
    assert np.array_equal(hits.u, ref.u) and np.array_equal(hits.v, ref.v)
    # natively the reference is the peer's own scene of that mode, kept; capped, a scene apart
    assert len(peers.scenes) == (0 if device_config() else 1) and REFERENCE_MODE.endswith("robust-medium")
