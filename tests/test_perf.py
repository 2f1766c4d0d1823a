"""harness.perf: the comparison and its gates, history, A/B merging, and one planted regression
caught through the real runner (overlap test `bbox` instead of `exact`)."""

import json

import numpy as np
import pytest

from harness.cli import main
from harness.errors import GridbenchError
from harness.perf import ab as perf_ab
from harness.perf import history as perf_history
from harness.perf.baseline import save_baseline
from harness.perf.compare import compare_runs, smallest_p, table
from harness.perf.rules import INFORMATIONAL, rule
from harness.results import new_run, row

TESTBED = {
    "cpu": "Test CPU",
    "cpu_cores": "2",
    "cl_device": "pocl-test",
    "cl_driver_version": "3.0",
    "cl_platform_version": "OpenCL 3.0 PoCL",
    "git_commit": "abc",
    "git_dirty": "False",
}
VERSIONS = {
    e: {"benchmark": f"bench-{e}", "kernels": "k1", "programs": "p1", "config": "c1"} for e in ("build", "render")
}


def make_run(
    root,
    *,
    refs=1000,
    nbytes=50_000,
    agreement=1.0,
    times=None,
    frame=None,
    testbed=TESTBED,
    versions=VERSIONS,
    embree_bytes=9e6,
    drop=(),
):
    """A synthetic complete run: deterministic build and render rows plus timed repeats."""
    rng = np.random.default_rng(0)
    times = rng.normal(0.020, 0.0004, 8) if times is None else times
    frame = rng.normal(0.050, 0.001, 8) if frame is None else frame
    build = [
        row("build", "lucy", "compressed", "references", refs, "count"),
        row("build", "lucy", "compressed", "bytes_total", nbytes, "B"),
        row("build", "lucy", "compressed", "triangles", 500, "count"),
        row("build", "lucy", "compressed", "references_per_triangle", refs / 500, "ratio"),
    ]
    build += [row("build", "lucy", "compressed", "build_total_s", t, "s", i) for i, t in enumerate(times)]
    render = [
        row("render", "lucy", "compressed", "agreement", agreement, "share"),
        row("render", "lucy", "compressed", "cells_per_ray", 10.5, "mean"),
        row("render", "lucy", "embree-16c-fast-medium", "bytes_total", embree_bytes, "B"),
    ]
    render += [row("render", "lucy", "compressed", "frame_s", t, "s", i) for i, t in enumerate(frame)]
    run = new_run("synthetic", root)
    run.write_part("build", "lucy", [r for r in build if r["metric"] not in drop])
    run.write_part("render", "lucy", [r for r in render if r["metric"] not in drop])
    return run.finish({"run_id": run.run_id, "testbed": testbed, "versions": versions, "config_path": "configs/t.toml"})


def rewrite_results(run, text: str) -> None:
    """A finished run's results.csv replaced, and resealed as if the runner had written it (a
    changed file is otherwise refused: harness.results.load_run)."""
    from harness.results import DIGEST, results_digest

    (run / "results.csv").write_text(text)
    meta = json.loads((run / "meta.json").read_text())
    (run / "meta.json").write_text(json.dumps(dict(meta, **{DIGEST: results_digest(run / "results.csv")})))


def status(c, name):
    return next(v for v in c.verdicts if v.name == name)


def test_identical_runs_pass(tmp_path):
    a, b = make_run(tmp_path), make_run(tmp_path)
    c = compare_runs(a, b)
    assert not c.failures and c.same_testbed
    assert {v.status for v in c.verdicts} == {"PASS", "INFO"}
    assert main(["compare", str(a), str(b)]) == 0


def test_planted_deterministic_regression_fails_and_names_the_metric(tmp_path, capsys):
    base, new = make_run(tmp_path), make_run(tmp_path, refs=1300, nbytes=61_000)
    c = compare_runs(base, new)
    failed = {v.name: v.status for v in c.failures}
    assert failed == {
        "build/lucy/compressed/references": "REGRESSION",
        "build/lucy/compressed/bytes_total": "REGRESSION",
        "build/lucy/compressed/references_per_triangle": "REGRESSION",
    }
    assert main(["compare", str(base), str(new)]) == 1
    out = capsys.readouterr().out
    assert "FAILED: 3 metric(s)" in out and "REGRESSION build/lucy/compressed/references: 1,000 -> 1,300" in out


def test_better_deterministic_metric_is_reported_not_failed(tmp_path):
    c = compare_runs(make_run(tmp_path), make_run(tmp_path, refs=900, nbytes=45_000))
    assert not c.failures and status(c, "build/lucy/compressed/references").status == "IMPROVED"


def test_lower_agreement_fails_and_unknown_direction_change_fails(tmp_path):
    base = make_run(tmp_path)
    c = compare_runs(base, make_run(tmp_path, agreement=0.999))
    assert status(c, "render/lucy/compressed/agreement").status == "REGRESSION"
    new = make_run(tmp_path)
    df_path = new / "results.csv"
    rewrite_results(new, df_path.read_text().replace("triangles,500.0", "triangles,501.0"))
    assert status(compare_runs(base, new), "build/lucy/compressed/triangles").status == "CHANGED"


