"""Lookups over a run's tidy rows: medians, min/max, which scenes and variants exist, the crossover.

Everything the report shows is a statistic of `results.csv` rows selected by (experiment, scene,
variant, metric); a selection with no rows gives None, which the sections show as missing rather
than as zero. Scene order is the order of first appearance, which is the run's config order.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

PAPER_SCENES = ("fairy_forest", "conference", "buddha", "thai_statue", "lucy")
# The paper's build stages in the order of Algorithm 1; stages the run has beyond these follow.
STAGE_ORDER = (
    "compute_domain_bits",
    "count_nonempty_cells",
    "non_empty_cells",
    "fill_offsets",
    "compute_offsets",
    "compute_prefix_sum",
    "insert_indices",
)


@dataclass(frozen=True)
class Stat:
    median: float
    min: float
    max: float
    n: int


class RunData:
    """The rows of one run with cheap keyed lookups."""

    def __init__(self, df: pd.DataFrame):
        df = df.copy()
        for col in ("experiment", "scene", "variant", "metric", "unit"):
            df[col] = df[col].astype(str)
        df["value"] = pd.to_numeric(df["value"], errors="coerce")
        self.df = df
        self._groups = {
            k: g["value"].to_numpy(dtype=float)
            for k, g in df.groupby(["experiment", "scene", "variant", "metric"], sort=False)
        }

    def values(self, experiment: str, scene: str, variant: str, metric: str) -> np.ndarray:
        v = self._groups.get((experiment, scene, variant, metric))
        return v[~np.isnan(v)] if v is not None else np.empty(0)

    def stat(self, experiment, scene, variant, metric) -> Stat | None:
        v = self.values(experiment, scene, variant, metric)
        if v.size == 0:
            return None
        return Stat(float(np.median(v)), float(v.min()), float(v.max()), int(v.size))

    def med(self, experiment, scene, variant, metric) -> float | None:
        s = self.stat(experiment, scene, variant, metric)
        return s.median if s else None

    def has(self, experiment: str, metric: str | None = None) -> bool:
        sel = self.df["experiment"] == experiment
        if metric is not None:
            sel &= self.df["metric"] == metric
        return bool(sel.any())

    def scenes(self, experiment: str) -> list[str]:
        """Scenes of an experiment: the paper's order for its five scenes, then sweep points by
        size, then any other scene in order of appearance (parts are merged by file name)."""
        found = list(dict.fromkeys(self.df.loc[self.df["experiment"] == experiment, "scene"]))

        def key(s):
            base, _, scale = s.partition("@")
            rank = PAPER_SCENES.index(base) if base in PAPER_SCENES else len(PAPER_SCENES)
            try:
                size = float(scale) if scale else 0.0
            except ValueError:
                size = 0.0
            return rank, size, found.index(s)

        return sorted(found, key=key)

    def variants(self, experiment: str, scene: str | None = None, metric: str | None = None) -> list[str]:
        sel = self.df["experiment"] == experiment
        if scene is not None:
            sel &= self.df["scene"] == scene
        if metric is not None:
            sel &= self.df["metric"] == metric
        return list(dict.fromkeys(self.df.loc[sel, "variant"]))

    def stages(self, scene: str, variant: str = "compressed") -> list[str]:
        """Stage names of a build, in Algorithm 1's order."""
        sel = (
            (self.df["experiment"] == "build")
            & (self.df["scene"] == scene)
            & (self.df["variant"] == variant)
            & self.df["metric"].str.match(r"^stage_.+_s$")
        )
        found = list(dict.fromkeys(m[len("stage_") : -len("_s")] for m in self.df.loc[sel, "metric"]))
        known = [s for s in STAGE_ORDER if s in found]
        return known + [s for s in found if s not in known]


def peer_variants(d: RunData, scene: str) -> list[str]:
    """The Embree peer's modes traced on a scene (render variants embree-<mode>)."""
    from harness.trace.peer import is_peer_variant

    return [v for v in d.variants("render", scene, "trace_s") if is_peer_variant(v)]


