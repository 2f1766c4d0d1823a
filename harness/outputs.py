"""Output files: checked before the work, written whole or not at all.

Every command that writes a file the user named (`--out`, `--exr`, `--export`, `--json`,
`--results`, `--to`) calls `check_output` before it starts, so a missing folder, a directory in
the way or a folder that refuses writes is one line naming the path, not a traceback after
minutes of work. The writes themselves go through `atomic_write` (or `write_all` for several files
of one result): a hidden temporary file in the target's folder, renamed over the target once
complete, and removed on any failure, so no temporary file outlives an error and no reader sees
a partial file.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from harness.errors import GridbenchError

Writer = Callable[[Path], object]  # writes the whole content to the path it is given; what it returns is unused


def temp_path(path: Path) -> Path:
    """The hidden temporary name beside `path`; it keeps the suffix (image writers pick the format by it)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")


def check_output(path, what: str = "output") -> Path:
    """`path` as a Path if a file can be written there now; otherwise GridbenchError naming it.

    The folder must exist (nothing is created behind the user's back), the path must not be a
    folder, and a probe file must be creatable in the folder (permissions, read-only mounts and
    full quotas all show here, also for root, for whom permission bits say nothing)."""
    if path is None or str(path) == "":
        raise GridbenchError(f"{what}: empty path")
    p = Path(path)
    if p.is_dir():
        raise GridbenchError(f"{what} {p}: is a folder; give a file name")
    folder = p.parent
    if not folder.exists():
        raise GridbenchError(f"{what} {p}: folder {folder} does not exist")
    if not folder.is_dir():
        raise GridbenchError(f"{what} {p}: {folder} is not a folder")
    probe = temp_path(p)
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:  # a stale temporary of this very process id: writable folder
        pass
    except OSError as exc:
        raise GridbenchError(f"{what} {p}: cannot write in {folder}: {exc.strerror}") from None
    return p


def check_folder(path, what: str = "folder") -> Path:
    """A folder that outputs go into: created if missing (with its parents), refused if a file is in
    the way or it cannot be written."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise GridbenchError(f"{what} {p}: is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GridbenchError(f"{what} {p}: cannot create the folder: {exc.strerror}") from None
    check_output(p / "probe", what)
    return p


def write_all(items: list[tuple[object, Writer]], what: str = "output") -> list[Path]:
    """Write every (path, writer) pair to its temporary file, then rename them all into place:
    a failure while writing leaves none of them changed and no temporary file behind."""
    targets = [(check_output(path, what), write) for path, write in items]
    temps: list[Path] = []
    try:
        for path, write in targets:
            tmp = temp_path(path)
            temps.append(tmp)
            try:
                write(tmp)
            except OSError as exc:
                raise GridbenchError(f"{what} {path}: cannot write: {exc.strerror or exc}") from None
        for (path, _), tmp in zip(targets, temps, strict=False):
            os.replace(tmp, path)
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
    return [path for path, _ in targets]


def atomic_write(path, write: Writer, what: str = "output") -> Path:
    """Write one file through a temporary beside it (see `write_all`)."""
    return write_all([(path, write)], what)[0]
