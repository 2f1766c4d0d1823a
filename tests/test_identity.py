"""harness.perf.identity: the metric identity and the hashes of the code under test beside it."""

from __future__ import annotations

import dataclasses

from harness.config import load_config
from harness.perf.identity import versions

MODULES = {"build": "harness.experiments.builds"}


def test_programs_hash_follows_what_the_device_compiled(device):
    cfg = load_config("configs/smoke.toml")
    before = versions(cfg, MODULES, device)["build"]
    assert versions(cfg, MODULES, device) == {"build": before}  # the same state hashes the same
    n = len(device.programs)
    device.program("build_uniform.cl", {"GRIDBENCH_IDENTITY_PROBE": 1})
    assert len(device.programs) == n + 1
    after = versions(cfg, MODULES, device)["build"]
    assert after["programs"] != before["programs"]
    assert {k: v for k, v in after.items() if k != "programs"} == {k: v for k, v in before.items() if k != "programs"}


def test_the_benchmark_hash_is_the_module_and_its_workload_not_the_sample_size():
    cfg = load_config("configs/smoke.toml")
    bench = versions(cfg, {"figure5": "harness.experiments.sweep"})["figure5"]["benchmark"]
    fewer = dataclasses.replace(cfg, figure5=dataclasses.replace(cfg.figure5, repeats=cfg.figure5.repeats + 1))
    assert versions(fewer, {"figure5": "harness.experiments.sweep"})["figure5"]["benchmark"] == bench
    other_scales = dataclasses.replace(cfg, figure5=dataclasses.replace(cfg.figure5, scales=(0.5,)))
    assert versions(other_scales, {"figure5": "harness.experiments.sweep"})["figure5"]["benchmark"] != bench
    assert versions(cfg, {"figure5": "harness.experiments.builds"})["figure5"]["benchmark"] != bench
