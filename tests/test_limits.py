"""Scene sizes are bounded by each step's measured cost: a scene that one step cannot hold is
refused before the run starts, and the message names that step."""

import re

import pytest

from harness import limits
from harness.cli import main
from harness.errors import GridbenchError
from harness.scenes import standin_count

CONFIG = '[run]\nname = "t"\n[render]\nsize = 64\n[[scenes]]\nname = "lucy"\nscale = SCALE\n'
GIB = 2**30


def _first_step_over(n: int, memory: int) -> str:
    return next(step for step in limits.STEPS if limits.step_bytes(step, n) > memory)


def test_each_step_bound_grows_with_the_memory():
    for step in limits.STEPS:
        small, large = limits.step_max_triangles(step, 2 * GIB), limits.step_max_triangles(step, 8 * GIB)
        assert 0 <= small < large
        assert limits.step_bytes(step, large) <= 8 * GIB < limits.step_bytes(step, large + 1000)


def test_a_scene_one_step_cannot_hold_is_refused_naming_the_step(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(limits, "memory_bytes", lambda: 3 * GIB)
    n = standin_count("lucy", 1.0)
    step = _first_step_over(n, 3 * GIB)
    with pytest.raises(GridbenchError, match=re.escape(f"the step {step!r} would hold about")):
        limits.check_triangles("lucy", n)
    fits = limits.max_triangles()
    assert limits.check_triangles("lucy", fits) == fits
    with pytest.raises(GridbenchError, match="would hold about"):
        limits.check_triangles("lucy", fits + 1000)
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG.replace("SCALE", "1.0"))
    assert main(["run", str(cfg), "--results", str(tmp_path / "r")]) == 2  # at load, before any step
    err = capsys.readouterr().err
    assert f"the step '{step}'" in err and "scenes[0].scale" in err
    assert not (tmp_path / "r").exists()
