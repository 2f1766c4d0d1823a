"""`python -m harness report [RUN_DIR] [--out REPORTS]`: the HTML report of a complete run."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("report", help="build reports/<run-id>/index.html from a run's results (no OpenCL needed)")
    p.add_argument("run_dir", nargs="?", type=Path, help="a complete run folder (default: the latest under results/)")
    p.add_argument("--out", type=Path, default=None, help="reports root (default: <repo>/reports)")
    p.set_defaults(func=run)


def run(args) -> int:
    from harness.report.devices import build_multi_report, is_multi_device
    from harness.report.publish import REPORTS, build_report

    if args.run_dir is not None and is_multi_device(args.run_dir):  # a run over several devices
        index = build_multi_report(args.run_dir, args.out or REPORTS)
    else:
        index = build_report(args.run_dir, args.out or REPORTS)
    print(index)
    return 0
