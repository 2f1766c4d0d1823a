"""Run folders: atomic parts, resume, no overwrite, and incomplete runs never look complete."""

import json

import pandas as pd
import pytest

from harness.errors import GridbenchError
from harness.results import COLUMNS, latest_run, load_run, new_run, resume_run, row


def test_run_lifecycle(tmp_path):
    run = new_run("smoke", tmp_path)
    assert run.dir.name.endswith(".partial")
    run.write_part("build", "lucy", [row("build", "lucy", "compressed", "nh", 5, "count")], seconds=2.5)
    assert run.has_part("build", "lucy") and not run.has_part("render", "lucy")
    with pytest.raises(GridbenchError, match=r"no complete run"):
        latest_run(tmp_path)
    with pytest.raises(GridbenchError, match=r"interrupted run"):
        load_run(run.dir)
    resumed = resume_run(run.run_id, tmp_path)
    resumed.write_part("render", "lucy", [row("render", "lucy", "compressed", "frame_s", 0.5, "s", 1)], seconds=1.25)
    resumed.add_wall("scene/lucy", 0.5)
    resumed.add_wall("scene/lucy", 0.25)  # a scene loaded again by the resumed run: its times add up
    final = resumed.finish({"testbed": {"cpu": "test"}})
    df, meta = load_run(final)
    assert list(df.columns) == COLUMNS and len(df) == 2 and meta["status"] == "complete"
    # the wall time of every part, the interrupted run's included, and nothing left beside results.csv
    assert meta["wall_s"] == {"build/lucy": 2.5, "render/lucy": 1.25, "scene/lucy": 0.75}
    assert sorted(p.name for p in final.iterdir()) == ["files", "meta.json", "results.csv"]
    assert latest_run(tmp_path) == final
    with pytest.raises(GridbenchError, match=r"already complete"):
        resume_run(run.run_id, tmp_path)


def test_runs_never_share_a_folder(tmp_path):
    a, b = new_run("x", tmp_path), new_run("x", tmp_path)
    assert a.dir != b.dir


def test_load_run_rejects_missing_files(tmp_path):
    d = tmp_path / "broken"
    d.mkdir()
    (d / "meta.json").write_text(json.dumps({}))
    with pytest.raises(GridbenchError, match=r"results.csv is missing"):
        load_run(d)
    pd.DataFrame({"experiment": ["a"]}).to_csv(d / "results.csv", index=False)
    with pytest.raises(GridbenchError, match=r"missing columns"):
        load_run(d)
