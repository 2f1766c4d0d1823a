"""Config validation: every bad key, type or value is named with its file."""

import pytest

from harness.config import config_path, load_config
from harness.errors import GridbenchError

GOOD = """
[run]
name = "t"
repeats = 2
[grid]
overlap = "bbox"
[[scenes]]
name = "fairy_forest"
scale = 0.01
"""


def write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_good_config(tmp_path):
    cfg = load_config(write(tmp_path, GOOD))
    assert cfg.run.repeats == 2 and cfg.grid.overlap == "bbox" and cfg.grid.rho == 5.0
    assert cfg.scenes[0].name == "fairy_forest" and cfg.scenes[0].scale == 0.01
    assert len(cfg.text_hash) == 12


@pytest.mark.parametrize(
    "edit, message",
    [
        (GOOD.replace("repeats = 2", "repats = 2"), r"unknown key run\.repats; allowed keys: name, device"),
        (GOOD.replace("repeats = 2", 'repeats = "2"'), r"run\.repeats must be int, got '2'"),
        (GOOD.replace('overlap = "bbox"', 'overlap = "sat"'), r"grid\.overlap = 'sat' is not one of bbox, exact"),
        (GOOD.replace('"fairy_forest"', '"fairy"'), r"scenes\[0\]\.name = 'fairy' is not a known scene"),
        (GOOD.replace("scale = 0.01", "scale = -1"), r"scenes\[0\]\.scale must be positive, got -1"),
        (GOOD.replace('"fairy_forest"', '"missing.ply"'), r"mesh file .*missing\.ply does not exist"),
        (GOOD + "\n[extra]\na = 1\n", r"unknown table \[extra\]"),
        (GOOD.replace("[grid]", "[render]\nskip = [8, 3]\n[grid]"), r"render\.skip\[1\] = 3 is not one of 2, 4, 8, 16"),
        (
            GOOD.replace("[grid]", "[render]\nslices = [4, 1]\n[grid]"),
            r"render\.slices\[1\] = 1 is not one of 0, 2, 4, 8, 16",
        ),
        (
            GOOD.replace("[grid]", "[render]\nslice_packets = [32]\n[grid]"),
            r"render\.slice_packets\[0\] = 32 is not one of 8, 16",
        ),
        (
            GOOD.replace("[grid]", '[render]\nslice_culls = ["boxes", "tight"]\n[grid]'),
            r"render\.slice_culls\[1\] = 'tight' is not one of bounds, boxes",
        ),
        (GOOD.replace("[[scenes]]", "[[scenes]]\nlabel = 3"), r"scenes\[0\]\.label must be str"),
        ("[run]\nname = 't'\n", "at least one \\[\\[scenes\\]\\]"),
        (GOOD + '\n[[scenes]]\nname = "fairy_forest"\n', "listed twice"),
        (GOOD.replace("[run]", "[run\n"), "not valid TOML"),
        (GOOD + "\n[render]\nsize = 0\n", r"render\.size must be positive"),
        (
            GOOD + '\n[accuracy]\nscenes = ["lucy"]\n',
            r"accuracy\.scenes\[0\] = 'lucy' is not a \[\[scenes\]\] entry; the entries: fairy_forest",
        ),
        (GOOD + '\n[accuracy]\nscenes = ["fairy_forest", "fairy_forest"]\n', r"accuracy\.scenes\[1\].*listed twice"),
    ],
)
def test_bad_configs_name_file_key_and_value(tmp_path, edit, message):
    p = write(tmp_path, edit)
    with pytest.raises(GridbenchError, match=message) as e:
        load_config(p)
    assert str(p) in str(e.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(GridbenchError, match="cannot read config"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize("name", ["paper", "smoke", "large", "variants", "effects", "devices", "gpu_check"])
def test_shipped_configs_load(name):
    cfg = load_config(config_path(name))
    assert cfg.scenes


def test_accuracy_scenes_choose_the_entries_it_measures(tmp_path):
    from harness.experiments.runner import measures

    two = GOOD + '\n[[scenes]]\nname = "conference"\nscale = 0.01\n'
    every = load_config(write(tmp_path, two))
    assert every.accuracy.scenes == () and all(measures(every, "accuracy", s.name) for s in every.scenes)
    one = load_config(write(tmp_path, two + '\n[accuracy]\nscenes = ["conference"]\n'))
    assert [s.name for s in one.scenes if measures(one, "accuracy", s.name)] == ["conference"]
    assert measures(one, "build", "fairy_forest") and measures(one, "render", "fairy_forest")
    paper = load_config(config_path("paper"))
    assert "lucy" in [s.name for s in paper.scenes] and not paper.accuracy.measures("lucy")


def test_triangle_forms_name_their_variants():
    """render.triangles traces every variant in each form; the flat form keeps the plain names."""
    from harness.experiments.render_variants import variants

    cfg = load_config(config_path("large"))
    todo = [t for t in variants(cfg.render) if t[2].lists == "plain"]
    flat = [(v, o) for v, _, o in todo if o.triangles == "flat"]
    indexed = [(v, o) for v, _, o in todo if o.triangles == "indexed"]
    assert [f"{v}+indexed" for v, _ in flat] == [v for v, _ in indexed]
    paper = variants(load_config(config_path("paper")).render)
    walks = {"compressed", "uncompressed", "compact", "rank"}  # the paper's walk: on indexed triangles only
    assert {v for v, _, o in paper if o.triangles == "indexed"} == {f"{w}+indexed" for w in walks}
    assert all(o.triangles == "flat" for v, _, o in paper if v.removesuffix("+indexed") not in walks)
    assert not walks & {v for v, _, _ in paper}


def test_the_paper_walk_forms_are_their_own_and_checked(tmp_path):
    """render.paper_walk_triangles sets the paper's walk's forms alone (empty: render.triangles'),
    and a form it does not know is refused by name."""
    from harness.experiments.render_variants import variants

    base = '[render]\nlayouts = ["compressed", "rank"]\nslices = [4]\n'
    both = load_config(
        write(tmp_path, base + 'paper_walk_triangles = ["flat", "indexed"]\n[[scenes]]\nname = "buddha"\n')
    )
    names = [v for v, _, _ in variants(both.render)]
    assert names[:2] == ["compressed", "rank"] and {"compressed+indexed", "rank+indexed"} <= set(names)
    assert not [v for v in names if "slices" in v and v.endswith("+indexed")]
    same = load_config(write(tmp_path, base + '[[scenes]]\nname = "buddha"\n'))
    assert not [v for v, _, _ in variants(same.render) if v.endswith("+indexed")]
    with pytest.raises(GridbenchError, match=r"render.paper_walk_triangles.*'boxed'.*flat"):
        load_config(write(tmp_path, base + 'paper_walk_triangles = ["boxed"]\n[[scenes]]\nname = "buddha"\n'))
