"""Frame images through OpenImageIO: an 8-bit PNG of the shaded frame and a float EXR with depth
(t, inf on a miss) and triangle id (-1 on a miss, stored as float: exact below 2^24) channels.
Both are written to a temporary name in the target folder and renamed (harness.outputs), so a
reader never sees a partial file; a frame's PNG and EXR are renamed together or not at all.
Where OpenImageIO is absent (an optional part, harness.optional), PNGs are written with Pillow
(matplotlib's own image library), so a run's Figure 1 does not need it; EXR files do."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError
from harness.outputs import atomic_write, check_output


def _writer(pixels: np.ndarray, fmt, channels: list[str] | None = None):
    """A function writing `pixels` to the path it is given (the format follows its suffix)."""

    def write(path: Path) -> None:
        import OpenImageIO as oiio

        h, w, c = pixels.shape
        spec = oiio.ImageSpec(w, h, c, fmt)
        if channels:
            spec.channelnames = tuple(channels)
        out = oiio.ImageOutput.create(str(path))
        if out is None or not out.open(str(path), spec):
            raise GridbenchError(f"{path}: cannot write image: {oiio.geterror()}")
        ok = out.write_image(np.ascontiguousarray(pixels))
        ok = out.close() and ok
        if not ok:
            reason = oiio.geterror()
            if not reason:
                _raise_disk_error(path, pixels.nbytes)
            raise GridbenchError(f"{path}: writing the image failed: {reason or 'OpenImageIO gave no reason'}")

    return write


def _raise_disk_error(path: Path, nbytes: int) -> None:
    """OpenImageIO fails a write to a full or read-only disk without the errno: write as many
    bytes beside the image ourselves and raise the OSError that gives (harness.outputs names the
    target with its errno text); return if that write succeeds."""
    probe = path.with_name(path.name + ".probe")
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            left = memoryview(bytes(min(nbytes, 1 << 26)))
            while left:  # a short write on a nearly full disk: the next one says why
                left = left[os.write(fd, left) :]
            os.fsync(fd)
        finally:
            os.close(fd)
    finally:
        probe.unlink(missing_ok=True)


def check_image_path(path, what: str = "image", inputs=()) -> Path:
    """Before the work: the path is writable, none of `inputs` (harness.outputs.check_output),
    and OpenImageIO has a writer for its suffix."""
    import OpenImageIO as oiio

    p = check_output(path, what, inputs)
    if not p.suffix or oiio.ImageOutput.create(str(p)) is None:
        oiio.geterror()  # clear it
        raise GridbenchError(f"{what} {p}: no image format for suffix {p.suffix or '(none)'!r}; use .png or .exr")
    return p


def png_writer(rgba: np.ndarray):
    """RGB only: frames are opaque, and an alpha channel would make readers (un)premultiply."""
    rgb = np.ascontiguousarray(np.asarray(rgba, np.uint8)[..., :3])
    try:
        import OpenImageIO as oiio
    except ImportError:
        return _pillow_png_writer(rgb)
    return _writer(rgb, oiio.UINT8, ["R", "G", "B"])


def _pillow_png_writer(rgb: np.ndarray):
    """The same 8-bit RGB PNG through Pillow, for an environment without OpenImageIO."""
    from PIL import Image

    def write(path: Path) -> None:
        try:
            Image.fromarray(rgb).save(path, format="PNG")
        except OSError as e:
            raise GridbenchError(f"{path}: cannot write image: {e}") from None

    return write


def exr_writer(depth: np.ndarray, prim: np.ndarray):
    import OpenImageIO as oiio

    px = np.stack([np.asarray(depth, np.float32), np.asarray(prim, np.float32)], axis=-1)
    return _writer(px, oiio.FLOAT, ["Z", "id"])


def write_png(path, rgba: np.ndarray) -> None:
    atomic_write(path, png_writer(rgba), "image")


def write_exr(path, depth: np.ndarray, prim: np.ndarray) -> None:
    atomic_write(path, exr_writer(depth, prim), "image")


def read_image(path) -> tuple[np.ndarray, list[str]]:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise GridbenchError(f"{path}: cannot read image: {oiio.geterror()}")
    px = inp.read_image()
    names = list(inp.spec().channelnames)
    inp.close()
    if px is None:  # the header opened but the pixels did not decode (a truncated file)
        raise GridbenchError(f"{path}: cannot read the image's pixels: {oiio.geterror()}")
    return px, names
