"""Which metrics CI judges and how: timing or deterministic, the tolerance, and which way is worse.

A metric with unit "s" is a timing: it is judged only as a ratio of medians with two gates
together (harness.perf). Every other unit (B, count, share, ratio, mean, px) is deterministic for
the same build of the same rays and is compared with the tolerance of its unit. The exceptions,
shown but never judged, are listed in INFORMATIONAL with the reason; add to it rather than
loosening a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

TIMING_UNITS = ("s",)
# Tolerance per unit: |new - base| <= abs + rel * |base|. Bytes and counts are exact; means and
# ratios are float64 arithmetic over the same integers, so only the last bits may move.
TOLERANCE = {"B": (0.0, 0.0), "count": (0.0, 0.0), "px": (0.0, 0.0),
             "share": (1e-12, 1e-9), "ratio": (1e-12, 1e-9), "mean": (1e-12, 1e-9)}
DEFAULT_TOLERANCE = (1e-12, 1e-9)

# (experiment, variant, metric) -> why it is shown but not judged. "*" matches any.
INFORMATIONAL = {
    ("render", "embree", "bytes_total"): "Embree's memory is measured from the process RSS, which moves run to run",
}

# Which way is worse for a deterministic metric. A metric in neither set moved in no known good
# direction (triangles, rays, resolution, cells): the workload or the grid's shape changed, which
# the baseline no longer describes, so that fails too ("changed").
LOWER_IS_BETTER_PREFIXES = ("bytes_",)
LOWER_IS_BETTER = {"references", "references_per_triangle", "nh", "non_empty", "capacity", "cells_per_ray",
                   "tris_per_ray", "hit_miss_differ", "max_t_diff_rel"}
HIGHER_IS_BETTER = {"agreement"}


@dataclass(frozen=True)
class Rule:
    kind: str  # "timing" | "deterministic" | "info"
    why: str = ""  # the reason of an "info" rule
    abs_tol: float = 0.0
    rel_tol: float = 0.0
    direction: int = 0  # +1: higher is worse, -1: lower is worse, 0: unknown (any change fails)


def direction(metric: str) -> int:
    if metric in HIGHER_IS_BETTER:
        return -1
    if metric in LOWER_IS_BETTER or metric.startswith(LOWER_IS_BETTER_PREFIXES):
        return +1
    return 0


def rule(experiment: str, variant: str, metric: str, unit: str) -> Rule:
    for (e, v, m), why in INFORMATIONAL.items():
        if e in (experiment, "*") and v in (variant, "*") and m in (metric, "*"):
            return Rule("info", why)
    if unit in TIMING_UNITS:
        return Rule("timing")
    abs_tol, rel_tol = TOLERANCE.get(unit, DEFAULT_TOLERANCE)
    return Rule("deterministic", abs_tol=abs_tol, rel_tol=rel_tol, direction=direction(metric))


def tolerance_text() -> str:
    exact = sorted(u for u, t in TOLERANCE.items() if t == (0.0, 0.0))
    loose = sorted(u for u, t in TOLERANCE.items() if t != (0.0, 0.0))
    rel = {TOLERANCE[u][1] for u in loose}
    return (f"deterministic: {', '.join(exact)} exact; {', '.join(loose)} within "
            f"{'/'.join(f'{r:g}' for r in sorted(rel))} relative (1e-12 absolute)")
