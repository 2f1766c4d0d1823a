"""The paper's published numbers (configs/paper_reference.toml) as the report reads them."""

from __future__ import annotations

from harness.paper_reference import reference
from harness.report.data import PAPER_SCENES

SCENES = PAPER_SCENES


def table2(scene: str) -> dict:
    return reference()["table2"].get(scene, {})


def table1(scene: str) -> dict:
    return reference()["table1"].get(scene, {})


def label(scene: str) -> str:
    """The paper's name for a stand-in key, else the key itself."""
    key = scene.split("@", 1)[0]
    return table2(key).get("label", scene) + (f" @ {scene.split('@', 1)[1]}" if "@" in scene else "")


def gpu() -> str:
    return reference()["testbed"]["gpu"]
