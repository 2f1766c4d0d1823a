"""Which metrics CI judges and how: timing or deterministic, the tolerance, and which way is worse.

A metric with unit "s" is a timing: it is judged only as a ratio of medians with two gates
together (harness.perf.compare). Every other unit (B, count, share, ratio, mean, px) is deterministic for
the same build of the same rays and is compared with the tolerance of its unit. The exceptions,
shown but never judged, are listed in INFORMATIONAL with the reason; add to it rather than
loosening a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from fnmatch import fnmatchcase

TIMING_UNITS = ("s",)
# Tolerance per unit: |new - base| <= abs + rel * |base|. Bytes and counts are exact; means and
# ratios are float64 arithmetic over the same integers, so only the last bits may move.
TOLERANCE = {
    "B": (0.0, 0.0),
    "count": (0.0, 0.0),
    "px": (0.0, 0.0),
    "share": (1e-12, 1e-9),
    "ratio": (1e-12, 1e-9),
    "mean": (1e-12, 1e-9),
}
DEFAULT_TOLERANCE = (1e-12, 1e-9)

# The timings that gate, (experiment, variant, metric): the totals a user waits for. Every other
# timing (single stages of tens of microseconds, Embree, the peers) is shown with its ratio and p
# but does not fail: judging ~100 noisy timings at alpha = 0.05 would fail some A/A comparisons
# by chance alone, and a slower stage that matters shows in its total.
GATED_TIMINGS = {
    ("build", "compressed", "build_total_s"),
    ("build", "uncompressed", "build_total_s"),
    ("build", "compact", "build_total_s"),
    ("build", "cpp", "fill_offsets_s"),
    ("render", "compressed", "frame_s"),
    ("render", "uncompressed", "frame_s"),
    ("render", "compact", "frame_s"),
    # the paper's walk where a config traces it on indexed triangles (render.paper_walk_triangles)
    ("render", "compressed+indexed", "frame_s"),
    ("render", "uncompressed+indexed", "frame_s"),
    ("render", "compact+indexed", "frame_s"),
}

# (experiment, variant, metric) -> why it is shown but not judged; shell patterns ("*", "embree-*").
INFORMATIONAL = {
    ("render", "*", "peer_ratio"): "a ratio of two timings (ours against the fastest Embree, paired per frame)",
    ("render", "embree-*", "bytes_total"): "the peer's memory, Embree's own count: it depends on Embree's build "
    "threads, and the gate judges our code, not the peer's",
    ("accuracy", "embree-*", "bytes_total"): "the peer's memory, Embree's own count: it depends on Embree's build "
    "threads, and the gate judges our code, not the peer's",
}

# Which way is worse for a deterministic metric. A metric in neither set moved in no known good
# direction (triangles, rays, resolution, cells): the workload or the grid's shape changed, which
# the baseline no longer describes, so that fails too ("changed").
LOWER_IS_BETTER_PREFIXES = ("bytes_",)
LOWER_IS_BETTER = {
    "references",
    "references_per_triangle",
    "nh",
    "non_empty",
    "capacity",
    "cells_per_ray",
    "tris_per_ray",
    "hit_miss_differ",
    "max_t_diff_rel",
    "differ_share",
    "prim_differ",
    "t_rel_max",
    "t_rel_mean",
    "crack_miss_all",
    "crack_miss_vertex",
    "crack_miss_edge",
    "crack_miss_near",
}
HIGHER_IS_BETTER = {"agreement"}


@dataclass(frozen=True)
class Rule:
    kind: str  # "timing" (gated) | "timing-shown" | "deterministic" | "info"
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
        if fnmatchcase(experiment, e) and fnmatchcase(variant, v) and fnmatchcase(metric, m):
            return Rule("info", why)
    if unit in TIMING_UNITS:
        gated = (experiment, variant, metric) in GATED_TIMINGS
        return Rule("timing" if gated else "timing-shown", "" if gated else "not a gated total (rules.GATED_TIMINGS)")
    abs_tol, rel_tol = TOLERANCE.get(unit, DEFAULT_TOLERANCE)
    return Rule("deterministic", abs_tol=abs_tol, rel_tol=rel_tol, direction=direction(metric))


# Figures that Embree computes (the peer's rows and the oracle's, all variants embree-*): exact for
# one Embree at one ISA, but its arithmetic follows the ISA, so they are judged only against a
# baseline of the same Embree key (harness.testbed.embree_key) and shown against any other.
EMBREE_VARIANTS = "embree-*"


def computed_by_embree(variant: str) -> bool:
    return fnmatchcase(variant, EMBREE_VARIANTS)


def tolerance_text() -> str:
    exact = sorted(u for u, t in TOLERANCE.items() if t == (0.0, 0.0))
    loose = sorted(u for u, t in TOLERANCE.items() if t != (0.0, 0.0))
    rel = {TOLERANCE[u][1] for u in loose}
    return (
        f"deterministic: {', '.join(exact)} exact; {', '.join(loose)} within "
        f"{'/'.join(f'{r:g}' for r in sorted(rel))} relative (1e-12 absolute)"
    )
