"""`python -m harness …`: one subcommand per concept, each registered by its own module.

Each module in COMMAND_MODULES defines `register(subparsers)`, which adds its parsers and sets
`func`; heavy imports (pyopencl, embreex) stay inside the command functions so that `--help` and
`make report` need no OpenCL. A GridbenchError is printed as one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from harness.errors import GridbenchError

COMMAND_MODULES = (
    "harness.grids.commands",
    "harness.scenes.commands",
    "harness.trace.commands",
    "harness.trace.benchmark",
    "harness.trace.costs",
    "harness.trace.interleave",
    "harness.trace.peer_sweep",
    "harness.trace.precision_study",
    "harness.trace.walk_study",
    "harness.experiments.runner",
    "harness.report.commands",
    "harness.perf.commands",
    "harness.devices",
    "harness.bundle",
)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m harness", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GridbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
