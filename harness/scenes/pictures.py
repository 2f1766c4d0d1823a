"""Pictures of the stand-ins (`python -m harness pictures [--size 512] [--scale S] [names]`).

Each scene is traced with Embree (embreex) from its own camera, one primary ray per pixel, and
shaded with the paper's diffuse term from the scene's light plus a little headlight, so the
picture shows what the camera frames and how the surface is carved. Written to
`reports/standins/<name>.png` (`PICTURES`) unless told otherwise, with the fraction of pixels that
hit the model.
"""

from __future__ import annotations

import numpy as np

from harness import ROOT

PICTURES = ROOT / "reports" / "standins"


def render(scene, size: int = 512) -> tuple[np.ndarray, float]:
    """(size, size, 3) float image in [0, 1] and the hit fraction."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    m = scene.mesh
    es = rtcs.EmbreeScene()
    TriangleMesh(es, m.vertices, m.faces)
    o, d = scene.camera.primary_rays(size, size)
    res = es.run(o, d, output=1)
    prim = np.asarray(res["primID"]).astype(np.int64)
    t = np.asarray(res["tfar"])
    hit = prim >= 0
    img = np.zeros((size * size, 3))
    img[~hit] = (0.18, 0.2, 0.24)
    tri = m.vertices[m.faces[prim[hit]]].astype(np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    dh = d[hit].astype(np.float64)
    n *= -np.sign(np.einsum("ij,ij->i", n, dh))[:, None]  # face the viewer
    p = o[hit] + dh * t[hit, None]
    to_light = np.asarray(scene.light) - p
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    diffuse = np.clip(np.einsum("ij,ij->i", n, to_light), 0, 1)
    head = np.abs(np.einsum("ij,ij->i", n, dh))
    shade = 0.15 + 0.6 * diffuse + 0.25 * head
    base = np.array([0.92, 0.85, 0.72])
    img[hit] = shade[:, None] * base
    return img.reshape(size, size, 3).clip(0, 1), float(hit.mean())
