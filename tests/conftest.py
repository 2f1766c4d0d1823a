"""Shared fixtures. `device` is every OpenCL CPU implementation the project installs: the
correctness tests that take it run on PoCL (the default device) and on Intel's CPU runtime, so a
kernel that relies on one implementation's undefined behaviour fails on the other.

`make test` runs the whole suite on PoCL and, on the other devices, one test per kernel family
(`EVERY_DEVICE` below, a cold compile on Intel costs seconds per program); the rest of the
device tests run there under `make test-all` (they are marked slow on the non-default devices).
`--cl-devices pocl,intel` (or GRIDBENCH_TEST_DEVICES) names the devices; one that is not
installed skips its tests with the reason."""

import os

import numpy as np
import pytest

from harness.scenes.mesh import Mesh

DEFAULT_DEVICES = "pocl,intel"
# One test per kernel family, run on every device by default (its first parametrization): the
# builds (compressed, uniform, rank) against numpy and the C++ FILLOFFSETS, the one-ray walk (Intel's
# default) against Embree, the slice walk, the shading kernels: about 45 s from a cold kernel cache
# on 2 busy cores. A cold compile on Intel's runtime takes 3-20 s a program, so the 8-ray packet
# kernel (14 s; PoCL's default, not Intel's), the hard cases (12 programs: every intersection test
# x walk, about 100 s) and the other variants run on Intel under make test-all.
EVERY_DEVICE = (
    "test_grids.py::test_cell_lists_equal_across_layouts_and_reference",
    "test_grids.py::test_compressed_invariants",
    "test_grids.py::test_opencl_fill_offsets_equals_cpp_reference",
    "test_rank.py::test_rank_equals_numpy_reference_and_compressed",
    "test_trace.py::test_random_soups_agree_with_embree",
    "test_trace_variants.py::test_slices_agree_with_embree_and_the_dda_walk",
    "test_trace.py::test_effects_are_compiled_and_cast_only_when_declared",
    "test_cl.py::test_the_tracer_and_build_take_the_device_tuning",
)


def pytest_addoption(parser):
    parser.addoption(
        "--cl-devices",
        default=os.environ.get("GRIDBENCH_TEST_DEVICES", DEFAULT_DEVICES),
        help="comma-separated OpenCL devices for the device tests (default %(default)s): the "
        "first runs every test, the others one per kernel family unless -m '' is given",
    )


def _specs(config) -> list[str]:
    return [s.strip() for s in config.getoption("--cl-devices").split(",") if s.strip()] or ["pocl"]


def pytest_configure(config):
    config.addinivalue_line("markers", "every_device: a device test kept in the default run on every device")


def pytest_generate_tests(metafunc):
    if "cl_spec" in metafunc.fixturenames:
        metafunc.parametrize("cl_spec", _specs(metafunc.config), scope="session")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """On the devices after the first, the first instance of each EVERY_DEVICE test stays in the
    default run; the other device tests there are marked slow (make test-all runs them)."""
    first, seen = _specs(config)[0], set()
    for item in items:
        spec = getattr(getattr(item, "callspec", None), "params", {}).get("cl_spec")
        if spec is None or spec == first:
            continue
        func = f"{item.path.name}::{item.originalname}"
        if func in EVERY_DEVICE and (spec, func) not in seen:
            seen.add((spec, func))
            item.add_marker(pytest.mark.every_device)
        else:
            item.add_marker(pytest.mark.slow)


_DEVICES: dict = {}


@pytest.fixture(scope="session")
def device(cl_spec):
    """The OpenCL device of this test instance; skips, with the reason, where it is not installed."""
    from harness.cl import default_device
    from harness.errors import GridbenchError

    if cl_spec not in _DEVICES:
        try:
            _DEVICES[cl_spec] = default_device(cl_spec)
        except GridbenchError as exc:
            _DEVICES[cl_spec] = exc
    d = _DEVICES[cl_spec]
    if isinstance(d, GridbenchError):
        hint = (
            " (make installs Intel's CPU runtime into .venv from requirements-intel.txt; pip could not install it here)"
            if cl_spec == "intel"
            else ""
        )
        pytest.skip(f"OpenCL device {cl_spec!r} is not available{hint}: {str(d).splitlines()[0]}")
    return d


@pytest.fixture
def scene_cache(tmp_path, monkeypatch):
    """A stand-in cache of the test's own, so tests neither read nor fill the user's cache."""
    path = tmp_path / "cache"
    monkeypatch.setenv("GRIDBENCH_CACHE", str(path))
    return path


def walk_pairs(fast, walks) -> list:
    """(intersection test, walk) parameters: the `fast` pairs in make test, every other pair of
    INTERSECTIONS x `walks` marked slow (make test-all)."""
    from harness.options import INTERSECTIONS

    rest = [(i, w) for i in INTERSECTIONS for w in walks if (i, w) not in fast]
    return [*fast, *(pytest.param(i, w, marks=pytest.mark.slow) for i, w in rest)]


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
    w = np.concatenate(
        [np.eye(3)[None].repeat(len(tris), 0), [[[0.5, 0.5, 0]]] * len(tris), w / w.sum(2, keepdims=True)], axis=1
    ).astype(np.float32)
    pts = np.einsum("tkj,tjd->tkd", w, tris).astype(np.float32)
    cells = geom.cell_index(geom.cell_coords(pts.reshape(-1, 3))).reshape(len(tris), -1)
    for t in range(len(tris)):
        for c in np.unique(cells[t]):
            assert t in lists.of_cell(int(c)), (what, t, int(c))


@pytest.fixture(params=["native", "avx2"])
def embree_isa(request, monkeypatch):
    """A test twice: at Embree's native ISA and with the peer capped at AVX2 (GRIDBENCH_EMBREE_ISA),
    as an AVX2 CPU runs it; the value is the case's name."""
    from harness.trace.peer import ISA_ENV

    if request.param == "native":
        monkeypatch.delenv(ISA_ENV, raising=False)
    else:
        monkeypatch.setenv(ISA_ENV, request.param)
    return request.param
