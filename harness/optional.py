"""The optional parts of a run: what a run may go without, and what it then leaves out.

A full environment (`make bootstrap`) has every part, and a run that needs an absent one fails
before it measures anything. A bare machine (a GPU image with the wheels of `make gpu-bundle`) may
lack some: with GRIDBENCH_OPTIONAL=skip (what `.ci/gpu-run` sets when it installs a bundle) a run
goes on without them, records each in meta.json's `absent` with why it did not import and what
the run left out, and the report says so. The run's measurements decide which parts it needs.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass

from harness.errors import GridbenchError

ENV = "GRIDBENCH_OPTIONAL"
MODES = ("require", "skip")


@dataclass(frozen=True)
class Part:
    name: str
    module: str  # what is imported to use it
    what: str  # what it gives a run
    needed_by: tuple[str, ...]  # the measurements (harness.experiments.runner.MODULES) that use it
    left_out: str  # what a run without it leaves out


PARTS = (
    Part(
        "oracle",
        "embreex",
        "Embree through embreex, the correctness oracle",
        ("render", "accuracy"),
        "the render experiment's agreement rows and Embree's rows of the crack test",
    ),
    Part(
        "peer",
        "gridbench_embree",
        "the C++ Embree speed peer (reference_cpu/, linked against embreex's libembree4)",
        ("render", "accuracy", "scale"),
        "every Embree mode's times and memory and every ratio to Embree (Tables 1 and 2's Embree "
        "columns, peer_trace_s, peer_ratio), Embree's rows of the accuracy experiment and its lines "
        "of the scale experiment",
    ),
    Part(
        "images",
        "OpenImageIO",
        "OpenImageIO, the image writer (PNG and EXR)",
        ("figure1",),
        "nothing of the artefacts: Figure 1's PNG is written with Pillow instead (EXR files need OpenImageIO)",
    ),
)
BY_NAME = {p.name: p for p in PARTS}


def mode() -> str:
    """GRIDBENCH_OPTIONAL: "require" (the default: an absent part is an error) or "skip"."""
    value = os.environ.get(ENV, "").strip() or "require"
    if value not in MODES:
        raise GridbenchError(f"{ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value


def why_absent(part: Part) -> str | None:
    """Why the part's module does not import (an ImportError's message), None where it does."""
    try:
        importlib.import_module(part.module)
    except ImportError as e:
        return str(e) or type(e).__name__
    return None


def absent_parts(measurements) -> list[dict[str, str]]:
    """The parts these measurements need that do not import, as meta.json records them.

    In "require" mode an absent part raises GridbenchError naming each one; in "skip" mode the
    list is returned for the run to leave their rows out."""
    required = mode() == "require"
    wanted = set(measurements)
    out = []
    for part in PARTS:
        if wanted.intersection(part.needed_by) and (reason := why_absent(part)) is not None:
            out.append({"part": part.name, "module": part.module, "reason": reason, "left_out": part.left_out})
    if out and required:
        names = "; ".join(f"{a['part']} ({BY_NAME[a['part']].what}): {a['reason']}" for a in out)
        raise GridbenchError(
            f"absent: {names}. Install it (make bootstrap), or set {ENV}=skip to run without it "
            "(meta.json and the report then say what was left out)"
        )
    return out


def uses(ctx, part: str) -> bool:
    """Whether a measurement's context (a RunContext, or any object with the same fields) uses
    this optional part: every part but those its run found absent in "skip" mode."""
    return part not in getattr(ctx, "absent", ())
