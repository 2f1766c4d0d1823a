"""What trimesh accepts from a mesh file without a word, checked before it reads the file.

trimesh is lenient: an OBJ face `f 0 1 2` (OBJ indices start at 1) becomes a degenerate triangle,
an ASCII PLY face that declares 255 indices but lists 3 is taken as a triangle, float indices are
truncated, faces with fewer than three corners vanish, a glTF whose JSON is broken is reported as
a missing `model.gltf`, and a truncated binary STL falls through to the ASCII reader (which then
asks for a module that is not installed). `check_file` reads the text formats (OBJ, ASCII PLY),
the glTF JSON and the binary STL's size itself: what makes the mesh wrong raises GridbenchError
naming the file, line and value; faces that are dropped but leave the rest right are returned as
warnings for the caller to print.
"""

from __future__ import annotations

import json
from pathlib import Path

from harness.errors import GridbenchError

MAX_SHOWN = 1  # first offending line named in a warning


def _int_token(where: str, tok: str, what: str) -> int:
    try:
        return int(tok)
    except ValueError:
        pass
    try:
        x = float(tok)
    except ValueError:
        raise GridbenchError(f"{where}: {what} {tok!r} is not a number") from None
    if not x.is_integer():
        raise GridbenchError(f"{where}: {what} {tok!r} is not an integer")
    return int(x)


def _check_text_line(path: Path, n: int, raw: bytes, kind: str) -> None:
    """A text format's line is UTF-8 without NUL bytes: binary data is not the format (trimesh
    would guess an encoding with a module that is not installed, and say only that)."""
    try:
        if b"\0" in raw:
            raise ValueError
        raw.decode("utf-8")
    except ValueError:
        raise GridbenchError(f"{path}, line {n}: binary data, not text: not a valid {kind} file") from None


def check_obj(path: Path) -> list[str]:
    dropped, first, verts = 0, None, 0
    with open(path, "rb") as fh:
        for n, raw in enumerate(fh, 1):
            _check_text_line(path, n, raw, "OBJ")
            if raw.startswith(b"v ") or raw.startswith(b"v\t"):
                verts += 1
                continue
            if not raw.startswith(b"f ") and not raw.startswith(b"f\t"):
                continue
            corners = raw.split(b"#", 1)[0].split()[1:]
            for c in corners:
                tok = c.split(b"/", 1)[0].decode("ascii", "replace")
                idx = _int_token(f"{path}, line {n}", tok, "face index")
                if idx == 0:
                    raise GridbenchError(
                        f"{path}, line {n}: face index 0: OBJ indices start at 1 (negative ones count back)"
                    )
                if idx < -verts:
                    raise GridbenchError(
                        f"{path}, line {n}: face index {idx} counts back past the {verts} vertices defined before it"
                    )
            if len(corners) < 3:
                dropped += 1
                first = first or n
    if dropped:
        return [f"{path}: {dropped} face(s) with fewer than 3 corners dropped (first at line {first})"]
    return []


def _ply_header(fh) -> tuple[str, list[tuple[str, int, list[tuple]]], int]:
    """(format, [(element, count, [property ...])], lines read) of a PLY header."""
    fmt, n = "", 0
    elements: list[tuple[str, int, list[tuple]]] = []
    for raw in fh:
        n += 1
        words = raw.decode("ascii", "replace").split()
        if not words:
            continue
        if words[0] == "format" and len(words) > 1:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            elements.append((words[1], int(words[2]) if words[2].isdigit() else -1, []))
        elif words[0] == "property" and elements:
            elements[-1][2].append(tuple(words[1:]))
        elif words[0] == "end_header":
            return fmt, elements, n
    return fmt, elements, n


def check_ply(path: Path) -> list[str]:
    with open(path, "rb") as fh:
        if fh.readline().strip() != b"ply":
            return []  # trimesh says what is wrong with it
        fmt, elements, line = _ply_header(fh)
        if fmt != "ascii":
            return []  # binary PLY: counts are bytes, trimesh checks them
        dropped, first = 0, None
        for name, count, props in elements:
            lists = [i for i, p in enumerate(props) if p and p[0] == "list"]
            check = name == "face" and len(lists) == 1 and count >= 0
            for _ in range(max(count, 0)):
                raw = fh.readline()
                line += 1
                if not check:
                    continue
                where = f"{path}, line {line}"
                toks = raw.split()
                at = lists[0]  # scalar properties before the list take one token each
                if len(toks) <= at:
                    raise GridbenchError(f"{where}: face has {len(toks)} values, expected at least {at + 1}")
                k = _int_token(where, toks[at].decode("ascii", "replace"), "index count")
                listed = len(toks) - at - 1 - (len(props) - at - 1)
                if listed != k:
                    raise GridbenchError(f"{where}: face declares {k} indices but lists {listed}")
                for t in toks[at + 1 : at + 1 + k]:
                    _int_token(where, t.decode("ascii", "replace"), "face index")
                if k < 3:
                    dropped += 1
                    first = first or line
    if dropped:
        return [f"{path}: {dropped} face(s) with fewer than 3 corners dropped (first at line {first})"]
    return []


def check_gltf(path: Path) -> list[str]:
    try:
        doc = json.loads(path.read_bytes())
    except UnicodeDecodeError as exc:
        raise GridbenchError(f"{path}: not a glTF file (not UTF-8 JSON at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise GridbenchError(
            f"{path}, line {exc.lineno}: not valid glTF JSON ({exc.msg}, column {exc.colno})"
        ) from None
    if not isinstance(doc, dict):
        raise GridbenchError(f"{path}: not a glTF file (the JSON is not an object)")
    for i, b in enumerate(doc.get("buffers") or []):
        uri = b.get("uri") if isinstance(b, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:") and not (path.parent / uri).is_file():
            raise GridbenchError(f"{path}: buffers[{i}].uri {uri!r}: file {path.parent / uri} not found")
    return []


def check_stl(path: Path) -> list[str]:
    data_size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(84)
    if head[:5].lower() == b"solid" and b"\0" not in head:
        return []  # ASCII STL
    if len(head) < 84:
        raise GridbenchError(f"{path}: truncated binary STL: {len(head)} bytes, its header alone is 84")
    n = int.from_bytes(head[80:84], "little")
    want = 84 + 50 * n
    if data_size != want:
        raise GridbenchError(
            f"{path}: binary STL header says {n} triangles ({want} bytes) but the file has "
            f"{data_size} bytes (truncated or corrupt)"
        )
    return []


CHECKS = {".obj": check_obj, ".ply": check_ply, ".gltf": check_gltf, ".stl": check_stl}


def check_file(path: Path) -> list[str]:
    """Raise for what would make the mesh wrong; return warnings for faces that are dropped."""
    check = CHECKS.get(Path(path).suffix.lower())
    return check(Path(path)) if check else []