def test_timing_noise_within_gates_passes(tmp_path):
    rng = np.random.default_rng(1)
    base = make_run(tmp_path, times=0.020 * rng.lognormal(0, 0.05, 8), frame=0.05 * rng.lognormal(0, 0.05, 8))
    new = make_run(tmp_path, times=0.021 * rng.lognormal(0, 0.05, 8), frame=0.05 * rng.lognormal(0, 0.05, 8))
    c = compare_runs(base, new)
    assert not c.failures
    assert status(c, "build/lucy/compressed/build_total_s").status == "PASS"
    # a large but insignificant move (one wild repeat each side, medians apart) is noise, not a verdict
    wild = make_run(tmp_path, times=np.array([0.02, 0.02, 0.02, 0.02, 0.03, 0.03, 0.03, 0.03]))
    wild2 = make_run(tmp_path, times=np.array([0.02, 0.02, 0.02, 0.03, 0.03, 0.03, 0.03, 0.031]))
    v = status(compare_runs(wild, wild2), "build/lucy/compressed/build_total_s")
    assert v.status == "PASS" and "noise" in v.why


def test_real_slowdown_with_enough_repeats_is_a_regression(tmp_path):
    rng = np.random.default_rng(2)
    base = make_run(tmp_path, times=0.020 * rng.lognormal(0, 0.05, 8))
    new = make_run(tmp_path, times=0.026 * rng.lognormal(0, 0.05, 8))
    c = compare_runs(base, new)
    v = status(c, "build/lucy/compressed/build_total_s")
    assert v.status == "REGRESSION" and "slower by" in v.why and "Mann-Whitney" in v.why
    assert [f.name for f in c.failures] == [v.name]
    faster = status(compare_runs(new, base), v.name)
    assert faster.status == "IMPROVED" and not faster.fails


def test_different_testbed_shows_timings_but_does_not_judge_them(tmp_path):
    rng = np.random.default_rng(3)
    base = make_run(tmp_path, times=0.020 * rng.lognormal(0, 0.05, 8))
    other = dict(TESTBED, cpu="Another CPU")
    new = make_run(tmp_path, times=0.030 * rng.lognormal(0, 0.05, 8), testbed=other)
    c = compare_runs(base, new)
    v = status(c, "build/lucy/compressed/build_total_s")
    assert not c.same_testbed and v.status == "NOT-JUDGED" and "different testbed" in v.why
    assert v.change.startswith("x1.") and not c.failures
    assert "testbeds differ" in table(c)
    # deterministic metrics are still judged across testbeds
    assert compare_runs(base, make_run(tmp_path, refs=1001, testbed=other)).failures


def test_too_few_repeats_are_not_judged(tmp_path):
    assert smallest_p(2, 2) > 0.05 > smallest_p(4, 4)
    c = compare_runs(make_run(tmp_path, times=[0.02, 0.021]), make_run(tmp_path, times=[0.04, 0.041]))
    v = status(c, "build/lucy/compressed/build_total_s")
    assert v.status == "NOT-JUDGED" and "not enough repeats" in v.why


def test_changed_benchmark_version_is_not_compared(tmp_path):
    changed = dict(VERSIONS, build=dict(VERSIONS["build"], benchmark="bench-build-v2"))
    c = compare_runs(make_run(tmp_path), make_run(tmp_path, refs=2000, versions=changed))
    v = status(c, "build/lucy/compressed/references")
    assert v.status == "NOT-COMPARED" and "changed benchmark" in v.why and not c.failures
    assert status(c, "render/lucy/compressed/agreement").status == "PASS"


def test_changed_kernels_are_compared_and_named(tmp_path):
    changed = dict(VERSIONS, build=dict(VERSIONS["build"], kernels="k2"))
    c = compare_runs(make_run(tmp_path), make_run(tmp_path, refs=1100, versions=changed))
    assert status(c, "build/lucy/compressed/references").status == "REGRESSION"
    assert any("code under test changed (kernels)" in n for n in c.notes)


def test_missing_metric_fails_and_informational_is_never_judged(tmp_path):
    assert ("render", "embree-*", "bytes_total") in INFORMATIONAL
    assert rule("render", "embree-16c-fast-medium", "bytes_total", "B").kind == "info"
    assert rule("render", "compressed", "bytes_total", "B").kind == "deterministic"
    c = compare_runs(make_run(tmp_path), make_run(tmp_path, drop=("cells_per_ray",), embree_bytes=4e7))
    assert status(c, "render/lucy/compressed/cells_per_ray").status == "MISSING"
    assert status(c, "render/lucy/embree-16c-fast-medium/bytes_total").status == "INFO"
    assert [v.name for v in c.failures] == ["render/lucy/compressed/cells_per_ray"]


