"""Real meshes from PLY, OBJ, STL and glTF files (the paper's own models, when a user has them).

The file is read with trimesh without processing (`process=False`, `maintain_order=True`), so its
vertices and faces keep the file's order and nothing is merged or dropped; a multi-part glTF is
concatenated in the file's node order. Vertex normals are kept when the file stores them (they cost
12 bytes per vertex in the paper's scene memory) and never computed. Polygon faces are triangulated
by trimesh as a fan. A missing, unreadable or corrupt file, or one without triangles (a point cloud,
lines), raises `GridbenchError` naming the file; what trimesh would accept in silence (OBJ index 0,
PLY counts that do not match, float indices, a broken glTF, a truncated STL) is checked first by
`filecheck`, and faces with fewer than three corners are dropped with a warning.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.errors import GridbenchError, warn
from harness.scenes.filecheck import check_file
from harness.scenes.mesh import Mesh

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".gltf")


def is_mesh_path(name: str) -> bool:
    return Path(name).suffix.lower() in MESH_SUFFIXES


def _file_normals(tm) -> np.ndarray | None:
    """Vertex normals only if the file had them (trimesh caches loaded normals, computes others lazily)."""
    cached = getattr(tm, "_cache", None)
    try:
        n = cached["vertex_normals"] if cached is not None else None
    except KeyError:
        n = None
    if n is None:
        return None
    n = np.asarray(n)
    return n if n.shape == tm.vertices.shape else None


def load_mesh_file(path: str | Path) -> Mesh:
    import trimesh

    p = Path(path)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise GridbenchError(f"{p}: unsupported mesh file type {p.suffix!r}; use one of {', '.join(MESH_SUFFIXES)}")
    if not p.is_file():
        raise GridbenchError(f"{p}: mesh file not found")
    try:
        notes = check_file(p)  # what trimesh would accept in silence (harness.scenes.filecheck)
    except OSError as exc:
        raise GridbenchError(f"{p}: cannot read mesh file: {exc.strerror}") from None
    for note in notes:
        warn(note)
    try:
        loaded = trimesh.load(str(p), process=False, maintain_order=True)
    except Exception as exc:  # trimesh raises anything from ValueError to struct.error on bad bytes
        raise GridbenchError(f"{p}: cannot read mesh file ({type(exc).__name__}: {exc})") from None
    tm: object = loaded  # whatever the file holds, checked to be a triangle mesh below
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)] if loaded.geometry else []
        if not geoms:
            raise GridbenchError(f"{p}: the file holds no triangle mesh")
        if len(geoms) == 1:
            tm = geoms[0]
        else:
            normals = [n for g in geoms if (n := _file_normals(g)) is not None]
            verts = np.concatenate([g.vertices for g in geoms])
            offs = np.cumsum([0] + [len(g.vertices) for g in geoms[:-1]])
            faces = np.concatenate([g.faces + o for g, o in zip(geoms, offs, strict=False)])
            nrm = np.concatenate(normals) if len(normals) == len(geoms) else None  # all or none
            return Mesh.checked(p.stem, verts, faces, nrm, source=str(p))
    if not isinstance(tm, trimesh.Trimesh):
        kind = type(tm).__name__
        raise GridbenchError(f"{p}: the file holds a {kind}, not a triangle mesh (no faces)")
    if len(tm.faces) == 0:
        raise GridbenchError(f"{p}: the file has no triangles")
    return Mesh.checked(p.stem, tm.vertices, tm.faces, _file_normals(tm), source=str(p))
