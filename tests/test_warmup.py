"""The kernel warm-up: its jobs build every program a run builds, and its pool fills PoCL's cache."""

import dataclasses

import pytest

from harness import cl
from harness.config import load_config
from harness.experiments import warmup
from harness.experiments.runner import MODULES, measurements_for, run_config

# Every per-scene experiment and the sweep, on a few triangles: the render variants with skipping
# and the slice walk's boxed cull, an accuracy walk on both overlaps, the crack test, Figure 1.
TINY = """
[run]
name = "tiny"
repeats = 1
frames = 1
[render]
size = 16
layouts = ["compressed", "rank"]
skip = [8]
slices = [4]
slice_packets = [8]
slice_culls = ["boxes"]
embree_modes = ["16c-fast-medium"]
[[scenes]]
name = "conference"
scale = 0.004
[accuracy]
intersections = ["mt"]
traversals = ["dda"]
overlaps = ["bbox", "exact"]
size = 16
frames = 1
crack_scenes = ["watertight_sphere"]
crack_directions = 1
[figure5]
scene = "conference"
scales = [0.004]
repeats = 1
"""


@pytest.fixture
def programs(monkeypatch):
    """Every (kernel file, defines) that `Device.program` is asked for while the fixture is on."""
    asked: set = set()
    program = cl.Device.program

    def recording(self, filename, defines=None):
        asked.add((filename, tuple(sorted((defines or {}).items()))))
        return program(self, filename, defines)

    monkeypatch.setattr(cl.Device, "program", recording)
    return asked


def test_warm_jobs_build_every_program_the_run_builds(tmp_path, programs, monkeypatch):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    cfg = load_config(path)
    jobs = warmup.jobs_for(cfg, measurements_for(cfg.experiments.enabled()))
    builds, traces = warmup.ordered(jobs)
    assert len(builds) == len(set(builds)) and all(job[0] == "build" for job in builds)
    warmer = warmup.Warmer(cl.Device(), cfg.grid.rho, cfg.grid.row_order)
    for job in builds + traces:
        warmer.run(job)
    warmed = set(programs)
    programs.clear()
    monkeypatch.setattr(warmup, "wanted", lambda device: False)  # the run alone, in this process
    run_dir = run_config(cfg, root=tmp_path / "results", progress=False)
    assert programs and programs <= warmed, sorted(programs - warmed)
    assert {f for f, _ in programs} >= {"trace.cl", "build_compressed.cl", "build_uniform.cl", "build_rank.cl"}
    assert run_dir.is_dir()


def test_every_measurement_has_warm_up_jobs():
    assert set(warmup.JOBS) == set(MODULES)


@pytest.mark.slow  # cold compiles in a cache of its own; test_reproduce's run goes through the pool too
def test_the_pool_fills_a_cold_kernel_cache(tmp_path, monkeypatch):
    """Jobs run in spawned processes that inherit the run's environment, so a fresh
    POCL_CACHE_DIR is filled by them and not by this process, which leaves its stamp there."""
    cache = tmp_path / "pocl"
    monkeypatch.setenv("POCL_CACHE_DIR", str(cache))
    jobs = [warmup.build_job("uncompressed", "bbox"), warmup.build_job("compact", "bbox")]
    device = cl.Device()
    assert warmup.warm_kernels(device, None, jobs, 5.0, "increasing", workers=2) == 2
    assert warmup.stamp(device, jobs).is_file() and len(list(cache.iterdir())) > 1
    assert warmup.warm_kernels(device, None, jobs, 5.0, "increasing", workers=2) == 0  # stamped: not again


def test_only_pocl_with_its_cache_is_warmed(monkeypatch):
    pocl = dataclasses.make_dataclass("D", [("alias", str)])
    assert warmup.wanted(pocl("pocl")) and not warmup.wanted(pocl("intel"))
    monkeypatch.setenv("POCL_KERNEL_CACHE", "0")
    assert not warmup.wanted(pocl("pocl"))
