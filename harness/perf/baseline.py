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


BASELINE_FILES = ("results.csv", "meta.json")


def _check_target(run_dir: Path, to: Path) -> None:
    """`to` is replaced whole, so it must be a baseline folder (or new), and not the run itself
    or a folder that holds the run (`--to results` would delete every run under it)."""
    if to.exists() and not to.is_dir():
        raise GridbenchError(f"--to {to}: is a file, not a baseline folder")
    run, target = Path(run_dir).resolve(), to.resolve()
    if run == target or target in run.parents:
        raise GridbenchError(f"--to {to}: holds the run {run_dir} itself; replacing it would delete the run")
    if to.is_dir():
        other = sorted(p.name for p in to.iterdir() if p.name not in BASELINE_FILES)
        if other:
            raise GridbenchError(
                f"--to {to}: is not a baseline folder (it holds {', '.join(other[:3])}); replacing it "
                f"would delete them; give a new folder or a baseline's"
            )


def save_baseline(run_dir: Path, to: Path) -> Path:
    """Replace `to` by a copy of the run's results.csv and meta.json, checked first: they parse,
    and the rows can gate (`baseline_problems`)."""
    to = Path(to)
    _check_target(run_dir, to)
    df, _ = load_run(run_dir)
    problems = baseline_problems(df)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise GridbenchError(f"{run_dir}: refusing it as the baseline: {problems[0]}{more}")
    tmp = to.with_name(f".{to.name}.tmp{os.getpid()}")
    old = to.with_name(f".{to.name}.old{os.getpid()}")
    try:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for f in BASELINE_FILES:
            shutil.copyfile(Path(run_dir) / f, tmp / f)
        if to.exists():
            os.replace(to, old)
        os.replace(tmp, to)
    except OSError as exc:
        if old.exists() and not to.exists():  # the old baseline back in place: nothing lost
            os.replace(old, to)
        raise GridbenchError(f"--to {to}: cannot write the baseline: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
    return to
