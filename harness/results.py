"""Run results: the tidy schema, atomic writes, resumable runs and the testbed record.

A run lives in `results/<run-id>/`:
    results.csv   one row per (experiment, scene, variant, metric, repeat): value and unit
    meta.json     the testbed, the config (path, hash, text), start/end time, status
    files/        images and other artefacts the report links to

While it runs the folder is `results/<run-id>.partial/`, and each finished (experiment, scene)
part is its own CSV under `parts/`, written to a temporary name and renamed. Only `finish()`
merges the parts, writes meta.json and renames the folder, so an interrupted run never looks
complete, a resumed run redoes only the parts it lacks, and no run overwrites another.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import importlib.util
import io
import json
import math
import os
import platform
import re
import subprocess
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from harness import KERNELS as KERNELS_DIR
from harness import ROOT
from harness.errors import GridbenchError

COLUMNS = ["experiment", "scene", "variant", "metric", "value", "unit", "repeat"]
RESULTS = ROOT / "results"
PARTIAL = ".partial"
LIBRARIES = ("numpy", "pyopencl", "pocl-binary-distribution", "embreex", "trimesh", "pandas",
             "matplotlib", "OpenImageIO", "gridbench_ref")


def row(experiment: str, scene: str, variant: str, metric: str, value, unit: str, repeat: int = 0) -> dict:
    return {"experiment": experiment, "scene": scene, "variant": variant, "metric": metric,
            "value": float(value), "unit": unit, "repeat": int(repeat)}


def _atomic_write(path: Path, write) -> None:
    from harness.outputs import atomic_write
    atomic_write(path, write, "results file")


def write_json(path: Path, data) -> None:
    _atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n"))


def _safe(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key)


@dataclass
class Run:
    """A run in progress: `results/<run-id>.partial/`."""
    run_id: str
    root: Path

    @property
    def dir(self) -> Path:
        return self.root / f"{self.run_id}{PARTIAL}"

    @property
    def files(self) -> Path:
        return self.dir / "files"

    def part_path(self, experiment: str, scene: str) -> Path:
        return self.dir / "parts" / f"{_safe(experiment)}__{_safe(scene)}.csv"

    def has_part(self, experiment: str, scene: str) -> bool:
        return self.part_path(experiment, scene).exists()

    def write_part(self, experiment: str, scene: str, rows: list[dict]) -> None:
        df = pd.DataFrame(rows, columns=COLUMNS)
        path = self.part_path(experiment, scene)
        path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(path, lambda p: df.to_csv(p, index=False))

    def finish(self, meta: dict) -> Path:
        parts = sorted((self.dir / "parts").glob("*.csv"))
        frames = [read_results(p) for p in parts]
        df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=COLUMNS)
        if df.empty:  # a run that measured nothing is not a result (and would make an empty baseline)
            raise GridbenchError(f"{self.dir}: the run measured no rows; it stays unfinished")
        _atomic_write(self.dir / "results.csv", lambda p: df.to_csv(p, index=False))
        write_json(self.dir / "meta.json", dict(meta, status="complete", finished=time.strftime("%Y-%m-%dT%H:%M:%S%z")))
        final = self.root / self.run_id
        if final.exists():
            raise GridbenchError(f"{final} already exists; refusing to overwrite another run")
        for p in parts:  # merged into results.csv; only an unfinished run needs them
            p.unlink()
        (self.dir / "parts").rmdir()
        self.dir.rename(final)
        return final


def new_run(config_name: str, root: Path = RESULTS) -> Run:
    root.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = f"{_safe(config_name)}-{stamp}"
    run_id, n = base, 1
    while (root / run_id).exists() or (root / f"{run_id}{PARTIAL}").exists():
        n += 1
        run_id = f"{base}-{n}"
    run = Run(run_id, root)
    (run.dir / "parts").mkdir(parents=True)
    run.files.mkdir()
    return run


def resume_run(run_id: str, root: Path = RESULTS) -> Run:
    run = Run(run_id.removesuffix(PARTIAL), root)
    if (root / run.run_id).exists():
        raise GridbenchError(f"run {run.run_id} is already complete ({root / run.run_id})")
    if not run.dir.is_dir():
        raise GridbenchError(f"no interrupted run {run.run_id} under {root} (looked for {run.dir})")
    return run


def read_results(path: str | Path) -> pd.DataFrame:
    """A tidy results CSV, parsed strictly: every reader (compare, report, baseline, history, A/B)
    goes through here, so a malformed file is one error naming the file and line, never a pandas
    traceback or a row dropped in silence. The header must hold COLUMNS; every row has exactly
    the header's fields; `value` is a number (empty is NaN, as pandas writes it), `repeat` an
    integer, the names non-empty."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise  # load_run names the missing file as "not a complete run"
    except OSError as exc:
        raise GridbenchError(f"{path}: cannot read: {exc.strerror}") from None
    nul = raw.find(b"\0")
    if nul >= 0:
        line = raw[:nul].count(b"\n") + 1
        raise GridbenchError(f"{path}, line {line}: binary data (a NUL byte); not a results CSV")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise GridbenchError(f"{path}, line {line}: not UTF-8 text (byte {exc.start}); not a results CSV") from None
    rows = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(rows, None)
        if header is None:
            raise GridbenchError(f"{path}: empty file; a results CSV starts with the header {','.join(COLUMNS)}")
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise GridbenchError(f"{path}, line 1: missing columns {missing} (header: {','.join(header)})")
        at = {c: header.index(c) for c in COLUMNS}
        out = {c: [] for c in COLUMNS}
        for fields in rows:
            line = rows.line_num
            if not fields:
                continue
            if len(fields) != len(header):
                raise GridbenchError(f"{path}, line {line}: {len(fields)} fields, the header has {len(header)}")
            for c in ("experiment", "scene", "variant", "metric"):
                if not fields[at[c]]:
                    raise GridbenchError(f"{path}, line {line}: empty {c}")
            value, repeat = fields[at["value"]], fields[at["repeat"]]
            try:
                out["value"].append(float(value) if value.strip() else math.nan)
            except ValueError:
                raise GridbenchError(f"{path}, line {line}: value {value!r} is not a number") from None
            try:
                r = float(repeat)
                if not r.is_integer():
                    raise ValueError(repeat)
                out["repeat"].append(int(r))
            except (ValueError, OverflowError):
                raise GridbenchError(f"{path}, line {line}: repeat {repeat!r} is not an integer") from None
            for c in ("experiment", "scene", "variant", "metric", "unit"):
                out[c].append(fields[at[c]])
    except csv.Error as exc:
        raise GridbenchError(f"{path}, line {rows.line_num}: not a valid CSV ({exc})") from None
    return pd.DataFrame({"experiment": out["experiment"], "scene": out["scene"], "variant": out["variant"],
                         "metric": out["metric"], "value": np.asarray(out["value"], dtype=float),
                         "unit": out["unit"], "repeat": np.asarray(out["repeat"], dtype=np.int64)},
                        columns=COLUMNS)


