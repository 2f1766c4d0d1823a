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
    page cache holds them, and only the pages read), or None where the file does not load. A file
    written before its members were aligned (`write_aligned_npz`) is rewritten aligned once."""
    hit = _mapped(path)
    if hit is not None and any(isinstance(a, np.memmap) and a.ctypes.data % ALIGN for a in hit[:2]):
        try:
            store(path, *hit)
        except GridbenchError:  # a cache that cannot be written (read-only): read as it is
            return hit
        hit = _mapped(path)
    return hit


def _mapped(path: Path) -> tuple[np.ndarray, np.ndarray, dict] | None:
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


ALIGN = 64  # where each member's array data starts in the file (npy headers end at a multiple of 64)
_PAD_FIELD = 0xD935  # the extra-field id zipalign uses for padding; readers skip unknown fields


def write_aligned_npz(fh, arrays: dict[str, np.ndarray]) -> None:
    """An uncompressed `.npz`, as `np.savez` writes it, but with each member's local header padded
    (an extra field) so that its array data starts at a multiple of ALIGN in the file: a memory map
    of it is then aligned like an allocation, so Embree can read the faces in place (it refuses
    unaligned buffers) and the kernels' uploads copy from aligned pages."""
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            array = np.asanyarray(array)
            header = len(_npy_header(array))
            # local header 30 B + name + extra (ours, then zipfile's 20 B zip64 field) + npy header
            fixed = fh.tell() + 30 + len(info.filename.encode()) + 4 + 20 + header
            info.extra = _PAD_FIELD.to_bytes(2, "little") + ((-fixed) % ALIGN).to_bytes(2, "little")
            info.extra += bytes((-fixed) % ALIGN)
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)


def _npy_header(array: np.ndarray) -> bytes:
    import io

    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(out, np.lib.format.header_data_from_array_1_0(array))
    return out.getvalue()


def store(path: Path, vertices: np.ndarray, faces: np.ndarray, meta: dict) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise GridbenchError(f"{_name(path.parent)}: cannot write the scene cache: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write_aligned_npz(fh, {"vertices": vertices, "faces": faces, "meta": np.array(json.dumps(meta))})
        os.replace(tmp, path)
    except OSError as exc:
        raise GridbenchError(f"{_name(path.parent)}: cannot write {path.name}: {exc.strerror or exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
