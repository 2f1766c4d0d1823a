"""Performance history: one JSON line per run in `<results root>/history.jsonl`, keyed by testbed.

`python -m harness history append RUN_DIR` adds the run's medians (with min, max and the number of
repeats) of every metric (the Embree peer's modes among them), its testbed key, commit, versions and
the peer's Embree version and ISA, so that a change of the peer shows in the trend; `make perf-check` appends each CI
run. A run already in the file is not added twice. The file lives beside the run folders and is
not committed: a trend is only meaningful on one machine, so each machine keeps its own (CI can
keep it as an artefact). The report's history section draws it for the report's testbed.
"""

from __future__ import annotations

import json
from pathlib import Path

from harness.results import RESULTS, load_run
from harness.testbed import testbed_key

HISTORY = RESULTS / "history.jsonl"


def history_path(run_dir: Path) -> Path:
    """The history file of the results root a run lives in."""
    return Path(run_dir).resolve().parent / "history.jsonl"


def entry(run_dir: Path) -> dict:
    df, meta = load_run(run_dir)
    tb = meta.get("testbed") or {}
    metrics = {}
    for (e, s, v, m), g in df.groupby(["experiment", "scene", "variant", "metric"], sort=True):
        vals = g["value"].astype(float)
        metrics[f"{e}/{s}/{v}/{m}"] = {
            "median": float(vals.median()),
            "min": float(vals.min()),
            "max": float(vals.max()),
            "n": len(vals),
            "unit": str(g["unit"].iloc[0]),
        }
    return {
        "run_id": meta.get("run_id", Path(run_dir).name),
        "finished": meta.get("finished", ""),
        "testbed_key": testbed_key(tb),
        "cpu": tb.get("cpu", ""),
        "cl_device": tb.get("cl_device", ""),
        "git_commit": tb.get("git_commit", ""),
        "git_dirty": tb.get("git_dirty", ""),
        "config_path": meta.get("config_path", ""),
        "config_hash": meta.get("config_hash", ""),
        "embree": {k.removeprefix("embree_"): v for k, v in tb.items() if k.startswith("embree_")},
        "versions": meta.get("versions") or {},
        "metrics": metrics,
    }


def load(path: Path = HISTORY) -> list[dict]:
    """Every entry, in file order; a torn last line (an interrupted append) is skipped."""
    if not Path(path).exists():
        return []
    out = []
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def append(run_dir: Path, path: Path | None = None) -> tuple[Path, bool]:
    """Append the run to the history file; returns (file, whether it was added)."""
    path = Path(path) if path else history_path(run_dir)
    e = entry(run_dir)
    if any(old.get("run_id") == e["run_id"] and old.get("finished") == e["finished"] for old in load(path)):
        return path, False
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:  # one write of one line: appends do not interleave
        f.write(json.dumps(e, sort_keys=True) + "\n")
    return path, True


def for_testbed(entries: list[dict], key: str) -> list[dict]:
    return [e for e in entries if e.get("testbed_key") == key]
