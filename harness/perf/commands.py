"""The performance commands: `compare`, `baseline`, `history` and `ab` (see harness.perf)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

from harness.errors import GridbenchError
from harness.perf.ab import WORKTREE
from harness.perf.compare import ALPHA, EFFECT
from harness.perf.history import HISTORY
from harness.results import RESULTS


def register(sub) -> None:
    _register_compare(sub)
    _register_baseline(sub)
    _register_history(sub)
    _register_ab(sub)


def _register_compare(sub) -> None:
    p = sub.add_parser("compare", help="compare two runs metric by metric; exit 1 on a regression")
    p.add_argument("base", type=Path, help="the reference run folder (e.g. results/baseline)")
    p.add_argument("new", type=Path, help="the run to judge")
    p.add_argument("--effect", type=float, default=EFFECT, help="timing effect-size gate (default 0.10 = 10%%)")
    p.add_argument("--alpha", type=float, default=ALPHA, help="timing significance gate (default 0.05)")
    p.add_argument("--changes", action="store_true", help="list only metrics that are not exactly equal")
    p.add_argument("--json", type=Path, help="also write the verdicts as JSON here")
    p.set_defaults(func=_compare_cli)


def _register_baseline(sub) -> None:
    b = sub.add_parser("baseline", help="copy a run's results.csv and meta.json to results/baseline/")
    b.add_argument("run_dir", type=Path)
    b.add_argument("--to", type=Path, default=RESULTS / "baseline")
    b.set_defaults(func=_baseline_cli)


def _register_history(sub) -> None:
    p = sub.add_parser("history", help="the performance history: append a run, or show the trend")
    hs = p.add_subparsers(dest="history_command", required=True)
    a = hs.add_parser("append", help="append a complete run to <results>/history.jsonl")
    a.add_argument("run_dir", type=Path)
    a.add_argument("--file", type=Path, help="history file (default: history.jsonl beside the run)")
    a.set_defaults(func=_history_append_cli)
    s = hs.add_parser("show", help="print the main metrics of every entry")
    s.add_argument("--file", type=Path, default=HISTORY)
    s.add_argument("--metric", action="append", help="metric names (experiment/scene/variant/metric) to show")
    s.set_defaults(func=_history_show_cli)


def _register_ab(sub) -> None:
    p = sub.add_parser("ab", help="time two revisions interleaved in one job and compare them")
    p.add_argument("--a", default="HEAD", help="revision A, the reference (default HEAD)")
    p.add_argument("--b", default=WORKTREE, help=f"revision B (default {WORKTREE}: the working tree)")
    p.add_argument("--config", default="configs/smoke.toml", help="config path inside each revision")
    p.add_argument("--rounds", type=int, default=5, help="rounds of A and B (default 5)")
    p.add_argument("--only", action="append", default=[], help="artefacts to run (default: the config's)")
    p.add_argument("--out", type=Path, help="where the merged runs go (default results/ab-<time>)")
    p.set_defaults(func=_ab_cli)


def _compare_cli(args) -> int:
    from harness.outputs import atomic_write, check_output
    from harness.perf.compare import compare_runs, table

    if not (math.isfinite(args.effect) and args.effect >= 0):
        raise GridbenchError(f"--effect must be a finite share >= 0 (0.10 = 10%), got {args.effect}")
    if not 0 < args.alpha < 1:
        raise GridbenchError(f"--alpha must lie in (0, 1), got {args.alpha}")
    if args.json:
        run_files = [(str(d), Path(d) / f) for d in (args.base, args.new) for f in ("results.csv", "meta.json")]
        check_output(args.json, "--json", run_files)
    c = compare_runs(args.base, args.new, args.effect, args.alpha)
    print(f"compare BASE {args.base} NEW {args.new}")
    print(table(c, args.changes))
    if args.json:
        text = json.dumps([dict(asdict(v), fails=v.fails) for v in c.verdicts], indent=1) + "\n"
        atomic_write(args.json, lambda p: p.write_text(text), "--json")
    return 1 if c.failed else 0


def _baseline_cli(args) -> int:
    from harness.perf.baseline import save_baseline

    print(save_baseline(args.run_dir, args.to))
    return 0


def _history_append_cli(args) -> int:
    from harness.perf.history import append

    path, added = append(args.run_dir, args.file)
    print(f"{'appended' if added else 'already in'} {path}")
    return 0


def _history_show_cli(args) -> int:
    from harness.perf.history import load

    entries = load(args.file)
    if not entries:
        raise GridbenchError(f"{args.file}: no history yet (make perf-check appends to it)")
    names = args.metric or sorted(
        {
            m
            for e in entries
            for m in e["metrics"]
            if m.endswith(("compressed/bytes_total", "compressed/build_total_s")) and m.startswith("build/")
        }
    )
    for e in entries:
        dirty = "+" if e.get("git_dirty") == "True" else ""
        print(f"{e['run_id']}  {e['git_commit'][:10]}{dirty}  {e['testbed_key']}")
        for m in names:
            if m in e["metrics"]:
                print(f"    {m} = {e['metrics'][m]['median']:.6g} {e['metrics'][m]['unit']}")
    return 0


def _ab_cli(args) -> int:
    from harness.limits import check_repeats
    from harness.perf.ab import ab
    from harness.perf.compare import compare_runs, table

    check_repeats("--rounds", args.rounds)
    out = args.out or RESULTS / f"ab-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists():
        raise GridbenchError(f"{out} exists; choose another --out")
    a, b = ab(args.a, args.b, args.config, args.rounds, args.only, out)
    c = compare_runs(a, b)
    print(f"compare A {a} B {b}")
    print(table(c, only_changes=True))
    return 1 if c.failed else 0
