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

from harness.errors import GridbenchError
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


REQUIRED = {"run_id": str, "finished": str, "testbed_key": str, "git_commit": str, "metrics": dict}


def _entry_problem(e) -> str:
    """Why a parsed line is not a history entry ("" if it is one)."""
    if not isinstance(e, dict):
        return f"a JSON {type(e).__name__}, not an entry object"
    for key, kind in REQUIRED.items():
        if not isinstance(e.get(key), kind):
            return f"no {key} ({kind.__name__})"
    for name, m in e["metrics"].items():
        if not (isinstance(m, dict) and isinstance(m.get("median"), (int, float)) and isinstance(m.get("unit"), str)):
            return f"metric {name} has no median and unit"
    return ""


def load(path: Path = HISTORY) -> list[dict]:
    """Every entry, in file order. A line that is not an entry is an error naming the file and
    line, never dropped: a torn last line (an append interrupted mid-write, no newline after it)
    is named as such, and the next append would glue its entry onto it."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise GridbenchError(f"{path}: not UTF-8 text (byte {exc.start}); not a history file") from None
    except OSError as exc:
        raise GridbenchError(f"{path}: cannot read: {exc.strerror}") from None
    lines = text.split("\n")
    out = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
            problem = _entry_problem(e)
        except json.JSONDecodeError as exc:
            problem = f"not valid JSON ({exc.msg} at column {exc.colno})"
        if problem:
            torn = n == len(lines) and not text.endswith("\n")
            why = "a torn last line (an interrupted append); delete that line to go on" if torn else problem
            raise GridbenchError(f"{path}, line {n}: not a history entry: {why}")
        out.append(e)
    return out


def append(run_dir: Path, path: Path | None = None) -> tuple[Path, bool]:
    """Append the run to the history file; returns (file, whether it was added)."""
    from harness.outputs import check_output

    path = Path(path) if path else history_path(run_dir)
    run_files = [("the run's", Path(run_dir) / f) for f in ("results.csv", "meta.json")]
    check_output(path, "history file", run_files)  # a regular file (a FIFO would block the read), not the run's
    e = entry(run_dir)
    if any(old.get("run_id") == e["run_id"] and old.get("finished") == e["finished"] for old in load(path)):
        return path, False
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:  # one write of one line: appends do not interleave
        f.write(json.dumps(e, sort_keys=True) + "\n")
    return path, True


def for_testbed(entries: list[dict], key: str) -> list[dict]:
    return [e for e in entries if e.get("testbed_key") == key]
