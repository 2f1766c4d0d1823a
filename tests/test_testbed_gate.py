"""The gate across testbeds: a run with Embree capped at AVX2 (GRIDBENCH_EMBREE_ISA) judged against
a native one. Timings and Embree's own figures move with the ISA and are shown, not judged; our
deterministic figures (bytes, counts, our grids' hits and accuracy) stay gated."""

import pytest

from harness import testbed
from harness.perf.compare import compare_runs
from harness.results import load_run, row
from harness.trace.peer import ISA_ENV

CONFIG = """
[run]
name = "isa"
repeats = 1
frames = 2
[render]
size = 32
layouts = ["compressed"]
skip = []
slices = []
embree_modes = ["1i-robust-medium"]
[accuracy]
size = 32
frames = 1
intersections = ["mt"]
traversals = ["dda"]
overlaps = ["exact"]
crack_scenes = ["watertight_sphere"]
crack_directions = 1
[experiments]
accuracy = true
[[scenes]]
name = "conference"
scale = 0.01
"""


@pytest.fixture(scope="module")
def isa_runs(tmp_path_factory):
    from harness.config import load_config
    from harness.experiments.runner import run_config

    root = tmp_path_factory.mktemp("isa")
    path = root / "isa.toml"
    path.write_text(CONFIG)
    runs = {}
    with pytest.MonkeyPatch.context() as mp:
        for isa in ("", "avx2"):
            mp.setenv(ISA_ENV, isa)
            cfg = load_config(path)
            runs[isa or "native"] = run_config(cfg, only=["table1", "accuracy"], root=root, progress=False)
    return runs


def test_a_capped_isa_is_another_testbed_with_the_cap_recorded(isa_runs):
    native, avx2 = (load_run(isa_runs[k])[1]["testbed"] for k in ("native", "avx2"))
    assert avx2["embree_device_config"] == "max_isa=avx2" and "16" not in avx2["embree_native_packets"].split()
    assert avx2["embree_oracle_isa_target"] == native["embree_oracle_isa_target"]  # embreex stays native
    # the cap is part of both keys exactly when it changed the ISA Embree ran at (on an AVX2 CPU it does not)
    moved = native["embree_isa_target"] != avx2["embree_isa_target"]
    assert (testbed.testbed_key(native) != testbed.testbed_key(avx2)) == moved
    assert (testbed.embree_key(native) != testbed.embree_key(avx2)) == moved


def test_the_gate_passes_a_capped_run_against_a_native_baseline(isa_runs):
    c = compare_runs(isa_runs["native"], isa_runs["avx2"])
    assert not c.failed, [(v.name, v.why) for v in c.failures] or c.problem
    df, _ = load_run(isa_runs["avx2"])
    ours = [v for v in c.verdicts if v.kind == "deterministic" and not v.variant.startswith("embree-")]
    assert ours and all(v.status == "PASS" for v in ours), [v.name for v in ours if v.status != "PASS"]
    embree = [v for v in c.verdicts if v.variant.startswith("embree-") and v.kind == "deterministic"]
    assert embree  # the peer's and the oracle's accuracy rows and crack counts
    same = testbed.embree_key(load_run(isa_runs["native"])[1]["testbed"]) == testbed.embree_key(
        load_run(isa_runs["avx2"])[1]["testbed"]
    )
    assert all(v.status == ("PASS" if same else "INFO") for v in embree), [(v.name, v.status) for v in embree]
    assert set(df[df.variant == "embree-fast"].metric) >= {"packet", "t_rel_mean", "frame_s"}


def test_embree_figures_are_judged_on_the_same_embree_key_only(tmp_path):
    from harness.results import new_run

    tb = {"cpu": "c", "embree_version": "4.4.0", "embree_isa_target": "AVX512", "embree_oracle_isa_target": "AVX512"}

    def run(value, testbed):
        r = new_run("synthetic", tmp_path)
        r.write_part(
            "accuracy",
            "s",
            [
                row("accuracy", "s", "embree-fast", "t_rel_mean", value, "ratio"),
                row("accuracy", "s", "mt-dda-exact", "t_rel_mean", 1e-7, "ratio"),
            ],
        )
        return r.finish({"run_id": r.run_id, "testbed": testbed, "versions": {}, "config_path": "t.toml"})

    base = run(1e-7, tb)
    moved = compare_runs(base, run(2e-7, tb))  # same Embree, same ISA: a move of Embree's figure fails
    assert [v.name for v in moved.failures] == ["accuracy/s/embree-fast/t_rel_mean"]
    other = compare_runs(base, run(2e-7, dict(tb, embree_isa_target="AVX2")))
    assert not other.failed and any("Embree ran at another version or ISA" in n for n in other.notes)
    assert next(v for v in other.verdicts if v.variant == "embree-fast").status == "INFO"
