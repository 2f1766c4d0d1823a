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
