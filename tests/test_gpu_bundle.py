"""The GPU bundle (harness.bundle) and its offline install and run (.ci/gpu-run).

The fast tests check the bundle's logic on made-up resolutions: which distributions it takes, the
target's platform tags, the budget. The slow one makes a real bundle for the interpreter the tests
run under, plus PoCL for a CPU device, installs it without an index into a stand-in for a bare GPU
image and runs configs/gpu_check.toml through .ci/gpu-run (downloads from PyPI; minutes)."""

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from harness import ROOT
from harness.bundle import (
    IMAGE,
    MIB,
    Target,
    canonical,
    choose,
    closure,
    groups,
    make_bundle,
    pinned,
    pins,
    summary,
)
from harness.errors import GridbenchError

MARKERS = Target("3.12").markers()


def test_the_target_accepts_every_manylinux_tag_up_to_its_glibc():
    tags = Target("3.12", "2.28").platforms()
    assert tags[0] == "manylinux_2_28_x86_64" and "manylinux_2_17_x86_64" in tags
    assert "manylinux_2_29_x86_64" not in tags and "manylinux2014_x86_64" in tags
    args = Target("3.11").pip_args()
    assert args[:2] == ["--python-version", "3.11"] and "--only-binary=:all:" in args
    assert args.count("--platform") == len(Target("3.11").platforms())


@pytest.mark.parametrize(("python", "glibc"), [("3", "2.28"), ("3.12.1", "2.28"), ("3.12", "2.5"), ("3.12", "x")])
def test_a_bad_target_is_named(python, glibc):
    with pytest.raises(GridbenchError, match="bundle target"):
        Target(python, glibc)


def test_pins_come_from_the_requirements_file(tmp_path):
    req = tmp_path / "requirements.txt"
    req.write_text("# a comment\nnumpy==2.4.6\nOpenImageIO==3.2.2.0  # images\n\nscikit_build_core==1.2.0\n")
    pin = pins(req)
    assert pin == {
        "numpy": "numpy==2.4.6",
        "openimageio": "OpenImageIO==3.2.2.0",
        "scikit-build-core": "scikit_build_core==1.2.0",
    }
    assert pinned(["openimageio", "tqdm"], pin) == ["OpenImageIO==3.2.2.0", "tqdm"]
    assert "pyopencl" in pins() and "embreex" in pins()  # the project's own file


def _meta(**requires):
    return {canonical(name): {"name": name, "version": "1", "requires_dist": reqs} for name, reqs in requires.items()}


def test_the_closure_follows_markers_and_extras():
    meta = _meta(
        a=["b>=1", "c; python_version < '3.0'", "d[x]", "absent-from-resolution"],
        b=[],
        c=[],
        d=["e; extra == 'x'", "f", "g; sys_platform == 'win32'"],
        e=[],
        f=[],
        g=[],
    )
    assert closure(["a"], meta, MARKERS) == {"a", "b", "d", "e", "f"}
    assert closure(["d"], meta, MARKERS) == {"d", "f"}
    assert closure(["d[x]==1"], meta, MARKERS) == {"d", "e", "f"}


def test_the_bundle_takes_only_what_the_image_lacks():
    meta = _meta(
        numpy=[],
        pandas=["numpy", "tzdata"],
        tzdata=[],
        pyopencl=["numpy", "pytools>=2024"],
        pytools=["platformdirs", "typing_extensions"],
        platformdirs=[],
        typing_extensions=[],
        tqdm=[],
        embreex=["numpy"],
        OpenImageIO=["numpy", "typing_extensions"],
        **{name: [] for name in IMAGE if canonical(name) not in ("numpy", "pandas")},
    )
    need, parts = groups(meta, MARKERS, ["pyopencl==1", "tqdm"], {"embree": ["embreex"], "images": ["OpenImageIO"]})
    assert need == ["platformdirs", "pyopencl", "pytools", "tqdm", "typing-extensions"]
    assert parts == {"embree": ["embreex"], "images": ["openimageio"]}  # typing_extensions came with pyopencl


def test_optional_parts_are_taken_in_turn_while_they_fit():
    included, left = choose(10 * MIB, {"embree": 40 * MIB, "images": 20 * MIB, "meshes": 5 * MIB}, 60 * MIB)
    assert included == ["embree", "meshes"]
    assert left == {"images": "20.0 MiB would take the bundle to 70.0 MiB"}
    assert choose(60 * MIB, {"embree": 1}, 60 * MIB) == ([], {"embree": "0.0 MiB would take the bundle to 60.0 MiB"})
    with pytest.raises(GridbenchError, match=r"required wheels take 60.0 MiB, over the budget of 59.0 MiB"):
        choose(60 * MIB, {}, 59 * MIB)


