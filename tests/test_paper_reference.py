"""The paper's numbers come from configs/paper_reference.toml alone, and a broken file is one clear error."""

from __future__ import annotations

import pytest

from harness import paper_reference
from harness.errors import GridbenchError
from harness.scenes import STANDINS, standin_count


def test_every_stand_in_has_its_table2_counts():
    table2 = paper_reference.reference()["table2"]
    for name in STANDINS:
        assert standin_count(name, 1.0) == paper_reference.paper_triangles(name) == table2[name]["triangles"]
        unc, comp = table2[name]["uncompressed_grid_memory_mb"], table2[name]["compressed_grid_memory_mb"]
        assert paper_reference.paper_memory_ratio(name) == unc / comp
    assert paper_reference.paper_triangles("lucy") == 28_060_000


@pytest.fixture
def reference_file(tmp_path, monkeypatch):
    """Point the loader at a file of the test's own; the cache is cleared on both sides."""
    path = tmp_path / "paper_reference.toml"
    monkeypatch.setattr(paper_reference, "REFERENCE", path)
    paper_reference.reference.cache_clear()
    yield path
    paper_reference.reference.cache_clear()


def test_a_missing_file_is_named(reference_file):
    with pytest.raises(GridbenchError, match=r"paper's reference numbers are missing"):
        paper_reference.paper_triangles("lucy")


def test_a_file_that_is_not_toml_is_named(reference_file):
    reference_file.write_text("[table2\n")
    with pytest.raises(GridbenchError, match=r"paper_reference.toml"):
        paper_reference.reference()


@pytest.mark.parametrize("value", ["-3", '"many"', "true", "0"])
def test_a_bad_number_names_table_and_key(reference_file, value):
    reference_file.write_text(f"[table2.lucy]\ntriangles = {value}\n")
    with pytest.raises(GridbenchError, match=r"\[table2.lucy\] triangles must be a positive number"):
        paper_reference.paper_triangles("lucy")
