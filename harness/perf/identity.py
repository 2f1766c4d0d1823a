"""Metric identity: what produced an experiment's numbers, hashed at run time (meta.json `versions`).

harness.perf.compare compares a metric only with a run whose `benchmark` hash is the same.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
from pathlib import Path

from harness import KERNELS as KERNELS_DIR

WORKLOAD = {  # the config parts that define what an experiment measures (its inputs), per experiment
    "build": ("scenes",),
    "render": ("scenes", "render"),
    "figure1": ("scenes", "render"),
    "figure5": ("figure5",),
}
SAMPLE_SIZE_KEYS = ("repeats", "frames", "warmup")  # change how often, not what, so not part of identity


def _sha(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {k: _plain(v) for k, v in dataclasses.asdict(x).items() if k not in SAMPLE_SIZE_KEYS}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _compiled_programs(device) -> list[str]:
    """Source and build options of every program the device built (self-contained sources whose
    options name no path: `harness.cl.kernel_source`, so the same kernels hash alike in any checkout)."""
    if device is None:
        return []
    import pyopencl as cl

    out = []
    for prog in device.programs:
        options = prog.get_build_info(device.device, cl.program_build_info.OPTIONS)
        out.append(f"{prog.get_info(cl.program_info.SOURCE)}\n{' '.join(options.split())}")
    return sorted(out)


def versions(cfg, modules: dict[str, str], device=None) -> dict[str, dict[str, str]]:
    """Per experiment, the hashes of what produced its metrics (recorded in meta.json as `versions`).

    `benchmark` is the metric's identity, as airspeed velocity's benchmark version: the experiment
    module's source and the config's workload for it (scenes, scales, seeds, image size; not the
    repeat counts). Two runs whose `benchmark` differs measured different things and are never
    compared. The code under test is hashed beside it but is not part of the identity, so that a
    kernel change is compared with its old self and shows what it did: `kernels` (every file under
    kernels/), `programs` (the source and build options, e.g. the -D defines, of every OpenCL
    program the run compiled, from the device's program cache; partial on a resumed run), `config` (the grid and
    render sections: overlap test, rho, row order, layouts).
    """
    kernels = _sha(*(f"{p.name}\n{p.read_text()}" for p in sorted(KERNELS_DIR.iterdir()) if p.is_file()))
    programs = _sha(*_compiled_programs(device))
    config = _sha(json.dumps({"grid": _plain(cfg.grid), "render": _plain(cfg.render)}, sort_keys=True))
    out = {}
    for experiment, module in modules.items():
        spec = importlib.util.find_spec(module)
        source = Path(spec.origin).read_text() if spec and spec.origin else module
        parts = WORKLOAD.get(experiment) or ("scenes", *((experiment,) if hasattr(cfg, experiment) else ()))
        workload = {part: _plain(getattr(cfg, part)) for part in parts}
        out[experiment] = {
            "benchmark": _sha(module, source, json.dumps(workload, sort_keys=True)),
            "kernels": kernels,
            "programs": programs,
            "config": config,
        }
    return out
