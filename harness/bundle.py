"""The GPU bundle (`make gpu-bundle`, `python -m harness bundle`): the wheels a run needs that a
bare GPU image lacks, for that image's interpreter, in one folder small enough to travel with the
working tree.

The GPU machines this project may be lent have CPython 3.12 with numpy, pandas, matplotlib, scipy,
pytest, pytest-xdist, cmake, nanobind and scikit-build-core (`IMAGE`), no package registry, and room
for 64 MiB with the working tree. `make_bundle` resolves, with pip and for the target interpreter
(`Target`: Python version, manylinux glibc, x86-64), the image's packages together with what a run
imports beyond them (`REQUIRED`: pyopencl, whose own dependencies come along, and tqdm), then each
optional part in turn (`OPTIONAL`: embreex, for the oracle and the C++ peer built against it;
OpenImageIO; trimesh, for mesh-file scenes), each at the version requirements.txt pins. The bundle
is every wheel of that resolution the image's own packages do not already need, downloaded with
`pip download --no-deps`. An optional part whose wheels would take the bundle over its budget is
left out (a run then says it went without it: harness.optional); required wheels over the budget
are an error. The budget is what may travel (64 MiB) less the tracked working tree, which travels
too.

The folder holds the wheels, `requirements.txt` (every wheel, pinned: what `.ci/gpu-run` installs
with `pip install --no-index --no-deps`) and `manifest.json` (the target, the wheels and their
bytes, each optional part included or why not).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from harness import ROOT
from harness.errors import GridbenchError

MIB = 2**20
BUDGET_MIB = 64.0
IMAGE = ("numpy", "pandas", "matplotlib", "scipy", "pytest", "pytest-xdist", "cmake", "nanobind", "scikit-build-core")
REQUIRED = ("pyopencl", "tqdm")
# name -> (its packages, what a run does with it), in the order they are tried against the budget
OPTIONAL = {
    "embree": (("embreex",), "the Embree oracle and the C++ Embree peer (built against embreex's libembree4)"),
    "images": (("OpenImageIO",), "OpenImageIO's image writer (EXR files; PNGs fall back to Pillow)"),
    "meshes": (("trimesh",), "scenes given as mesh files (.ply, .obj, ...)"),
}
MANIFEST = "manifest.json"
REQUIREMENTS = "requirements.txt"


def canonical(name: str) -> str:
    """A distribution name as pip compares them (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


@dataclass(frozen=True)
class Target:
    """The interpreter a bundle is for: CPython `python` (e.g. "3.12") on x86-64 Linux with glibc
    `glibc` or newer (manylinux wheels up to that glibc are accepted)."""

    python: str = "3.12"
    glibc: str = "2.28"

    def __post_init__(self) -> None:
        if not re.fullmatch(r"3\.\d+", self.python):
            raise GridbenchError(f"bundle target Python {self.python!r}: expected 3.N (e.g. 3.12)")
        if not re.fullmatch(r"2\.\d+", self.glibc) or int(self.glibc.split(".")[1]) < 17:
            raise GridbenchError(f"bundle target glibc {self.glibc!r}: expected 2.N with N >= 17 (e.g. 2.28)")

    def platforms(self) -> list[str]:
        """Every manylinux tag such a machine runs: pip takes each --platform literally."""
        newest = int(self.glibc.split(".")[1])
        tags = [f"manylinux_2_{n}_x86_64" for n in range(newest, 16, -1)]
        return [*tags, "manylinux2014_x86_64", "manylinux2010_x86_64", "manylinux1_x86_64"]

    def pip_args(self) -> list[str]:
        plat = [a for p in self.platforms() for a in ("--platform", p)]
        return ["--python-version", self.python, *plat, "--only-binary=:all:", "--implementation", "cp"]

    def markers(self) -> dict[str, str]:
        """The environment markers of the target, for the dependencies of the resolution."""
        return {
            "python_version": self.python,
            "python_full_version": f"{self.python}.0",
            "implementation_name": "cpython",
            "implementation_version": f"{self.python}.0",
            "platform_python_implementation": "CPython",
            "os_name": "posix",
            "sys_platform": "linux",
            "platform_system": "Linux",
            "platform_machine": "x86_64",
            "platform_release": "",
            "platform_version": "",
        }


def pins(path: Path = ROOT / "requirements.txt") -> dict[str, str]:
    """canonical name -> requirement ("pyopencl==2026.1.5") from the project's pinned requirements."""
    out = {}
    for line in path.read_text().splitlines():
        req = line.split("#", 1)[0].strip()
        if req:
            out[canonical(re.split(r"[=<>!~\[; ]", req, maxsplit=1)[0])] = req
    return out


def pinned(names, pin: dict[str, str]) -> list[str]:
    """The requirement of each name: its pin where requirements.txt has one, else the bare name."""
    return [pin.get(canonical(n.split("==")[0]), n) for n in names]


def _pip(*args: str) -> None:
    cmd = [sys.executable, "-m", "pip", *args]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-3:])
        raise GridbenchError(f"pip {args[0]} failed ({' '.join(cmd[3:6])} ...): {tail}")


