"""The paper's published numbers (configs/paper_reference.toml) as the report reads them."""

from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path

from harness import ROOT
from harness.errors import GridbenchError
from harness.report.data import PAPER_SCENES

REFERENCE = ROOT / "configs" / "paper_reference.toml"
SCENES = PAPER_SCENES


@lru_cache(maxsize=4)
def reference(path: Path = REFERENCE) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise GridbenchError(f"{path}: the paper's reference numbers are missing") from None
    except tomllib.TOMLDecodeError as exc:
        raise GridbenchError(f"{path}: {exc}") from None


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