def load_run(run_dir: str | Path) -> tuple[pd.DataFrame, dict]:
    """A complete run's results and meta; raises if it is incomplete or malformed."""
    d = Path(run_dir)
    if d.name.endswith(PARTIAL):
        raise GridbenchError(f"{d} is an interrupted run; resume it with `python -m harness run CONFIG --resume {d.name}`")
    if not d.is_dir():
        raise GridbenchError(f"{d}: no such run folder")
    try:
        meta_text = (d / "meta.json").read_bytes()
        df = read_results(d / "results.csv")
    except FileNotFoundError as exc:
        raise GridbenchError(f"{d} is not a complete run: {Path(exc.filename).name} is missing") from None
    try:
        meta = json.loads(meta_text)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GridbenchError(f"{d / 'meta.json'}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise GridbenchError(f"{d / 'meta.json'}: must hold a JSON object, got {type(meta).__name__}")
    return df, meta


def latest_run(root: Path = RESULTS) -> Path:
    runs = [p for p in root.iterdir() if p.is_dir() and not p.name.endswith(PARTIAL) and (p / "meta.json").exists()
            and p.name != "baseline"] if root.exists() else []
    if not runs:
        raise GridbenchError(f"no complete run under {root}; run `make reproduce` or `make smoke` first")
    return max(runs, key=lambda p: (p / "meta.json").stat().st_mtime)


def _git() -> dict[str, str]:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    return {"git_commit": git("rev-parse", "HEAD"), "git_dirty": str(bool(git("status", "--porcelain", "--untracked-files=no")))}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gib() -> str:
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        return f"{kb / 2**20:.1f}"
    except (OSError, ValueError, IndexError):
        return ""


def testbed(device=None) -> dict[str, str]:
    """Everything that identifies where a number was measured."""
    out = {"cpu": _cpu_model(), "cpu_cores": str(os.cpu_count()), "memory_gib": _memory_gib(),
           "os": platform.platform(), "python": platform.python_version(), "host": platform.node()}
    for lib in LIBRARIES:
        try:
            out[f"version_{lib}"] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[f"version_{lib}"] = ""
    if device is not None:
        out.update(device.testbed())
    from harness.trace.peer import peer_info  # the speed peer: Embree's version, ISA and threading
    out.update({f"embree_{k}": v for k, v in peer_info().items()})
    out.update(_git())
    return out


def testbed_key(tb: dict) -> str:
    """Runs whose timings may be compared: same CPU, cores, OpenCL device and driver."""
    return "|".join(tb.get(k, "") for k in ("cpu", "cpu_cores", "cl_device", "cl_driver_version", "cl_platform_version"))


# Metric identity (harness.perf): what produced an experiment's numbers, hashed at run time.
WORKLOAD = {  # the config parts that define what an experiment measures (its inputs), per experiment
    "build": ("scenes",), "render": ("scenes", "render"), "figure1": ("scenes", "render"), "figure5": ("figure5",)}
SAMPLE_SIZE_KEYS = ("repeats", "frames", "warmup")  # change how often, not what, so not part of identity


def _sha(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {k: _plain(v) for k, v in dataclasses.asdict(x).items() if k not in SAMPLE_SIZE_KEYS}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _compiled_programs(device) -> list[str]:
    """Source and build options of every program in the device's cache, less the include path
    (which names the checkout, not the program; the headers are in the `kernels` hash)."""
    out = []
    try:
        import pyopencl as cl
        for k in (getattr(device, "_programs", None) or {}).values():
            prog = k.program
            opts = prog.get_build_info(device.device, cl.program_build_info.OPTIONS)
            words, kept = opts.split(), []
            for i, w in enumerate(words):
                if not (w.startswith("-I") or (i and words[i - 1] == "-I")):  # "-Ipath" and "-I path"
                    kept.append(w)
            opts = " ".join(kept)
            out.append(f"{prog.get_info(cl.program_info.SOURCE)}\n{opts}")
    except Exception:  # no device or another cache layout: identity falls back to the kernels hash
        return []
    return sorted(out)


def versions(cfg, modules: dict[str, str], device=None) -> dict[str, dict[str, str]]:
    """Per experiment, the hashes of what produced its metrics (recorded in meta.json as `versions`).

    `benchmark` is the metric's identity, as airspeed velocity's benchmark version: the experiment
    module's source and the config's workload for it (scenes, scales, seeds, image size; not the
    repeat counts). Two runs whose `benchmark` differs measured different things and are never
    compared. The code under test is hashed beside it but is not part of the identity, so that a
    kernel change is compared with its old self and shows what it did: `kernels` (every file under
    kernels/), `programs` (the source and build options, e.g. the -D defines, of every OpenCL
    program the run compiled, from the device's program cache; partial on a resumed run), `config` (the grid and
    render sections: overlap test, rho, row order, layouts).
    """
    kernels = _sha(*(f"{p.name}\n{p.read_text()}" for p in sorted(KERNELS_DIR.iterdir()) if p.is_file()))
    programs = _sha(*_compiled_programs(device))
    config = _sha(json.dumps({"grid": _plain(cfg.grid), "render": _plain(cfg.render)}, sort_keys=True))
    out = {}
    for experiment, module in modules.items():
        spec = importlib.util.find_spec(module)
        source = Path(spec.origin).read_text() if spec and spec.origin else module
        parts = WORKLOAD.get(experiment) or ("scenes", *((experiment,) if hasattr(cfg, experiment) else ()))
        workload = {part: _plain(getattr(cfg, part)) for part in parts}
        out[experiment] = {"benchmark": _sha(module, source, json.dumps(workload, sort_keys=True)),
                           "kernels": kernels, "programs": programs, "config": config}
    return out
