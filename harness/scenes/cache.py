"""On-disk cache of generated scenes: `<repo>/.cache/scenes/` or `$GRIDBENCH_CACHE`.

One uncompressed `.npz` per (generator version, name, scale, seed), so a second run memory-maps
nothing clever but reads ~24 bytes per triangle at disk speed (Lucy: 0.5 GB in a few seconds).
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
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return z["vertices"], z["faces"], json.loads(str(z["meta"]))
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