def test_a_bundle_does_not_replace_a_folder_that_is_not_one(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(GridbenchError, match="is not a bundle"):
        make_bundle(tmp_path / "mine", tree_bytes=0)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"
    with pytest.raises(GridbenchError, match="--without everything: the optional parts are embree, images, meshes"):
        make_bundle(tmp_path / "new", without=("everything",), tree_bytes=0)


def _bare_image(prefix: Path) -> Path:
    """A stand-in for a bare GPU image: a fresh virtual environment that sees only the image's
    packages (and pip) of this test's environment, linked into its site-packages. Returns its python."""
    from packaging.markers import default_environment

    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(prefix)], check=True)
    site = Path(
        subprocess.run(
            [prefix / "bin" / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    dists = {canonical(d.metadata["Name"]): d for d in metadata.distributions()}
    meta = {name: {"requires_dist": d.requires or []} for name, d in dists.items()}
    for name in sorted(closure([*IMAGE, "pip"], meta, dict(default_environment()))):
        d = dists[name]
        for top in {Path(str(f)).parts[0] for f in d.files or [] if not str(f).startswith("..")}:
            src = Path(str(d.locate_file(top)))
            if src.exists() and not (site / top).exists():
                (site / top).symlink_to(src)
    return prefix / "bin" / "python"


@pytest.mark.slow
def test_a_bundle_installs_offline_and_runs_a_small_config(tmp_path):
    target = Target(f"{sys.version_info.major}.{sys.version_info.minor}")
    manifest = make_bundle(tmp_path / "bundle", target, extra=("pocl-binary-distribution",))
    files = {p.name: p.stat().st_size for p in (tmp_path / "bundle").glob("*.whl")}
    assert files == manifest["wheels"] and sum(files.values()) == manifest["bytes"] <= manifest["budget_bytes"]
    assert "MiB" in summary(manifest)
    python = _bare_image(tmp_path / "image")
    assert subprocess.run([python, "-c", "import pyopencl"], capture_output=True).returncode != 0
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GRIDBENCH_OPTIONAL", "BUNDLE")}
    env |= {
        "PYTHON": str(python),
        "BUNDLE": str(tmp_path / "bundle"),
        "SITE": str(tmp_path / "site"),
        "GPU_DEVICE": "pocl",
        "GPU_CONFIG": "configs/gpu_check.toml",
        "OUT": str(out),
    }
    done = subprocess.run(["bash", ".ci/gpu-run"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    index = Path(done.stdout.strip().splitlines()[-1])
    assert index.is_file() and index.is_relative_to(out / "reports")
    (run_dir,) = (out / "results").iterdir()
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["status"] == "complete"
    parts = manifest["parts"]
    expected = (["oracle", "peer"] if not parts["embree"]["included"] else []) + (
        ["images"] if not parts["images"]["included"] else []
    )
    assert [a["part"] for a in meta["absent"]] == expected
    page = index.read_text()
    for part in expected:
        assert f"<b>{part}</b>" in page
    if not parts["embree"]["included"]:
        assert "without the Embree peer" in (out / "install.log").read_text()
    assert (run_dir / "files" / "figure1_fairy_forest.png").is_file()
    results = (run_dir / "results.csv").read_text()
    for experiment in ("build", "render", "figure5", "accuracy"):
        assert f"{experiment}," in results
    assert "went without" in done.stdout and (out / "bundle-manifest.json").is_file()


def test_the_summary_names_size_budget_and_parts():
    manifest = {
        "target": {"python": "3.12", "glibc": "2.28"},
        "parts": {"embree": {"included": True}, "images": {"included": False, "why_not": "not asked for: --without"}},
        "wheels": {"a.whl": 3 * MIB, "b.whl": MIB},
        "bytes": 4 * MIB,
        "budget_bytes": 62 * MIB,
        "tree_bytes": 2 * MIB,
    }
    assert summary(manifest) == (
        "gpu-bundle: 2 wheels, 4.0 MiB of a 62.0 MiB budget (64 MiB less the 2.0 MiB working tree) for "
        "CPython 3.12, glibc 2.28+; optional parts in: embree; left out: images (not asked for: --without)"
    )
