"""Embree oracle: t ranges, invalid rays, threads, and the agreement summary."""

import numpy as np
import pytest

from harness.scenes.mesh import Mesh
from harness.trace.oracle import EmbreeOracle, agreement
from harness.trace.rays import Hits, Rays


@pytest.fixture(scope="module")
def quad():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    return Mesh.checked("quad", v, [[0, 1, 2], [0, 2, 3]])


def test_hits_ids_and_barycentrics(quad):
    orc = EmbreeOracle(quad)
    assert orc.build_seconds >= 0 and orc.upload_seconds >= 0
    rays = Rays.checked([[0.7, 0.2, 1], [0.2, 0.7, 1], [2, 2, 1]], [[0, 0, -1]] * 3)
    h = orc.trace(rays)
    assert h.prim.tolist() == [0, 1, -1]
    np.testing.assert_allclose(h.t[:2], [1, 1])
    assert h.t[2] == np.inf
    # triangle 0 = (v0, v1, v2): p = (1-u-v) v0 + u v1 + v v2 -> (0.7, 0.2) has u = 0.5, v = 0.2
    np.testing.assert_allclose([h.u[0], h.v[0]], [0.5, 0.2], atol=1e-6)


def test_t_range_and_invalid_rays(quad):
    orc = EmbreeOracle(quad)
    o = np.array([[0.5, 0.2, 1]] * 5, np.float32)
    d = np.array([[0, 0, -1]] * 5, np.float32)
    d[4, 0] = np.nan
    rays = Rays.checked(o, d, tmin=[0.5, 1.5, 0, 0, 0], tmax=[2, 3, 0.5, -1, 2])
    h = orc.trace(rays)
    assert h.prim.tolist() == [0, -1, -1, -1, -1]
    np.testing.assert_allclose(h.t[0], 1.0, rtol=1e-6)


def test_threads_give_the_same_hits(quad):
    rng = np.random.default_rng(3)
    o = rng.uniform(-0.5, 1.5, (1001, 3)).astype(np.float32)
    o[:, 2] = 1
    rays = Rays.checked(o, np.tile([0, 0, -1], (1001, 1)))
    orc = EmbreeOracle(quad)
    a, b = orc.trace(rays, 1), orc.trace(rays, 2)
    assert np.array_equal(a.prim, b.prim) and np.array_equal(a.t, b.t)


def test_agreement_summary():
    ref = Hits(
        np.array([1, 2, np.inf, 4], np.float32),
        np.array([0, 1, -1, 3], np.int32),
        np.zeros(4, np.float32),
        np.zeros(4, np.float32),
    )
    ours = Hits(
        np.array([1, 2.5, np.inf, np.inf], np.float32),
        np.array([0, 2, -1, -1], np.int32),
        np.zeros(4, np.float32),
        np.zeros(4, np.float32),
    )
    a = agreement(ours, ref, diagonal=10.0)
    assert a["agree_share"] == 0.5 and a["id_differ"] == 1 and a["hit_miss_differ"] == 1
    assert a["max_dt_id_differ"] == pytest.approx(0.5) and a["max_dt_rel_diagonal"] == pytest.approx(0.05)
