"""The committed baseline: a run's results.csv and meta.json copied to `results/baseline/`, checked
first, so that the gate always has rows and the gated totals to judge against."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from harness.errors import GridbenchError
from harness.perf.rules import GATED_TIMINGS
from harness.results import load_run


def baseline_problems(df) -> list[str]:
    """Why a run's rows cannot serve as the baseline: no rows, or a gated total missing (or not a
    finite number) where its experiment and variant were measured for a scene."""
    if df.empty:
        return ["it has no rows (were all its experiments switched off?)"]
    out = []
    present = set(map(tuple, df[["experiment", "scene", "variant"]].drop_duplicates().to_numpy()))
    finite = df[np.isfinite(df["value"].to_numpy(dtype=float))]
    measured = set(map(tuple, finite[["experiment", "scene", "variant", "metric"]].drop_duplicates().to_numpy()))
    for e, s, v in sorted(present):
        for ge, gv, gm in sorted(GATED_TIMINGS):
            if (ge, gv) == (e, v) and (e, s, v, gm) not in measured:
                out.append(f"gated metric {e}/{s}/{v}/{gm} is missing or not a number")
    if not any((e, v, m) in GATED_TIMINGS for e, _s, v, m in measured):
        out.append(f"it has none of the gated totals ({', '.join('/'.join(k) for k in sorted(GATED_TIMINGS))})")
    return out


def save_baseline(run_dir: Path, to: Path) -> Path:
    """Replace `to` by a copy of the run's results.csv and meta.json, checked first: they parse,
    and the rows can gate (`baseline_problems`)."""
    to = Path(to)
    if to.exists() and not to.is_dir():
        raise GridbenchError(f"--to {to}: is a file, not a baseline folder")
    df, _ = load_run(run_dir)
    problems = baseline_problems(df)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise GridbenchError(f"{run_dir}: refusing it as the baseline: {problems[0]}{more}")
    tmp = to.with_name(f".{to.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for f in ("results.csv", "meta.json"):
        shutil.copyfile(Path(run_dir) / f, tmp / f)
    old = to.with_name(f".{to.name}.old{os.getpid()}")
    if to.exists():
        os.replace(to, old)
    os.replace(tmp, to)
    shutil.rmtree(old, ignore_errors=True)
    return to
