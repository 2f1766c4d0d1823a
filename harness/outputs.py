"""Output files: checked before the work, written whole or not at all.

Every command that writes a file the user named (`--out`, `--exr`, `--export`, `--json`,
`--results`, `--to`) calls `check_output` before it starts, so a missing folder, a directory in
the way or a folder that refuses writes is one line naming the path, not a traceback after
minutes of work. The writes themselves go through `atomic_write` (or `write_all` for several files
of one result): a hidden temporary file in the target's folder, renamed over the target once
complete, and removed on any failure, so no temporary file outlives an error and no reader sees
a partial file.

An output never destroys an input or something that is not a file: `check_output` is also told the
command's inputs (`inputs=`), and refuses an output that is one of them by resolved path or by
inode (a hard link, a symlink), and an existing target that is not a regular file (a device node,
a FIFO, a socket): the rename would replace a device such as /dev/full by a regular file.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Iterable
from pathlib import Path

from harness.errors import GridbenchError

Writer = Callable[[Path], object]  # writes the whole content to the path it is given; what it returns is unused


def temp_path(path: Path) -> Path:
    """The hidden temporary name beside `path`; it keeps the suffix (image writers pick the format by it)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")


def _same_file(out: Path, inp: Path) -> bool:
    """Whether writing `out` would replace `inp`: the same resolved path, or the same inode."""
    if out.resolve() == inp.resolve():
        return True
    try:
        a, b = os.stat(out), os.stat(inp)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def check_not_an_input(path, what: str, inputs: Iterable[tuple[str, str | os.PathLike | None]]) -> None:
    """GridbenchError if the output `path` is one of the command's inputs, given as (flag, path)
    pairs; an input that is not an existing file (a scene name) is skipped."""
    out = Path(path)
    for flag, inp in inputs:
        if inp is None or str(inp) == "" or not Path(inp).exists():
            continue
        if _same_file(out, Path(inp)):
            raise GridbenchError(f"{what} {out}: is the same file as {flag} {inp}; writing it would destroy the input")


def check_output(path, what: str = "output", inputs: Iterable[tuple[str, str | os.PathLike | None]] = ()) -> Path:
    """`path` as a Path if a file can be written there now; otherwise GridbenchError naming it.

    The folder must exist (nothing is created behind the user's back), the path must be new or a
    regular file (not a folder, a device, a FIFO), it must not be one of `inputs` ((flag, path)
    pairs, see `check_not_an_input`), and a probe file must be creatable in the folder
    (permissions, read-only mounts and full quotas all show here, also for root, for whom
    permission bits say nothing)."""
    if path is None or str(path) == "":
        raise GridbenchError(f"{what}: empty path")
    p = Path(path)
    if p.is_dir():
        raise GridbenchError(f"{what} {p}: is a folder; give a file name")
    if p.exists() and not stat.S_ISREG(os.stat(p).st_mode):
        raise GridbenchError(f"{what} {p}: is not a regular file (a device, FIFO or socket); give a file name")
    check_not_an_input(p, what, inputs)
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
