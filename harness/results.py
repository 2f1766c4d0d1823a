"""Run results: the tidy schema, atomic writes and resumable runs.

A run lives in `results/<run-id>/`:
    results.csv   one row per (experiment, scene, variant, metric, repeat): value and unit
    meta.json     the testbed (harness.testbed), the metric identity (harness.perf.identity), the config
                  (path, hash, text), start/end time, status
    files/        images and other artefacts the report links to

While it runs the folder is `results/<run-id>.partial/`, and each finished (experiment, scene)
part is its own CSV under `parts/`, written to a temporary name and renamed. Only `finish()`
merges the parts, writes meta.json and renames the folder, so an interrupted run never looks
complete, a resumed run redoes only the parts it lacks, and no run overwrites another.

Every reader of a run (compare, report, baseline, history, A/B merge) goes through `load_run`,
which holds the run to what the runner wrote: one row per key (KEY plus `repeat`), at least one
row, a meta.json object with the testbed, and the results.csv that `finish` sealed
(`results_sha256` in meta.json): rows appended from another run, removed or edited after the run
finished are an error naming the file, not extra repeats of this run.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from harness import ROOT, host_memory
from harness.errors import GridbenchError

COLUMNS = ["experiment", "scene", "variant", "metric", "value", "unit", "repeat"]
KEY = ["experiment", "scene", "variant", "metric", "repeat"]  # one row per key in a run
DIGEST = "results_sha256"  # meta.json: the sealed results.csv's hash
RESULTS = ROOT / "results"
PARTIAL = ".partial"
WALL_FILE = "wall.json"  # seconds per part of a run in progress (meta.json's wall_s when done)
PEAK_FILE = "peak_rss.json"  # peak host memory per phase of a run in progress (meta's peak_rss_bytes)


def row(experiment: str, scene: str, variant: str, metric: str, value, unit: str, repeat: int = 0) -> dict:
    return {
        "experiment": experiment,
        "scene": scene,
        "variant": variant,
        "metric": metric,
        "value": float(value),
        "unit": unit,
        "repeat": int(repeat),
    }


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

    def read_part(self, experiment: str, scene: str) -> pd.DataFrame:
        """The rows of a part already written (e.g. the build experiment's, which the Figure 5
        sweep reuses for a point that is a configured scene)."""
        return read_results(self.part_path(experiment, scene))

    def write_part(self, experiment: str, scene: str, rows: list[dict], seconds: float | None = None) -> None:
        """The part's rows; `seconds`, its wall time, goes to `wall.json` (meta's `wall_s` at the
        end: where a run's minutes went, part by part, resumed parts included)."""
        df = pd.DataFrame(rows, columns=COLUMNS)
        path = self.part_path(experiment, scene)
        path.parent.mkdir(parents=True, exist_ok=True)
        if seconds is not None:
            self.add_wall(f"{experiment}/{scene}", seconds)
        _atomic_write(path, lambda p: df.to_csv(p, index=False))

    def measure_part(self, experiment: str, scene: str, measure, *args) -> None:
        """The part's rows from `measure(*args)`, written with its wall time."""
        start = time.perf_counter()
        with host_memory.phase(f"{experiment}/{scene}"):
            rows = measure(*args)
        self.add_peaks(host_memory.take(f"{experiment}/{scene}"))
        self.write_part(experiment, scene, rows, seconds=time.perf_counter() - start)

    def timed(self, key: str, make, *args):
        """`make(*args)`, its wall time added under `key` (e.g. "scene/lucy": making or loading it)."""
        start = time.perf_counter()
        with host_memory.phase(key):
            out = make(*args)
        self.add_peaks(host_memory.take(key))
        self.add_wall(key, time.perf_counter() - start)
        return out

    def add_peaks(self, phases: dict[str, dict[str, int]]) -> None:
        """Phases' peak and starting resident bytes (`harness.host_memory`) and a scene phase's
        triangles, kept across resumes (meta's `peak_rss_bytes`, `start_rss_bytes`, `triangles`);
        a phase measured again (a resumed part) keeps its latest figures."""
        peaks = self.peaks()
        for key, fields in phases.items():
            peaks.setdefault(key, {}).update(fields)
        write_json(self.dir / PEAK_FILE, peaks)

    def peaks(self) -> dict[str, dict[str, int]]:
        path = self.dir / PEAK_FILE
        return json.loads(path.read_text()) if path.exists() else {}

    def add_wall(self, key: str, seconds: float) -> None:
        walls = self.walls()
        walls[key] = round(walls.get(key, 0.0) + seconds, 2)
        write_json(self.dir / WALL_FILE, walls)

    def walls(self) -> dict[str, float]:
        path = self.dir / WALL_FILE
        return json.loads(path.read_text()) if path.exists() else {}

    def finish(self, meta: dict) -> Path:
        parts = sorted((self.dir / "parts").glob("*.csv"))
        frames = [read_results(p) for p in parts]
        df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=COLUMNS)
        if df.empty:  # a run that measured nothing is not a result (and would make an empty baseline)
            raise GridbenchError(f"{self.dir}: the run measured no rows; it stays unfinished")
        check_keys(df, self.dir / "parts")
        _atomic_write(self.dir / "results.csv", lambda p: df.to_csv(p, index=False))
        finished = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        peaks = self.peaks()
        memory: dict[str, object] = {
            f: {k: v[f] for k, v in peaks.items() if f in v} for f in ("peak_rss_bytes", "start_rss_bytes", "triangles")
        }
        memory["peak_rss_method"] = host_memory.METHOD
        sealed = {DIGEST: results_digest(self.dir / "results.csv"), "status": "complete", "finished": finished}
        write_json(self.dir / "meta.json", dict(meta, **sealed, wall_s=self.walls(), **memory))
        final = self.root / self.run_id
        if final.exists():
            raise GridbenchError(f"{final} already exists; refusing to overwrite another run")
        for p in parts:  # merged into results.csv; only an unfinished run needs them
            p.unlink()
        (self.dir / "parts").rmdir()
        (self.dir / WALL_FILE).unlink(missing_ok=True)
        (self.dir / PEAK_FILE).unlink(missing_ok=True)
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
    name = run_id.removesuffix(PARTIAL)
    if not name or name != _safe(name) or name.startswith("."):
        raise GridbenchError(f"--resume {run_id!r}: not a run id (the folder name of an interrupted run under {root})")
    run = Run(name, root)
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
        line = raw[: exc.start].count(b"\n") + 1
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
        out: dict[str, list] = {c: [] for c in COLUMNS}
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
    return pd.DataFrame(
        {
            "experiment": out["experiment"],
            "scene": out["scene"],
            "variant": out["variant"],
            "metric": out["metric"],
            "value": np.asarray(out["value"], dtype=float),
            "unit": out["unit"],
            "repeat": np.asarray(out["repeat"], dtype=np.int64),
        },
        columns=COLUMNS,
    )


