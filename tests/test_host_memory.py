"""Peak host memory per phase: each phase's peak covers what it allocated, phases nest, and a run
records every phase in meta.json."""

import mmap

from harness import host_memory
from harness.host_memory import phase, take
from harness.results import load_run, new_run, row

MB = 1 << 20
SLACK = 16 * MB  # freed heap that an earlier phase left resident and a later one may reuse


def _touch(nbytes: int) -> int:
    """Make `nbytes` resident and release them again: an anonymous mapping written once per page,
    never heap pages that an earlier test freed and the allocator kept (a numpy array of the same
    size may reuse those, so the process's resident size would not grow). Returns the pages."""
    pages = 0
    with mmap.mmap(-1, nbytes) as m:
        for offset in range(0, nbytes, mmap.PAGESIZE):
            m[offset] = 1
            pages += 1
    return pages


def test_a_phase_peak_covers_the_array_it_allocated():
    take()
    with phase("outer"):
        _touch(64 * MB)
    got = take()["outer"]
    assert got["peak_rss_bytes"] >= got["start_rss_bytes"] + 64 * MB - SLACK


def test_nested_phases_have_their_own_peaks_and_the_parent_sees_them():
    take()
    with phase("scene"):
        with phase("small"):
            _touch(8 * MB)
        with phase("large"):
            _touch(96 * MB)
        after = host_memory.rss_bytes()
    got = take("scene")
    assert set(got) == {"scene", "scene/small", "scene/large"}
    small, large, scene = got["scene/small"], got["scene/large"], got["scene"]
    assert large["peak_rss_bytes"] >= large["start_rss_bytes"] + 96 * MB - SLACK
    assert small["peak_rss_bytes"] >= small["start_rss_bytes"]
    assert scene["peak_rss_bytes"] >= max(large["peak_rss_bytes"], after)
    if host_memory.METHOD == "vmhwm":  # the peak was reset after "large": "small" ran before it
        assert small["peak_rss_bytes"] < large["peak_rss_bytes"]


def test_take_keeps_other_scenes_phases():
    take()
    with phase("render/lucy"):
        pass
    with phase("render/lucy2"):
        pass
    assert set(take("render/lucy")) == {"render/lucy"}
    assert set(take()) == {"render/lucy2"}


def test_a_run_records_every_phase_and_the_scene_triangles(tmp_path):
    run = new_run("mem", tmp_path)

    def measure():
        with phase("compressed"):
            _touch(32 * MB)
        return [row("build", "s", "compressed", "nh", 1, "count")]

    run.timed("scene/s", lambda: None)
    run.add_peaks({"scene/s": {"triangles": 1000}})
    run.measure_part("build", "s", measure)
    _, meta = load_run(run.finish({"testbed": {"cpu": "test"}}))
    peaks, starts = meta["peak_rss_bytes"], meta["start_rss_bytes"]
    assert set(peaks) == {"scene/s", "build/s", "build/s/compressed"} == set(starts)
    assert peaks["build/s/compressed"] >= starts["build/s/compressed"] + 32 * MB - SLACK
    assert peaks["build/s"] >= peaks["build/s/compressed"]
    assert meta["triangles"] == {"scene/s": 1000}
    assert meta["peak_rss_method"] in ("vmhwm", "ru_maxrss")


def test_the_report_shows_each_phase_with_its_bytes_per_triangle():
    from harness.report.host_memory import phase_rows, phases_table

    meta = {
        "base_rss_bytes": 100 * MB,
        "peak_rss_bytes": {"scene/a": 110 * MB, "build/a": 200 * MB, "build/a/rank": 150 * MB},
        "wall_s": {"scene/a": 1.5, "build/a": 9.0},
        "triangles": {"scene/a": MB},
    }
    rows = phase_rows(meta)
    assert rows == [
        ("build/a", 9.0, 200.0 * MB, 100.0),
        ("build/a/rank", None, 150.0 * MB, 50.0),
        ("scene/a", 1.5, 110.0 * MB, 10.0),
    ]
    html = phases_table(meta)
    assert "build/a/rank" in html and ">100<" in html
    assert phases_table({}) == ""  # a run from before peaks were recorded
