"""Compare two runs metric by metric and gate on regressions (`python -m harness compare BASE NEW`).

A metric is identified by (experiment, scene, variant, metric) and its experiment's `benchmark`
version (meta.json `versions`, see harness.perf.identity): when the versions differ the
benchmark itself changed and the metric is reported as "not compared", never as pass or fail.

Deterministic metrics (bytes, counts, NH, references, agreement, counters per ray) are compared
with the tolerance of their unit (harness.perf.rules); a move in the worse direction, or any move
of a metric with no good direction, fails. Timings are judged only as the ratio of medians
NEW / BASE with two gates together, an effect size and a one-sided Mann–Whitney U test over the
repeats, and only when both runs have the same `testbed_key`; otherwise they are shown, not judged.
Only the totals in rules.GATED_TIMINGS can fail; other timings are shown with their verdict.
A metric present in BASE and absent from NEW fails ("missing"), and so does a comparison in which
no metric of BASE was judged at all (an empty baseline, or every benchmark changed): a gate that
compares nothing must not pass (and harness.perf.baseline refuses such a baseline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harness.perf.rules import Rule, computed_by_embree, rule, tolerance_text
from harness.results import load_run
from harness.testbed import embree_key, testbed_key

EFFECT, ALPHA = 0.10, 0.05
KEY = ["experiment", "scene", "variant", "metric"]
MetricKey = tuple[str, str, str, str]  # one metric's KEY values
FAILING = ("REGRESSION", "CHANGED", "MISSING")
JUDGED = ("PASS", "IMPROVED", *FAILING)  # the statuses of a metric that was compared and could fail
IMPLEMENTATION = ("kernels", "programs", "config")


@dataclass
class Verdict:
    experiment: str
    scene: str
    variant: str
    metric: str
    unit: str
    kind: str  # timing | deterministic | info
    status: str  # PASS IMPROVED REGRESSION CHANGED MISSING NEW NOT-COMPARED NOT-JUDGED INFO SHOWN
    base: list[float] = field(default_factory=list)
    new: list[float] = field(default_factory=list)
    change: str = ""
    why: str = ""

    @property
    def fails(self) -> bool:
        return self.status in FAILING

    @property
    def name(self) -> str:
        return "/".join((self.experiment, self.scene, self.variant, self.metric))


@dataclass
class Comparison:
    verdicts: list[Verdict]
    same_testbed: bool
    notes: list[str]
    effect: float = EFFECT
    alpha: float = ALPHA

    @property
    def failures(self) -> list[Verdict]:
        return [v for v in self.verdicts if v.fails]

    @property
    def problem(self) -> str:
        """Why the comparison as a whole fails although no single metric does ("" if it does not)."""
        if any(v.status in JUDGED for v in self.verdicts):
            return ""
        if not any(v.base for v in self.verdicts):
            return "the baseline has no rows: nothing was compared (refresh it with make perf-baseline)"
        return (
            "no metric of the baseline could be compared (every one is not compared, not judged or "
            "informational): nothing was gated (refresh the baseline with make perf-baseline)"
        )

    @property
    def failed(self) -> bool:
        return bool(self.failures or self.problem)


def smallest_p(n: int, m: int) -> float:
    """The smallest one-sided p-value an exact Mann–Whitney test can reach with n and m samples."""
    return 1.0 / math.comb(n + m, n) if n and m else 1.0


def judge_timing(v: Verdict, effect: float, alpha: float, same_testbed: bool) -> None:
    from scipy.stats import mannwhitneyu

    b, n = np.asarray(v.base), np.asarray(v.new)
    mb, mn = float(np.median(b)), float(np.median(n))
    ratio = mn / mb if mb > 0 else math.inf if mn > 0 else 1.0
    v.change = f"x{ratio:.3f}"
    if not same_testbed:
        v.status, v.why = "NOT-JUDGED", "different testbed: times shown, not judged"
        return
    if smallest_p(len(b), len(n)) >= alpha:
        v.status, v.why = (
            "NOT-JUDGED",
            (
                f"not enough repeats ({len(b)} vs {len(n)}: the smallest possible "
                f"p is {smallest_p(len(b), len(n)):.3g} >= {alpha:g})"
            ),
        )
        return
    slower, faster = ratio > 1 + effect, ratio < 1 / (1 + effect)
    if not (slower or faster):
        v.status, v.why = "PASS", f"within the {effect:.0%} effect gate"
        return
    p = float(mannwhitneyu(n, b, alternative="greater" if slower else "less").pvalue)
    word = f"{'slower' if slower else 'faster'} by {abs(ratio - 1):.0%}"
    if p < alpha:
        v.status, v.why = ("REGRESSION" if slower else "IMPROVED"), f"{word}, Mann-Whitney p = {p:.3g} < {alpha:g}"
    else:
        v.status, v.why = "PASS", f"{word} but p = {p:.3g} >= {alpha:g}: noise"


def judge_deterministic(v: Verdict, r: Rule) -> None:
    b, n = float(np.median(v.base)), float(np.median(v.new))
    if math.isnan(b) and math.isnan(n):
        v.status, v.why = "PASS", "both NaN"
        return
    diff = n - b
    v.change = _delta(diff, b, v.unit)
    if not math.isnan(diff) and abs(diff) <= r.abs_tol + r.rel_tol * abs(b):
        v.status, v.why = "PASS", "equal" if diff == 0 else "within tolerance"
        return
    if math.isnan(diff) or r.direction == 0:
        v.status, v.why = "CHANGED", "changed, and no direction is better: the baseline no longer describes this run"
    elif diff * r.direction > 0:
        v.status, v.why = "REGRESSION", f"{'higher' if diff > 0 else 'lower'} is worse for {v.metric}"
    else:
        v.status, v.why = "IMPROVED", "better; refresh the baseline (make perf-baseline) to keep it"


def _groups(df) -> dict[MetricKey, tuple[str, list[float]]]:
    out = {}
    for (experiment, scene, variant, metric), g in df.sort_values("repeat").groupby(KEY, sort=True):
        key = (str(experiment), str(scene), str(variant), str(metric))
        out[key] = (str(g["unit"].iloc[0]), [float(x) for x in g["value"]])
    return out


def _benchmark_version(meta: dict, experiment: str) -> str | None:
    return (meta.get("versions") or {}).get(experiment, {}).get("benchmark")


def _notes(base_meta: dict, new_meta: dict, experiments, same_testbed: bool) -> list[str]:
    notes = []
    base_tb, new_tb = base_meta.get("testbed", {}), new_meta.get("testbed", {})
    if not same_testbed:
        notes.append(
            f"testbeds differ (base: {testbed_key(base_tb)!r}, new: {testbed_key(new_tb)!r}): "
            "timings are shown, not judged"
        )
    if embree_key(base_tb) != embree_key(new_tb):
        notes.append(
            f"Embree ran at another version or ISA (base: {embree_key(base_tb)!r}, new: {embree_key(new_tb)!r}): "
            "the figures Embree computes (variants embree-*) are shown, not judged"
        )
    for e in experiments:
        bv, nv = (base_meta.get("versions") or {}).get(e), (new_meta.get("versions") or {}).get(e)
        if not bv or not nv:
            side = "base" if not bv else "new"
            notes.append(f"{e}: no version recorded on the {side} side; compared as the same benchmark")
        elif bv.get("benchmark") != nv.get("benchmark"):
            notes.append(
                f"{e}: benchmark changed ({bv.get('benchmark')} -> {nv.get('benchmark')}): its metrics are not compared"
            )
        else:
            moved = [k for k in IMPLEMENTATION if bv.get(k) != nv.get(k)]
            if moved:
                notes.append(f"{e}: code under test changed ({', '.join(moved)}): the differences below are its effect")
    return notes


def compare(
    base_df, base_meta: dict, new_df, new_meta: dict, effect: float = EFFECT, alpha: float = ALPHA
) -> Comparison:
    base_tb, new_tb = base_meta.get("testbed", {}), new_meta.get("testbed", {})
    same_testbed = testbed_key(base_tb) == testbed_key(new_tb)
    same_embree = embree_key(base_tb) == embree_key(new_tb)
    base, new = _groups(base_df), _groups(new_df)
    verdicts = []
    for key in sorted(set(base) | set(new)):
        unit = (base[key] if key in base else new[key])[0]  # the key is in one side at least
        r = rule(key[0], key[2], key[3], unit)
        v = Verdict(
            *key, unit=unit, kind=r.kind, status="", base=base.get(key, ("", []))[1], new=new.get(key, ("", []))[1]
        )
        bver, nver = _benchmark_version(base_meta, key[0]), _benchmark_version(new_meta, key[0])
        if bver and nver and bver != nver:
            v.status, v.why = "NOT-COMPARED", f"changed benchmark ({bver} -> {nver}), not compared"
        elif not v.new:
            v.status, v.why = "MISSING", "in BASE, not in NEW"
        elif not v.base:
            v.status, v.why = "NEW", "not in BASE"
        elif r.kind == "info":
            v.status, v.why = "INFO", f"shown, not judged: {r.why}"
            v.change = _delta(float(np.median(v.new)) - float(np.median(v.base)), float(np.median(v.base)), unit)
        elif r.kind == "deterministic" and not same_embree and computed_by_embree(key[2]):
            v.status, v.why = "INFO", "computed by Embree at another version or ISA: shown, not judged"
            v.change = _delta(float(np.median(v.new)) - float(np.median(v.base)), float(np.median(v.base)), unit)
        elif r.kind.startswith("timing"):
            judge_timing(v, effect, alpha, same_testbed)
            if r.kind == "timing-shown" and v.status in ("REGRESSION", "IMPROVED", "PASS"):
                v.why = f"{v.status.lower()}, shown only: {r.why}; {v.why}"
                v.status = "SHOWN"
        else:
            judge_deterministic(v, r)
        verdicts.append(v)
    experiments = sorted({k[0] for k in base} & {k[0] for k in new})
    return Comparison(verdicts, same_testbed, _notes(base_meta, new_meta, experiments, same_testbed), effect, alpha)


def compare_runs(base_dir, new_dir, effect: float = EFFECT, alpha: float = ALPHA) -> Comparison:
    bdf, bmeta = load_run(base_dir)
    ndf, nmeta = load_run(new_dir)
    return compare(bdf, bmeta, ndf, nmeta, effect, alpha)


# -- the table ------------------------------------------------------------------------------------


def _fmt(x: float, unit: str) -> str:
    if math.isnan(x):
        return "nan"
    if unit == "s":
        return f"{x * 1e3:.3g} ms"
    if unit in ("B", "count", "px") and float(x).is_integer():
        return f"{int(x):,}" + (" B" if unit == "B" else "")
    return f"{x:.6g}"


def _delta(diff: float, base: float, unit: str) -> str:
    if math.isnan(diff):
        return "nan"
    if diff == 0:
        return "0"
    rel = f" ({diff / base:+.2%})" if base else ""
    return ("+" if diff > 0 else "-") + _fmt(abs(diff), unit) + rel


def _side(values: list[float], unit: str, kind: str) -> str:
    if not values:
        return "-"
    med = _fmt(float(np.median(values)), unit)
    return f"{med} n={len(values)}" if kind.startswith("timing") else med


def table(c: Comparison, only_changes: bool = False) -> str:
    head = ["status", "metric (experiment/scene/variant/metric)", "base", "new", "change", "why"]
    rows = [
        [v.status, v.name, _side(v.base, v.unit, v.kind), _side(v.new, v.unit, v.kind), v.change, v.why]
        for v in c.verdicts
        if not (only_changes and v.status == "PASS" and v.why == "equal")
    ]
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head[:-1])]
    line = lambda r: "  ".join(x.ljust(w) for x, w in zip(r, widths, strict=False)) + "  " + r[-1]  # noqa: E731
    counts: dict[str, int] = {}
    for v in c.verdicts:
        counts[v.status] = counts.get(v.status, 0) + 1
    out = [
        f"Rules: {tolerance_text()}; worse direction or any move of a metric with no good direction fails.",
        f"Timings (unit s): median ratio NEW/BASE beyond {c.effect:.0%} AND one-sided Mann-Whitney p < {c.alpha:g} "
        f"over the repeats, only on the same testbed ({'same' if c.same_testbed else 'NOT the same'} here); "
        "only the totals in harness.perf.rules.GATED_TIMINGS can fail, other timings are SHOWN.",
        *(f"Note: {n}" for n in c.notes),
        "",
        line(head),
        line(["-" * w for w in widths] + ["-" * 3]),
        *(line(r) for r in rows),
        "",
        "Summary: " + ", ".join(f"{k} {n}" for k, n in sorted(counts.items())),
    ]
    if c.problem:
        out.append(f"FAILED: {c.problem}")
    if c.failures:
        out.append(f"FAILED: {len(c.failures)} metric(s):")
        out += [
            f"  {v.status} {v.name}: {_side(v.base, v.unit, v.kind)} -> {_side(v.new, v.unit, v.kind)} "
            f"({v.change}); {v.why}"
            for v in c.failures
        ]
    elif not c.problem:
        out.append("OK: no regression.")
    return "\n".join(out)
