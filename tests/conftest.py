import numpy as np
import pytest

from harness.scenes.mesh import Mesh


@pytest.fixture(scope="session")
def device():
    from harness.cl import default_device
    return default_device()


def random_soup(seed: int, n: int = 200, size: float = 0.15) -> Mesh:
    """n independent triangles of about `size` in the unit cube."""
    rng = np.random.default_rng(seed)
    centres = rng.random((n, 1, 3))
    tris = centres + (rng.random((n, 3, 3)) - 0.5) * size
    return Mesh.checked(f"soup{seed}", tris.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3))


def assert_sampled_points_listed(mesh: Mesh, geom, lists, what: str, seed: int = 7) -> None:
    """Every point sampled on a triangle (its vertices, an edge midpoint, six interior points)
    lies in a cell whose list holds that triangle: the conservativeness of the overlap test."""
    rng = np.random.default_rng(seed)
    tris = mesh.triangle_vertices()
    w = rng.random((len(tris), 6, 3))
    w = np.concatenate([np.eye(3)[None].repeat(len(tris), 0), [[[0.5, 0.5, 0]]] * len(tris),
                        w / w.sum(2, keepdims=True)], axis=1).astype(np.float32)
    pts = np.einsum("tkj,tjd->tkd", w, tris).astype(np.float32)
    cells = geom.cell_index(geom.cell_coords(pts.reshape(-1, 3))).reshape(len(tris), -1)
    for t in range(len(tris)):
        for c in np.unique(cells[t]):
            assert t in lists.of_cell(int(c)), (what, t, int(c))