def results_digest(path: Path) -> str:
    """The hash `finish` seals a run's results.csv with (meta.json `results_sha256`)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_keys(df: pd.DataFrame, where: Path) -> None:
    """One row per (experiment, scene, variant, metric, repeat): a second row of a key is a copy
    or another run's row, never an extra repeat."""
    dup = df.duplicated(KEY, keep="first")
    if dup.any():
        first = df[dup].iloc[0]
        key = "/".join(str(first[k]) for k in KEY[:-1]) + f" repeat {first['repeat']}"
        raise GridbenchError(
            f"{where}: {int(dup.sum())} duplicated row(s), first the key {key}; a run has one row per "
            "(experiment, scene, variant, metric, repeat)"
        )


def check_meta(meta: dict, path: Path) -> None:
    """The testbed the run was measured on, as the runner records it."""
    tb = meta.get("testbed")
    if not isinstance(tb, dict) or not tb:
        raise GridbenchError(f"{path}: no testbed (the machine the run was measured on); not a run the harness wrote")


def load_run(run_dir: str | Path) -> tuple[pd.DataFrame, dict]:
    """A complete run's results and meta; raises if it is incomplete or malformed."""
    d = Path(run_dir)
    if d.name.endswith(PARTIAL):
        raise GridbenchError(
            f"{d} is an interrupted run; resume it with `python -m harness run CONFIG --resume {d.name}`"
        )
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
    check_meta(meta, d / "meta.json")
    csv_path = d / "results.csv"
    if df.empty:
        raise GridbenchError(f"{csv_path}: no rows, only the header; an empty run is not a result")
    sealed = meta.get(DIGEST)
    if sealed is not None and sealed != results_digest(csv_path):
        raise GridbenchError(
            f"{csv_path}: changed after the run finished (its sha256 is not meta.json's {DIGEST}): "
            "rows were added, removed or edited; restore it or rerun"
        )
    check_keys(df, csv_path)
    return df, meta


def latest_run(root: Path = RESULTS) -> Path:
    runs = (
        [
            p
            for p in root.iterdir()
            if p.is_dir() and not p.name.endswith(PARTIAL) and (p / "meta.json").exists() and p.name != "baseline"
        ]
        if root.exists()
        else []
    )
    if not runs:
        raise GridbenchError(f"no complete run under {root}; run `make reproduce` or `make smoke` first")
    return max(runs, key=lambda p: (p / "meta.json").stat().st_mtime)