def resolve(target: Target, requirements: list[str]) -> dict[str, dict]:
    """canonical name -> pip's metadata of every distribution the requirements resolve to for the
    target (pip install --dry-run --report: nothing installed, metadata only where the index has it)."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        _pip(
            "install", "--dry-run", "--ignore-installed", "--quiet", "--report", str(report),
            "--target", str(Path(tmp) / "target"), *target.pip_args(), *requirements,
        )  # fmt: skip
        items = json.loads(report.read_text())["install"]
    return {canonical(i["metadata"]["name"]): i["metadata"] for i in items}


def closure(roots, metadata: dict[str, dict], markers: dict[str, str]) -> set[str]:
    """The canonical names of `roots` and of everything they depend on in a resolution (`metadata`
    from `resolve`), following each Requires-Dist whose marker holds on the target."""
    from packaging.requirements import Requirement

    seen: set[tuple[str, str]] = set()
    todo = [(canonical(req.name), e) for req in map(Requirement, roots) for e in ("", *req.extras)]
    names: set[str] = set()
    while todo:
        name, extra = todo.pop()
        if (name, extra) in seen or name not in metadata:
            continue
        seen.add((name, extra))
        names.add(name)
        for text in metadata[name].get("requires_dist") or []:
            req = Requirement(text)
            if req.marker is None or req.marker.evaluate({**markers, "extra": extra}):
                dep = canonical(req.name)
                todo += [(dep, e) for e in ("", *req.extras)]
    return names


def groups(
    metadata: dict[str, dict], markers: dict[str, str], required: list[str], optional: dict[str, list[str]]
) -> tuple[list[str], dict[str, list[str]]]:
    """The bundle's distributions: those the required packages need beyond the image's, then for
    each optional part those it adds to everything before it (sorted canonical names)."""
    have = closure(IMAGE, metadata, markers)
    need = sorted(closure(required, metadata, markers) - have)
    have |= set(need)
    parts = {}
    for part, reqs in optional.items():
        parts[part] = sorted(closure(reqs, metadata, markers) - have)
        have |= set(parts[part])
    return need, parts


def choose(required_bytes: int, part_bytes: dict[str, int], budget: int) -> tuple[list[str], dict[str, str]]:
    """Which optional parts fit: each in turn while the bundle stays within the budget. Returns the
    included parts and, for each left out, why; required wheels over the budget are an error."""
    if required_bytes > budget:
        raise GridbenchError(
            f"gpu-bundle: the required wheels take {required_bytes / MIB:.1f} MiB, over the budget of "
            f"{budget / MIB:.1f} MiB"
        )
    total, included, left = required_bytes, [], {}
    for part, nbytes in part_bytes.items():
        if total + nbytes <= budget:
            total += nbytes
            included.append(part)
        else:
            left[part] = f"{nbytes / MIB:.1f} MiB would take the bundle to {(total + nbytes) / MIB:.1f} MiB"
    return included, left


def tracked_bytes(root: Path = ROOT) -> int:
    """Bytes of the files git tracks under root (what travels beside the bundle); 0 outside git."""
    try:
        files = subprocess.run(
            ["git", "ls-files", "-z"], cwd=root, capture_output=True, check=True, timeout=30
        ).stdout.split(b"\0")
    except (OSError, subprocess.SubprocessError):
        return 0
    return sum(p.stat().st_size for f in files if f and (p := root / f.decode()).is_file())


def _download(target: Target, metadata: dict[str, dict], names: list[str], into: Path) -> dict[str, int]:
    """The wheels of these distributions at their resolved versions; file name -> bytes."""
    if not names:
        return {}
    into.mkdir(parents=True, exist_ok=True)
    before = {p.name for p in into.iterdir()}
    reqs = [f"{metadata[n]['name']}=={metadata[n]['version']}" for n in names]
    _pip("download", "--quiet", "--no-deps", "--dest", str(into), *target.pip_args(), *reqs)
    return {p.name: p.stat().st_size for p in into.iterdir() if p.name not in before}


def make_bundle(
    out: Path,
    target: Target = Target(),
    *,
    extra: tuple[str, ...] = (),
    without: tuple[str, ...] = (),
    budget_mib: float = BUDGET_MIB,
    tree_bytes: int | None = None,
) -> dict:
    """Write the bundle folder `out` (replacing an earlier bundle there) and return its manifest.
    `extra`: more required packages (the test adds PoCL for a CPU device); `without`: optional
    parts not to try; `tree_bytes`: what travels beside it (default: the tracked working tree)."""
    unknown = sorted(set(without) - set(OPTIONAL))
    if unknown:
        raise GridbenchError(f"--without {', '.join(unknown)}: the optional parts are {', '.join(OPTIONAL)}")
    out = Path(out)
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / MANIFEST).is_file())):
        raise GridbenchError(f"{out}: exists and is not a bundle (no {MANIFEST}); choose another folder")
    tree = tracked_bytes() if tree_bytes is None else tree_bytes
    budget = int(budget_mib * MIB) - tree
    pin = pins()
    required = pinned((*REQUIRED, *extra), pin)
    optional = {p: pinned(pkgs, pin) for p, (pkgs, _) in OPTIONAL.items() if p not in without}
    metadata = resolve(target, [*IMAGE, *required, *(r for rs in optional.values() for r in rs)])
    need, parts = groups(metadata, target.markers(), required, optional)

    from harness.report.publish import replace_folder

    manifest: dict = {}

    def write(folder: Path) -> None:
        wheels = _download(target, metadata, need, folder)
        part_wheels, part_bytes = {}, {}
        for part, names in parts.items():
            stage = folder / f".{part}"
            part_wheels[part] = _download(target, metadata, names, stage)
            part_bytes[part] = sum(part_wheels[part].values())
        included, left = choose(sum(wheels.values()), part_bytes, budget)
        for part in parts:
            for name in part_wheels[part] if part in included else ():
                (folder / f".{part}" / name).rename(folder / name)
                wheels[name] = part_wheels[part][name]
            shutil.rmtree(folder / f".{part}", ignore_errors=True)
        left.update({p: "not asked for: --without" for p in without})
        manifest.update(
            {
                "target": {"python": target.python, "glibc": target.glibc, "platforms": target.platforms()},
                "image": list(IMAGE),
                "required": required,
                "parts": {
                    p: {"about": about, "included": p in included, **({"why_not": left[p]} if p in left else {})}
                    for p, (_, about) in OPTIONAL.items()
                },
                "wheels": dict(sorted(wheels.items())),
                "bytes": sum(wheels.values()),
                "budget_bytes": budget,
                "tree_bytes": tree,
            }
        )
        dists = need + [n for p in included for n in parts[p]]
        lines = sorted(f"{metadata[n]['name']}=={metadata[n]['version']}" for n in dists)
        (folder / REQUIREMENTS).write_text("\n".join(lines) + "\n")
        (folder / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")

    if out.parent != Path() and not out.parent.is_dir():
        raise GridbenchError(f"{out}: folder {out.parent} does not exist")
    replace_folder(out, write)
    return manifest


def summary(manifest: dict) -> str:
    """One paragraph: size against budget, the optional parts in and out."""
    parts, target = manifest["parts"], manifest["target"]
    inside = [p for p, v in parts.items() if v["included"]]
    outside = [f"{p} ({v.get('why_not', '')})" for p, v in parts.items() if not v["included"]]
    budget, tree = manifest["budget_bytes"] / MIB, manifest["tree_bytes"] / MIB
    return (
        f"gpu-bundle: {len(manifest['wheels'])} wheels, {manifest['bytes'] / MIB:.1f} MiB of a {budget:.1f} MiB "
        f"budget ({budget + tree:g} MiB less the {tree:.1f} MiB working tree) for CPython {target['python']}, "
        f"glibc {target['glibc']}+; optional parts in: {', '.join(inside) or 'none'}; "
        f"left out: {', '.join(outside) or 'none'}"
    )


def register(sub) -> None:
    p = sub.add_parser("bundle", help="download the wheels a GPU run needs on a bare image (make gpu-bundle)")
    p.add_argument("--out", type=Path, default=ROOT / "gpu-bundle", help="the bundle folder (default gpu-bundle/)")
    p.add_argument("--python", default=Target.python, help="the target's CPython version (default %(default)s)")
    p.add_argument("--glibc", default=Target.glibc, help="the target's oldest glibc (default %(default)s)")
    p.add_argument("--with", dest="extra", action="append", default=[], help="another required package")
    p.add_argument("--without", action="append", default=[], choices=list(OPTIONAL), help="an optional part to skip")
    p.add_argument("--budget-mib", type=float, default=BUDGET_MIB, help="what may travel (default %(default)s)")
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    manifest = make_bundle(
        args.out, Target(args.python, args.glibc), extra=tuple(args.extra), without=tuple(args.without),
        budget_mib=args.budget_mib,
    )  # fmt: skip
    print(summary(manifest))
    print(args.out)
    return 0
