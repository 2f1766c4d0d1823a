"""The testbed: everything that identifies where a number was measured, recorded in meta.json.

`testbed_key` is the part of it that decides whether two runs' timings may be compared.
"""

from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from harness import ROOT

# What must match for two runs' timings to be compared (the rest of the testbed is shown, not matched).
# The ISA Embree ran at is part of it: a run under GRIDBENCH_EMBREE_ISA=avx2 is another testbed.
TIMING_KEYS = ("cpu", "cpu_cores", "cl_device", "cl_driver_version", "cl_platform_version", "embree_isa_target")
# What must match for figures that Embree computes (the peer's and the oracle's hits, errors and
# crack counts) to be judged: its arithmetic follows the ISA it runs at, on any CPU.
EMBREE_KEYS = ("embree_version", "embree_isa_target", "embree_oracle_isa_target")
LIBRARIES = (
    "numpy",
    "pyopencl",
    "pocl-binary-distribution",
    "embreex",
    "trimesh",
    "pandas",
    "matplotlib",
    "OpenImageIO",
    "gridbench_ref",
)


def _git() -> dict[str, str]:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    return {"git_commit": git("rev-parse", "HEAD"), "git_dirty": str(dirty)}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gib() -> str:
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        return f"{kb / 2**20:.1f}"
    except (OSError, ValueError, IndexError):
        return ""


def testbed(device=None) -> dict[str, str]:
    """Everything that identifies where a number was measured."""
    out = {
        "cpu": _cpu_model(),
        "cpu_cores": str(os.cpu_count()),
        "memory_gib": _memory_gib(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "host": platform.node(),
    }
    for lib in LIBRARIES:
        try:
            out[f"version_{lib}"] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[f"version_{lib}"] = ""
    if device is not None:
        out.update(device.testbed())
    from harness.trace.peer import peer_info  # the speed peer: Embree's version, ISA and threading

    out.update({f"embree_{k}": v for k, v in peer_info().items()})
    out["embree_oracle_isa_target"] = peer_info(isa="").get("isa_target", "")  # embreex: always native
    out.update(_git())
    return out


def testbed_key(tb: dict) -> str:
    """Runs whose timings may be compared: same CPU, cores, OpenCL device and driver, Embree's ISA."""
    return "|".join(tb.get(k, "") for k in TIMING_KEYS)


def embree_key(tb: dict) -> str:
    """Runs whose Embree-computed figures may be compared: same Embree, same ISA for peer and oracle."""
    return "|".join(tb.get(k, "") for k in EMBREE_KEYS)
