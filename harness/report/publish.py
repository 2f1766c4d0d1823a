"""Assemble the page and publish it: `reports/<run-id>/` written atomically, `reports/latest` moved.

The report is built in a hidden temporary folder beside its destination and renamed into place,
so a reader never sees a half-written report. A folder that already holds the report of the same
run (same run id and the same meta.json) is replaced; one that holds another run's report under
the same id is never touched. `latest` is a relative symlink replaced with one rename, or a copy
where the filesystem refuses symlinks.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from harness import ROOT
from harness.errors import GridbenchError
from harness.outputs import check_folder
from harness.report import (
    accuracy,
    counters,
    effects,
    figsections,
    history,
    memory_speed,
    peer,
    scale,
    sections,
    two_level,
    variants,
)
from harness.report.data import RunData
from harness.report.html import esc, page
from harness.results import latest_run, load_run

REPORTS = ROOT / "reports"
RAW = ("results.csv", "meta.json")
TITLES = {
    "headline": "At a glance",
    "peer": "The speed peer: Embree from C++",
    "table2": "Table 2",
    "table1": "Table 1",
    "figure3": "Figure 3",
    "figure4": "Figure 4",
    "figure5": "Figure 5",
    "figure1": "Figure 1",
    "agreement": "Agreement with Embree",
    "accuracy": "Accuracy",
    "variants": "Beyond the paper: build and trace speed",
    "two_level": "Beyond the paper: the two-level grid",
    "memory_speed": "Memory against speed",
    "scale": "Scale: from 1 M triangles to what fits",
    "counters": "Where the time goes: counters per ray",
    "effects": "Effects",
    "history": "Performance history",
}


def render(run_dir: Path, out: Path, df, meta: dict) -> None:
    """Write index.html, its PNGs and the raw files into the (empty) folder `out`."""
    ctx = sections.Ctx(RunData(df), meta, run_dir.name, out)
    raw = [f for f in RAW if (run_dir / f).is_file()]
    for f in raw:
        shutil.copyfile(run_dir / f, out / f)
    if ctx.config["text"]:
        (out / "config.toml").write_text(ctx.config["text"])
        raw.append("config.toml")
    built = {
        "headline": peer.headline(ctx),
        "table2": sections.table2(ctx),
        "table1": sections.table1(ctx),
        "figure3": figsections.figure3(ctx),
        "figure4": figsections.figure4(ctx),
        "figure5": figsections.figure5(ctx),
        "figure1": figsections.figure1(ctx, run_dir),
        "agreement": sections.agreement(ctx),
        "peer": peer.peer_section(ctx),
    }
    beyond = variants.variants(ctx)  # our variants: shown when the run measured them, never "missing"
    if beyond is not None:
        built["variants"] = beyond
    for key, make in (
        ("two_level", two_level.two_level),
        ("memory_speed", memory_speed.memory_speed),
        ("scale", scale.scale),
        ("counters", counters.counters),
    ):
        html = make(ctx)  # shown when the run has the rows (an opt-in layout; counters of older runs)
        if html is not None:
            built[key] = html
    eff = effects.effects(ctx)  # only for scenes whose config entry declares shadows or AO
    if eff is not None:
        built["effects"] = eff
    acc = accuracy.accuracy(ctx)  # opt-in artefact: missing only when the run asked for it
    if acc is not None or "accuracy" in (meta.get("artefacts") or []):
        built["accuracy"] = acc
    built["history"] = history.history(ctx, run_dir)  # always present; says when there is no history
    missing = [TITLES[k] for k, v in built.items() if v is None]
    toc = "".join(f'<li><a href="#{k}">{esc(TITLES[k])}</a></li>' for k, v in built.items() if v)
    asked = meta.get("artefacts")
    why = f" The run asked for: {', '.join(asked)}." if isinstance(asked, list) and asked else ""
    gap = f'<p class="warn">Not in this run (no rows): {esc(", ".join(missing))}.{esc(why)}</p>' if missing else ""
    body = [
        f"<h1>gridbench report: {esc(run_dir.name)}</h1>",
        "<p>Reproduction of “Compressed Grids for GPU Ray Tracing of Large Models”: the paper's published "
        "numbers (brown) beside this run's.</p>",
        f'<nav><ol>{toc}<li><a href="#raw">Raw results</a></li></ol></nav>',
        gap,
        sections.absent_note(ctx),
        *([built["headline"]] if built["headline"] else []),
        sections.header(ctx),
        sections.differences(ctx),
        *(v for k, v in built.items() if v and k != "headline"),
        sections.raw(ctx, raw),
    ]
    (out / "index.html").write_text(page(f"gridbench report {run_dir.name}", "\n".join(body)), encoding="utf-8")


def _same_run(existing: Path, run_dir: Path) -> bool:
    try:
        return (existing / "meta.json").read_bytes() == (run_dir / "meta.json").read_bytes()
    except OSError:
        return False


def point_latest(root: Path, target: Path) -> Path:
    link = root / "latest"
    tmp = root / f".latest.tmp{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(target.name, target_is_directory=True)
        if link.is_dir() and not link.is_symlink():
            shutil.rmtree(link)
        os.replace(tmp, link)
    except OSError:  # no symlinks here: a copy, swapped in by rename
        tmp.unlink(missing_ok=True)
        shutil.copytree(target, tmp)
        old = root / f".latest.old{os.getpid()}"
        if link.exists() or link.is_symlink():
            os.replace(link, old)
        os.replace(tmp, link)
        shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink(missing_ok=True)
    return link


def build_report(run_dir: str | Path | None = None, out_root: str | Path = REPORTS) -> Path:
    """Build `<out_root>/<run-id>/index.html` for a complete run (default: the latest) and point
    `<out_root>/latest` at it; returns the index.html path."""
    run_dir = Path(run_dir) if run_dir is not None else latest_run()
    run_dir = run_dir.resolve()
    if not run_dir.is_dir():
        raise GridbenchError(f"{run_dir}: no such run folder")
    df, meta = load_run(run_dir)
    root = check_folder(out_root, "--out")
    final = root / run_dir.name
    if final.exists() and not _same_run(final, run_dir):
        raise GridbenchError(
            f"{final} holds the report of a different run with the same id; "
            f"refusing to overwrite it (move it away or choose another --out)"
        )
    replace_folder(final, lambda tmp: render(run_dir, tmp, df, meta))
    point_latest(root, final)
    return final / "index.html"


def replace_folder(final: Path, write) -> None:
    """`write(folder)` into a hidden temporary folder beside `final`, then put it in final's place
    (an existing one is moved aside first and removed after), so a reader never sees half of it."""
    tmp = final.parent / f".{final.name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        write(tmp)
        if final.exists():
            old = final.parent / f".{final.name}.old{os.getpid()}"
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
