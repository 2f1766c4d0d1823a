"""Frame images through OpenImageIO: an 8-bit PNG of the shaded frame and a float EXR with depth
(t, inf on a miss) and triangle id (-1 on a miss, stored as float: exact below 2^24) channels.
Both are written to a temporary name in the target folder and renamed, so a reader never sees a
partial file."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError


def _write(path: Path, pixels: np.ndarray, fmt, channels: list[str] | None = None) -> None:
    import OpenImageIO as oiio

    path = Path(path)
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if channels:
        spec.channelnames = tuple(channels)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        raise GridbenchError(f"{path}: cannot write image: {oiio.geterror()}")
    ok = out.write_image(np.ascontiguousarray(pixels))
    out.close()
    if not ok:
        tmp.unlink(missing_ok=True)
        raise GridbenchError(f"{path}: writing the image failed: {oiio.geterror()}")
    os.replace(tmp, path)


def write_png(path, rgba: np.ndarray) -> None:
    """RGB only: frames are opaque, and an alpha channel would make readers (un)premultiply."""
    import OpenImageIO as oiio
    _write(path, np.ascontiguousarray(np.asarray(rgba, np.uint8)[..., :3]), oiio.UINT8, ["R", "G", "B"])


def write_exr(path, depth: np.ndarray, prim: np.ndarray) -> None:
    import OpenImageIO as oiio
    px = np.stack([np.asarray(depth, np.float32), np.asarray(prim, np.float32)], axis=-1)
    _write(path, px, oiio.FLOAT, ["Z", "id"])


def read_image(path) -> tuple[np.ndarray, list[str]]:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise GridbenchError(f"{path}: cannot read image: {oiio.geterror()}")
    px = inp.read_image()
    names = list(inp.spec().channelnames)
    inp.close()
    return px, names