def test_json_output_and_baseline_copy(tmp_path):
    run = make_run(tmp_path / "r")
    base = save_baseline(run, tmp_path / "baseline")
    assert sorted(p.name for p in base.iterdir()) == ["meta.json", "results.csv"]
    out = tmp_path / "v.json"
    assert main(["compare", str(base), str(run), "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert rows and all(not r["fails"] for r in rows)


def test_history_appends_once_per_run_and_keys_by_testbed(tmp_path):
    a, b = make_run(tmp_path), make_run(tmp_path, testbed=dict(TESTBED, cpu="Other"))
    path, added = perf_history.append(a)
    assert added and path == tmp_path / "history.jsonl"
    assert perf_history.append(a) == (path, False)
    perf_history.append(b)
    entries = perf_history.load(path)
    assert len(entries) == 2
    mine = perf_history.for_testbed(entries, entries[0]["testbed_key"])
    assert [e["run_id"] for e in mine] == [a.name]
    assert mine[0]["metrics"]["build/lucy/compressed/build_total_s"]["n"] == 8
    with open(path, "a") as f:
        f.write('{"torn')  # an interrupted append: named, not skipped (the next append would glue onto it)
    with pytest.raises(GridbenchError, match=r"history.jsonl, line 3: .*a torn last line"):
        perf_history.load(path)


def test_report_draws_history_of_this_testbed(tmp_path):
    from harness.report import build_report

    runs = [make_run(tmp_path / "results", refs=1000 + i) for i in range(3)]
    for r in runs:
        perf_history.append(r)
    page = build_report(runs[-1], tmp_path / "reports").read_text()
    assert 'id="history"' in page and "history.png" in page and "this run" in page
    lone = make_run(tmp_path / "elsewhere")
    page = build_report(lone, tmp_path / "reports2").read_text()
    assert "No earlier run on this testbed" in page


def test_ab_merge_takes_each_rounds_median_as_one_sample(tmp_path):
    runs = [make_run(tmp_path, times=[0.02 + k, 0.021 + k, 0.05 + k]) for k in (0.0, 0.1, 0.2)]
    merged = perf_ab.merge(runs, tmp_path / "merged")
    from harness.results import load_run

    df, meta = load_run(merged)
    t = df[df.metric == "build_total_s"].sort_values("repeat")
    assert list(t.repeat) == [0, 1, 2] and np.allclose(t.value, [0.021, 0.121, 0.221])
    assert meta["rounds"] == [r.name for r in runs]
    refs = df[df.metric == "references"]
    assert len(refs) == 3 and set(refs.value) == {1000.0}


def test_stage_timings_are_shown_not_gated(tmp_path):
    base, new = make_run(tmp_path / "a"), make_run(tmp_path / "b")
    for run, factor in ((base, 1.0), (new, 1.5)):
        p = run / "results.csv"
        rows = [
            row("build", "lucy", "compressed", "stage_fill_offsets_s", 0.01 * factor * (1 + 0.01 * i), "s", i)
            for i in range(8)
        ]
        rewrite_results(
            run,
            p.read_text()
            + "".join(
                f"{r['experiment']},{r['scene']},{r['variant']},{r['metric']},{r['value']},{r['unit']},{r['repeat']}\n"
                for r in rows
            ),
        )
    c = compare_runs(base, new)
    v = status(c, "build/lucy/compressed/stage_fill_offsets_s")
    assert v.status == "SHOWN" and "regression" in v.why and not c.failures


@pytest.fixture(scope="module")
def overlap_runs(tmp_path_factory):
    """The same tiny build measured with the exact overlap test and with `bbox`, via the runner."""
    from harness.config import load_config
    from harness.experiments.runner import run_config

    root = tmp_path_factory.mktemp("planted")
    out = {}
    for overlap in ("exact", "bbox"):
        path = root / f"tiny_{overlap}.toml"
        path.write_text(
            f'[run]\nname = "tiny"\nrepeats = 1\n[grid]\noverlap = "{overlap}"\n'
            '[[scenes]]\nname = "fairy_forest"\nscale = 0.01\n'
        )
        out[overlap] = run_config(load_config(path), only=["figure3"], root=root, progress=False)
    return out


def test_planted_bbox_overlap_is_caught_through_the_runner(overlap_runs):
    from harness.results import load_run

    _, meta = load_run(overlap_runs["bbox"])
    assert set(meta["versions"]["build"]) == {"benchmark", "kernels", "programs", "config"}
    c = compare_runs(overlap_runs["exact"], overlap_runs["bbox"])
    failed = {v.name for v in c.failures}
    assert {"build/fairy_forest/compressed/references", "build/fairy_forest/compressed/bytes_total"} <= failed
    assert any("code under test changed" in n and "config" in n for n in c.notes)
    assert not compare_runs(overlap_runs["exact"], overlap_runs["exact"]).failures
