"""On-disk cache of generated scenes: `<repo>/.cache/scenes/` or `$GRIDBENCH_CACHE`.

One uncompressed `.npz` per (generator version, name, scale, seed); a second run memory-maps its
vertices and faces straight from the file (`mapped_member`), so a scene costs page cache, not a
private copy, and its pages come in as the build first reads them.
Writes go to a temporary file in the same folder and are renamed into place, so a reader never
sees half a file and two writers never corrupt each other (the last rename wins, both identical).
A file that does not load is treated as a miss and rewritten. A cache folder that cannot be
written (a file in its place, a read-only mount, a full disk) is an error naming
GRIDBENCH_CACHE and the reason, not a traceback.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from harness import ROOT
from harness.errors import GridbenchError


def cache_dir() -> Path:
    env = os.environ.get("GRIDBENCH_CACHE")
    d = Path(env) if env else ROOT / ".cache" / "scenes"
    if d.exists() and not d.is_dir():
        raise GridbenchError(f"{_name(d)}: is a file, not a folder; point GRIDBENCH_CACHE at a folder")
    return d


def _name(d: Path) -> str:
    return f"GRIDBENCH_CACHE={d}" if os.environ.get("GRIDBENCH_CACHE") else f"scene cache {d}"


def cache_key(name: str, version: int, scale: float, seed: int) -> str:
    return f"{name}-v{version}-scale{scale:.6g}-seed{seed}"


def cache_path(name: str, version: int, scale: float, seed: int) -> Path:
    return cache_dir() / f"{cache_key(name, version, scale, seed)}.npz"


def load_cached(path: Path) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """(vertices, faces, meta) of a cached stand-in, the arrays memory-mapped from the file (the
    page cache holds them, and only the pages read), or None where the file does not load."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = [mapped_member(path, z.zip, name) for name in ("vertices", "faces")]
            return arrays[0], arrays[1], meta
    except Exception:  # truncated or foreign file: regenerate
        return None


def check_writable(folder: Path) -> None:
    """Before a scene is generated (minutes for the largest): the cache can take it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise GridbenchError(f"{_name(folder)}: cannot write the scene cache: {exc.strerror or exc}") from None


def mapped_member(path: Path, archive: zipfile.ZipFile, name: str) -> np.ndarray:
    """The `.npy` member `name` of an uncompressed `.npz` as a read-only memory map (a mesh is
    never written), or read as usual where it is compressed."""
    info = archive.getinfo(f"{name}.npy")
    if info.compress_type != zipfile.ZIP_STORED:
        with archive.open(info) as fh:
            return np.lib.format.read_array(fh, allow_pickle=False)
    with open(path, "rb") as fh:
        fh.seek(info.header_offset)
        local = fh.read(30)  # the member's local header: its name and extra field lengths at 26 and 28
        name_len, extra_len = int.from_bytes(local[26:28], "little"), int.from_bytes(local[28:30], "little")
        fh.seek(info.header_offset + 30 + name_len + extra_len)
        version = np.lib.format.read_magic(fh)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = read_header(fh)
        offset = fh.tell()
    if not shape or 0 in shape:
        return np.zeros(shape, dtype)
    return np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran else "C")


def store(path: Path, vertices: np.ndarray, faces: np.ndarray, meta: dict) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise GridbenchError(f"{_name(path.parent)}: cannot write the scene cache: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, vertices=vertices, faces=faces, meta=np.array(json.dumps(meta)))
        os.replace(tmp, path)
    except OSError as exc:
        raise GridbenchError(f"{_name(path.parent)}: cannot write {path.name}: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
