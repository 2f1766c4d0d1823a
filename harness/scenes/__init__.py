"""Scenes: the paper's five models as procedural stand-ins, hard cases, and real mesh files.

`load_scene(name_or_path)` is the one entry point. Stand-ins (`STANDINS`) have the paper's triangle
counts (Table 2, read from configs/paper_reference.toml) times `scale`, are deterministic for a seed
and are cached on disk (`cache.py`); hard cases (`HARD_CASES`, each < 50 K triangles, `scale`
ignored) are rebuilt every time; a path ending in .ply/.obj/.stl/.glb/.gltf is read with trimesh
(`files.py`). Every mesh goes through `Mesh.checked`. What each stand-in imitates, and how, is
documented in `statues.py` and `gamelike.py`; `calibrate.py` (`harness calibrate`) compares their
grids with the paper's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError
from harness.paper_reference import paper_triangles
from harness.scenes.camera import Camera, fit_camera
from harness.scenes.mesh import Mesh

GENERATOR_VERSION = 2

STANDINS = ("fairy_forest", "conference", "buddha", "thai_statue", "lucy")
HARD_CASES = (
    "flat_plane",
    "single_triangle",
    "cell_plane_triangles",
    "needles_slivers",
    "zero_area",
    "watertight_sphere",
    "offset_1e6",
    "scaled_1e-6",
    "teapot_stadium",
)
SCENES = STANDINS + HARD_CASES

DESCRIPTIONS = {
    "fairy_forest": "Fairy Forest stand-in (game-like): a dense fairy, mushrooms and trees among grass "
    "blades and ferns on a coarse rolling ground inside low-poly rock walls",
    "conference": "Conference stand-in (game-like): rows of dense chairs around a long table in a "
    "room of huge wall, floor and ceiling triangles, with blinds, lamps and a plant",
    "buddha": "Happy Buddha stand-in (scan): one closed, carved seated figure, triangles of similar area",
    "thai_statue": "Thai Statue stand-in (scan): one closed, finely carved statue of stacked "
    "three-lobed tiers on a pedestal",
    "lucy": "Lucy stand-in (scan): one closed, carved standing winged figure, thin in depth",
}


@dataclass(frozen=True, eq=False)
class Scene:
    name: str
    mesh: Mesh
    camera: Camera
    description: str
    light: tuple[float, float, float]
    effects: tuple[str, ...] = ("diffuse",)
    kind: str = "stand-in"  # "stand-in", "hard case" or "file"
    scale: float = 1.0
    seed: int = 0
    cache_path: Path | None = None
    from_cache: bool = False  # True when this load read the cache instead of generating
    generation_seconds: float | None = None  # wall time of the generator (None when read from cache)
    extra: dict = field(default_factory=dict)


def _camera_and_light(name: str, mesh: Mesh) -> tuple[Camera, tuple[float, float, float]]:
    lo, hi = (b.astype(np.float64) for b in mesh.bounds)
    ext = hi - lo
    if name == "fairy_forest":
        cam = Camera((0.5, 7.5, 7.5), (0.0, 0.8, -1.5), (0.0, 1.0, 0.0), 55.0)
        return cam, (3.0, 12.0, 6.0)
    if name == "conference":
        cam = Camera((-13.5, 6.0, -8.5), (0.0, 1.8, 0.0), (0.0, 1.0, 0.0), 60.0)
        return cam, (0.0, 8.0, 0.0)
    if name in ("buddha", "thai_statue", "lucy"):
        # a square image of a tall statue: fitting the whole height leaves most of it empty, so the
        # framing is a close-up (margin < 1) that cuts some of the top and base to cover half or more
        view, margin = {
            "buddha": ((0.25, 0.1, 1.0), 0.7),
            "thai_statue": ((0.6, 0.1, 1.0), 0.8),
            "lucy": ((0.2, 0.05, 1.0), 0.75),
        }[name]
        cam = fit_camera(mesh.vertices, view, fov_deg=30.0, margin=margin)
    else:
        cam = fit_camera(mesh.vertices, (0.3, 0.35, 1.0), fov_deg=40.0, margin=1.05)
    eye = np.asarray(cam.eye)
    light = eye + np.array([-0.5, 1.0, 0.0]) * max(float(ext.max()), 1e-30)
    return cam, (float(light[0]), float(light[1]), float(light[2]))


def _generate_standin(name: str, n: int, rng: np.random.Generator, progress) -> tuple[np.ndarray, np.ndarray]:
    if name in ("buddha", "thai_statue", "lucy"):
        from harness.scenes.statues import statue

        v, f, _ = statue(name, n, rng, progress)
        return v, f
    from harness.scenes import gamelike

    v, f = getattr(gamelike, name)(n, rng, progress)
    return v.astype(np.float32), f.astype(np.uint32)


MIN_STANDIN_TRIANGLES = 1000  # below this a stand-in's shape no longer resembles its model


def check_standin_names(what: str, names) -> None:
    """Refuse any of `names` (the flag `what`'s) that is not a stand-in, before any work: a typo in
    the last name must not come after minutes of it."""
    for name in names:
        if name not in STANDINS:
            raise GridbenchError(f"{what}: {name!r} is not a stand-in; choose from {', '.join(STANDINS)}")


def standin_count(name: str, scale: float) -> int:
    return round(paper_triangles(name) * scale)


def check_standin_scale(what: str, name: str, scale: float) -> int:
    """A stand-in's triangle count at `scale`, refused below MIN_STANDIN_TRIANGLES (checked by
    the config before a run starts, and again when the scene is made)."""
    n = standin_count(name, scale)
    if n < MIN_STANDIN_TRIANGLES:
        raise GridbenchError(
            f"{what}: scale {scale:g} gives {n} triangles; use a scale of at least "
            f"{MIN_STANDIN_TRIANGLES / paper_triangles(name):.2g}"
        )
    return n


def _load_standin(name: str, scale: float, seed: int, cache: bool, progress: bool, steps) -> Scene:
    from harness.scenes import cache as sc

    if not (scale > 0 and np.isfinite(scale)):
        raise GridbenchError(f"scene {name}: scale must be a positive number, got {scale}")
    n = check_standin_scale(f"scene {name}", name, scale)
    from harness.limits import check_triangles

    check_triangles(f"scene {name}: scale {scale:g}", n, steps)
    path = sc.cache_path(name, GENERATOR_VERSION, scale, seed)
    hit = sc.load_cached(path) if cache else None
    gen_s = None
    if hit is not None:
        verts, faces, meta = hit
    else:
        if cache:
            sc.check_writable(path.parent)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=100, desc=f"generating {name} ({n:,} triangles)", unit="%", leave=False)

        def report(frac: float) -> None:
            if bar is not None:
                bar.update(max(0, int(100 * frac) - bar.n))

        t0 = time.perf_counter()
        try:
            verts, faces = _generate_standin(name, n, np.random.default_rng([seed, GENERATOR_VERSION]), report)
        except GridbenchError as e:
            raise GridbenchError(f"scene {name}: scale {scale:g}: {e}") from None
        gen_s = time.perf_counter() - t0
        if bar is not None:
            bar.close()
        meta = {"name": name, "version": GENERATOR_VERSION, "scale": scale, "seed": seed, "generation_seconds": gen_s}
        if cache:
            sc.store(path, verts, faces, meta)
            mapped = sc.load_cached(path)  # the file's pages in place of a private copy of the mesh
            if mapped is not None:
                verts, faces = mapped[0], mapped[1]
    mesh = Mesh.checked(name, verts, faces, source=f"stand-in {name} v{GENERATOR_VERSION} scale {scale} seed {seed}")
    cam, light = _camera_and_light(name, mesh)
    return Scene(
        name,
        mesh,
        cam,
        DESCRIPTIONS[name],
        light,
        kind="stand-in",
        scale=scale,
        seed=seed,
        cache_path=path if cache else None,
        from_cache=hit is not None,
        generation_seconds=gen_s,
        extra={"cached_generation_seconds": meta.get("generation_seconds")},
    )


def _load_hard_case(name: str, seed: int) -> Scene:
    from harness.scenes.hardcases import GENERATORS

    t0 = time.perf_counter()
    verts, faces, desc = GENERATORS[name](np.random.default_rng([seed, GENERATOR_VERSION]))
    gen_s = time.perf_counter() - t0
    mesh = Mesh.checked(name, verts, faces, source=f"hard case {name}")
    cam, light = _camera_and_light(name, mesh)
    return Scene(name, mesh, cam, desc, light, kind="hard case", seed=seed, generation_seconds=gen_s)


def load_scene(
    name_or_path: str,
    *,
    scale: float = 1.0,
    seed: int = 0,
    cache: bool = True,
    progress: bool = False,
    steps: tuple[str, ...] | None = None,
) -> Scene:
    """A stand-in, hard case or mesh file by name or path; see the module doc. A stand-in is
    refused where one of `steps` (harness.limits.STEPS, default all: a run's every step) would not
    fit this machine at its size; a caller that does its steps one at a time names only its own."""
    from harness.limits import check_seed
    from harness.scenes.files import is_mesh_path, load_mesh_file

    key = str(name_or_path)
    check_seed("seed", int(seed))
    if key in STANDINS:
        return _load_standin(key, float(scale), int(seed), cache, progress, steps)
    if key in HARD_CASES:
        return _load_hard_case(key, int(seed))
    if is_mesh_path(key):
        mesh = load_mesh_file(key)
        cam, light = _camera_and_light(mesh.name, mesh)
        return Scene(mesh.name, mesh, cam, f"mesh file {key}", light, kind="file")
    raise GridbenchError(
        f"unknown scene {key!r}: known scenes are {', '.join(SCENES)}, "
        f"or a mesh file path ending in .ply, .obj, .stl, .glb or .gltf"
    )


def scene_memory_bytes(mesh: Mesh) -> int:
    return sum(mesh.memory_bytes().values())