def fastest_peer(d: RunData, scene: str) -> str | None:
    """The Embree mode with the lowest median trace time on a scene: the speed peer of its ratios."""
    timed = [(t, v) for v in peer_variants(d, scene) if (t := d.med("render", scene, v, "trace_s")) is not None]
    return min(timed)[1] if timed else None


def paper_walk(d: RunData, scene: str, layout: str = "compressed") -> str:
    """The render variant of the paper's walk on a layout's grid: the layout's name, or with
    `+indexed` where the run traced the paper's walk on the mesh's own arrays only
    (`render.paper_walk_triangles`, as the paper stores its triangles)."""
    traced = set(d.variants("render", scene))
    indexed = f"{layout}+indexed"
    return indexed if layout not in traced and indexed in traced else layout


def triangles(d: RunData, scene: str) -> float | None:
    return d.med("build", scene, "compressed", "triangles")


def device_per_triangle(d: RunData, scene: str, variant: str | None) -> float | None:
    """A render variant's device bytes per triangle: ours from its footprint rows, Embree's from its
    own memory count over the scene's triangles."""
    if variant is None:
        return None
    if _is_peer(variant):
        nbytes, tris = d.med("render", scene, variant, "bytes_total"), triangles(d, scene)
        return nbytes / tris if nbytes and tris else None
    return d.med("render", scene, variant, "bytes_device_per_triangle")


def smallest_peer(d: RunData, scene: str) -> str | None:
    """The Embree mode with the least memory on a scene (ties: the faster)."""
    sized = [
        (b, d.med("render", scene, v, "trace_s") or 0.0, v)
        for v in peer_variants(d, scene)
        if (b := d.med("render", scene, v, "bytes_total"))
    ]
    return min(sized)[2] if sized else None


def smallest_of_ours(d: RunData, scene: str) -> str | None:
    """Our traced variant with the least device memory (ties: the faster)."""
    sized = [
        (b, d.med("render", scene, v, "trace_s") or 0.0, v)
        for v in d.variants("render", scene, "bytes_device_per_triangle")
        if (b := d.med("render", scene, v, "bytes_device_per_triangle"))
    ]
    return min(sized)[2] if sized else None


def _is_peer(variant: str) -> bool:
    from harness.trace.peer import is_peer_variant

    return is_peer_variant(variant)


def base_scene(scene: str) -> str:
    """`thai_statue@0.01` -> `thai_statue`; the key into the paper's tables."""
    return scene.split("@", 1)[0]


def sum_or_none(*values):
    """The sum of medians, or None when any of them is missing from the run."""
    return sum(values) if all(v is not None for v in values) else None


def div_or_none(a, b):
    """a / b of medians, or None when either is missing (or b is 0)."""
    return a / b if a is not None and b else None


def fps(frame_s: float | None) -> float | None:
    return 1.0 / frame_s if frame_s and frame_s > 0 else None


@dataclass(frozen=True)
class Crossing:
    mx: float  # interpolated Mx where opencl/cpp = 1
    triangles: float  # interpolated triangle count there
    between: tuple[float, float]  # the bracketing measured Mx values
    cpp_wins_below: bool  # C++ is faster on the smaller-Mx side of this crossing


def crossovers(mx, triangles, opencl_s, cpp_s) -> list[Crossing]:
    """Where the ratio opencl/cpp crosses 1, interpolated linearly in log space between the
    bracketing sweep points (points sorted by Mx; a ratio of exactly 1 counts as a crossing)."""
    pts = sorted(zip(mx, triangles, opencl_s, cpp_s, strict=False))
    out = []
    for (m0, t0, g0, c0), (m1, t1, g1, c1) in itertools.pairwise(pts):
        r0, r1 = math.log(g0 / c0), math.log(g1 / c1)
        if r0 * r1 < 0:
            f = r0 / (r0 - r1)
            out.append(Crossing(_lerp_log(m0, m1, f), _lerp_log(t0, t1, f), (m0, m1), r0 > 0))
        elif r1 == 0 and r0 != 0:
            out.append(Crossing(m1, t1, (m1, m1), r0 > 0))
    return out


def _lerp_log(a: float, b: float, f: float) -> float:
    return math.exp(math.log(a) + f * (math.log(b) - math.log(a)))
