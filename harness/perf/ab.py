"""A/B timing of two revisions in one job: `python -m harness ab --a HEAD --b WORKTREE`.

On a shared, noisy machine the only fair timing comparison is two versions measured side by side:
each revision is copied into a temporary folder (`git archive REV`, or the working tree's tracked
and untracked-but-not-ignored files for WORKTREE), and the config runs from each copy in turn,
A B, B A, A B, ... for `--rounds` rounds, so that drift of the machine's load hits both sides
alike. Each side's rounds are merged into one run whose samples are the rounds' medians (see
`merge`) and compared with the timing gates of harness.perf.compare; both sides ran on this machine, so
their testbeds are the same. Five rounds (the default) are the fewest at which the one-sided
Mann-Whitney test can reach p < 0.05 on round medians (1/252; four give 1/70, three only 1/20).

What differs between the sides is the Python and OpenCL code of the copies (kernels, harness, the
config file of each revision). The C++ FILLOFFSETS reference is the one installed in the virtual
environment and is shared by both sides, as is the scene cache (GRIDBENCH_CACHE).
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import pandas as pd

from harness import ROOT
from harness.errors import GridbenchError
from harness.results import COLUMNS, DIGEST, load_run, results_digest, write_json

WORKTREE = "WORKTREE"


def _git(*args: str, binary: bool = False):
    p = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=not binary)
    if p.returncode:
        err = p.stderr.decode() if binary else p.stderr
        raise GridbenchError(f"git {' '.join(args)} failed: {err.strip()}")
    return p.stdout


def snapshot(rev: str, dest: Path) -> str:
    """Copy revision `rev` (or the working tree for WORKTREE) into `dest`; returns a label."""
    dest.mkdir(parents=True)
    if rev == WORKTREE:
        for name in _git("ls-files", "-z", "--cached", "--others", "--exclude-standard").split("\0"):
            src = ROOT / name
            if name and src.is_file():  # a tracked file deleted in the working tree is absent there too
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / name)
        return f"working tree ({_git('rev-parse', '--short', 'HEAD').strip()}+changes)"
    commit = _git("rev-parse", "--verify", f"{rev}^{{commit}}").strip()
    with tarfile.open(fileobj=io.BytesIO(_git("archive", "--format=tar", commit, binary=True))) as tar:
        tar.extractall(dest, filter="data")
    return f"{rev} ({commit[:10]})"


def _run(copy: Path, config: str, results: Path, only: list[str]) -> Path:
    from harness.scenes.cache import cache_dir

    env = dict(os.environ, GRIDBENCH_CACHE=str(cache_dir()))
    env.pop("PYTHONPATH", None)  # `-m harness` from the copy imports the copy's package
    cmd = [sys.executable, "-m", "harness", "run", config, "--results", str(results)]
    for a in only:
        cmd += ["--only", a]
    p = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True)
    if p.returncode:
        raise GridbenchError(f"run in {copy} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return Path(p.stdout.strip().splitlines()[-1])


def merge(runs: list[Path], out: Path) -> Path:
    """One run folder from the rounds of one side: each round contributes, per metric, the median
    of its repeats as repeat number <round>. Rounds, not repeats, are the independent samples:
    repeats inside one process share its load, warm caches and clock, so pooling them would make
    the Mann-Whitney test far too confident. The meta is the first round's, with the rounds listed."""
    frames = []
    for i, r in enumerate(runs):
        df, _ = load_run(r)
        by_metric = df.groupby(["experiment", "scene", "variant", "metric", "unit"], sort=False)
        med = by_metric["value"].median().reset_index()
        frames.append(med.assign(repeat=i))
    _, meta = load_run(runs[0])
    out.mkdir(parents=True)
    pd.concat(frames, ignore_index=True)[COLUMNS].to_csv(out / "results.csv", index=False)
    sealed = {DIGEST: results_digest(out / "results.csv")}  # the merged rows are this run's own
    write_json(out / "meta.json", dict(meta, run_id=out.name, rounds=[r.name for r in runs], **sealed))
    return out


def ab(a: str, b: str, config: str, rounds: int, only: list[str], out: Path, log=print) -> tuple[Path, Path]:
    work = Path(tempfile.mkdtemp(prefix="gridbench-ab-"))
    try:
        copies = {"A": work / "A", "B": work / "B"}
        labels = {side: snapshot(rev, copies[side]) for side, rev in (("A", a), ("B", b))}
        log(f"A = {labels['A']}, B = {labels['B']}; config {config}, {rounds} rounds, interleaved")
        runs: dict[str, list[Path]] = {"A": [], "B": []}
        for i in range(rounds):
            for side in ("A", "B") if i % 2 == 0 else ("B", "A"):
                t0 = time.perf_counter()
                runs[side].append(_run(copies[side], config, out / f"{side}-rounds", only))
                log(f"  round {i + 1} {side}: {runs[side][-1].name} ({time.perf_counter() - t0:.1f} s)")
        return merge(runs["A"], out / "A"), merge(runs["B"], out / "B")
    finally:
        shutil.rmtree(work, ignore_errors=True)
