"""Run a config: measure what its artefacts need, scene by scene, into a resumable run folder.

Artefacts are views of measurements (see harness.experiments); `NEEDS` says which measurement
each artefact reads. A measurement part (experiment, scene) is written as soon as it is done, so
`--resume RUN_ID` after an interruption redoes only what is missing; the run is renamed to its
final folder only when everything is there.
"""

from __future__ import annotations

import importlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from harness.config import ARTEFACTS, SCENELESS, Config
from harness.errors import GridbenchError
from harness.experiments import warmup
from harness.experiments.spill import drop_scene
from harness.host_memory import release_free_memory, rss_bytes
from harness.optional import absent_parts
from harness.perf.identity import versions
from harness.results import RESULTS, Run, new_run, resume_run, write_json
from harness.testbed import testbed

NEEDS = {
    "table1": ("build", "render"),
    "table2": ("build", "render"),
    "figure3": ("build",),
    "figure4": ("build", "render"),
    "figure5": ("figure5",),
    "figure1": ("figure1",),
    "accuracy": ("accuracy",),
    "scale": ("scale",),
}
PER_SCENE = ("build", "render", "accuracy")  # measured for every [[scenes]] entry; figure1 for one of them
MODULES = {
    "build": "harness.experiments.builds",
    "render": "harness.experiments.frames",
    "figure5": "harness.experiments.sweep",
    "figure1": "harness.experiments.figure1",
    "accuracy": "harness.experiments.accuracy",
    "scale": "harness.experiments.scale",
}


@dataclass
class RunContext:
    config: Config
    device: object
    run: Run | None  # None: a measurement that records nothing (the benchmark command)
    progress: bool = False
    grids: dict = field(default_factory=dict)  # scene -> {layout: grid}, shared by build and render
    peers: dict = field(default_factory=dict)  # scene -> Embree's committed scenes, shared by render and accuracy
    absent: frozenset[str] = frozenset()  # optional parts (harness.optional) the run goes without


def measures(cfg: Config, measurement: str, scene: str) -> bool:
    """Whether a per-scene measurement runs on this [[scenes]] entry (accuracy.scenes may name fewer)."""
    return measurement != "accuracy" or cfg.accuracy.measures(scene)


def measurements_for(artefacts) -> list[str]:
    out = []
    for a in artefacts:
        if a not in NEEDS:
            raise GridbenchError(f"unknown artefact {a!r}; choose from {', '.join(ARTEFACTS)}")
        out += [m for m in NEEDS[a] if m not in out]
    return out


def _check_resume(run: Run, cfg: Config) -> None:
    """The interrupted run was started with this very config (started.json): parts of another
    config would be finished as this one's."""
    import json

    started = run.dir / "started.json"
    try:
        old = json.loads(started.read_bytes())
    except FileNotFoundError:
        raise GridbenchError(
            f"run {run.run_id}: {started.name} is missing, so the config it was started with is "
            "unknown; start a new run"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GridbenchError(f"{started}: not readable JSON ({exc}); start a new run") from None
    was = old.get("config_hash") if isinstance(old, dict) else None
    if was != cfg.text_hash:
        raise GridbenchError(
            f"run {run.run_id} was started with another config (hash {was}, now {cfg.text_hash}); "
            "start a new run instead"
        )


def device_specs(text: str) -> list[str]:
    """`run.device` as a list: "" is the default device alone; "pocl, intel" names two."""
    if "," not in text:
        return [text.strip()]
    specs = [s.strip() for s in text.split(",")]
    if not all(specs):
        raise GridbenchError(f"run.device {text!r}: an empty device name between commas")
    return specs


def run_devices(
    cfg: Config, specs: list[str], *, only=None, root: Path = RESULTS, progress: bool | None = None
) -> Path:
    """The config once per device, each an ordinary run (`<name>-<label>-<stamp>`), and a folder
    `<name>-devices-<stamp>/devices.json` listing them: what `harness report` shows side by side."""
    import dataclasses

    from harness.cl import Device
    from harness.report.devices import DEVICES_FILE

    labels: list[str] = []
    for spec in specs:  # every device is checked before anything runs
        label = Device(spec).label
        labels.append(label if label not in labels else f"{label}{len(labels)}")
    root.mkdir(parents=True, exist_ok=True)
    base = f"{cfg.run.name}-devices-{time.strftime('%Y%m%d-%H%M%S')}"
    group, n = root / base, 1
    while group.exists():
        n += 1
        group = root / f"{base}-{n}"
    group.mkdir()
    entries = []
    for spec, label in zip(specs, labels, strict=False):
        sub = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, name=f"{cfg.run.name}-{label}", device=spec))
        child = run_config(sub, only=only, root=root, progress=progress)
        entries.append({"spec": spec, "label": label, "run": child.name})
        write_json(group / DEVICES_FILE, {"config_path": cfg.path, "config_hash": cfg.text_hash, "devices": entries})
    return group


def run_config(
    cfg: Config, *, only=None, resume: str | None = None, root: Path = RESULTS, progress: bool | None = None
) -> Path:
    from harness.cl import Device

    specs = device_specs(cfg.run.device)
    if len(specs) > 1:
        if resume is not None:
            raise GridbenchError(
                f"--resume continues one device's run: resume {resume} with --device and that "
                f"device's name (this config names {', '.join(specs)})"
            )
        return run_devices(cfg, specs, only=only, root=root, progress=progress)
    artefacts = tuple(only) if only else cfg.experiments.enabled()
    if not artefacts:
        raise GridbenchError(
            f"{cfg.path}: [experiments] switches every artefact off, so the run would measure "
            f"nothing; switch one on ({', '.join(ARTEFACTS)}) or pass --only"
        )
    measurements = measurements_for(artefacts)
    from harness.config import check_figure5, check_scale

    check_figure5(cfg.path, cfg.figure5, "figure5" in measurements)  # --only figure5 too
    check_scale(cfg.path, cfg.scale, "scale" in measurements)
    need_scenes = [a for a in artefacts if a not in SCENELESS]
    if not cfg.scenes and need_scenes:
        raise GridbenchError(f"{cfg.path}: lists no [[scenes]], which {', '.join(need_scenes)} measure; add one")
    absent = absent_parts(measurements)  # before the work: in require mode an absent part fails now
    from harness.outputs import check_folder

    check_folder(root, "--results")  # before the device and the scenes: a file in the way fails now
    progress = sys.stderr.isatty() if progress is None else progress
    device = Device(specs[0] or None)
    run = resume_run(resume, root) if resume is not None else new_run(cfg.run.name, root)
    if resume is not None:
        _check_resume(run, cfg)
    meta = {
        "run_id": run.run_id,
        "artefacts": list(artefacts),
        "measurements": measurements,
        "config_path": cfg.path,
        "config_hash": cfg.text_hash,
        "config_text": Path(cfg.path).read_text(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "testbed": testbed(device),
        "absent": absent,
        "base_rss_bytes": rss_bytes(),  # before the first scene: what the B/tri of each phase is over
    }
    if not (run.dir / "started.json").exists():
        write_json(run.dir / "started.json", {"config_hash": cfg.text_hash, "started": meta["started"]})
    ctx = RunContext(cfg, device, run, progress, absent=frozenset(a["part"] for a in absent))
    modules = {m: importlib.import_module(MODULES[m]) for m in measurements}
    per_scene = [m for m in measurements if m in PER_SCENE]
    figure1_scene = modules["figure1"].figure1_scene(cfg) if "figure1" in modules else None
    if cfg.run.warmup and warmup.wanted(device):  # every program compiled on all cores before the first scene
        jobs, grid = warmup.jobs_for(cfg, measurements), cfg.grid
        run.timed("warmup/kernels", warmup.warm_kernels, device, specs[0] or None, jobs, grid.rho, grid.row_order)
    for entry in tqdm(cfg.scenes, desc="scenes", disable=not progress):
        todo = [m for m in per_scene if not run.has_part(m, entry.name) and measures(cfg, m, entry.name)]
        if entry.name == figure1_scene and not run.has_part("figure1", entry.name):
            todo.append("figure1")  # right after the scene's builds, reusing its grids
        if not todo:
            continue
        scene = run.timed(f"scene/{entry.name}", entry_scene, entry, progress)
        run.add_peaks({f"scene/{entry.name}": {"triangles": scene.mesh.n_triangles}})
        for m in todo:
            run.measure_part(m, entry.name, modules[m].measure, ctx, scene)
        ctx.grids.pop(scene.name, None)
        ctx.peers.pop(scene.name, None)
        del scene
        drop_scene(run.dir, entry.name)
        release_free_memory()
    for sweep in (m for m in ("figure5", "scale") if m in modules):  # measurements over scene sizes
        for point in tqdm(modules[sweep].sweep_points(cfg), desc=f"{sweep} sweep", disable=not progress):
            if not run.has_part(sweep, point):
                run.measure_part(sweep, point, modules[sweep].measure_point, ctx, point)
                release_free_memory()
    # Metric identity for harness.perf: hashes of what produced each experiment's rows.
    meta["versions"] = versions(cfg, {m: MODULES[m] for m in measurements}, device)
    return run.finish(meta)


def entry_scene(entry, progress: bool = False):
    """The scene of a [[scenes]] entry, with the effects the entry declares (diffuse by default)."""
    import dataclasses

    from harness.scenes import load_scene

    scene = load_scene(entry.name, scale=entry.scale, seed=entry.seed, progress=progress)
    return dataclasses.replace(scene, effects=tuple(entry.effects))


def register(sub) -> None:
    p = sub.add_parser("run", help="run a config (configs/NAME.toml) into results/<run-id>/")
    p.add_argument("config", help="config file or name (paper, smoke)")
    p.add_argument("--only", action="append", choices=ARTEFACTS, help="produce only these artefacts")
    p.add_argument("--resume", metavar="RUN_ID", help="continue an interrupted run")
    p.add_argument("--results", default=str(RESULTS), help="results root folder")
    p.add_argument(
        "--device",
        default=None,
        help="OpenCL device(s) instead of the config's run.device: a name, or several "
        "comma-separated (pocl,intel) for one run per device and a side-by-side report",
    )
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    import dataclasses

    from harness.config import config_path, load_config

    cfg = load_config(config_path(args.config))
    if args.device is not None:
        if not args.device.strip():
            raise GridbenchError("--device '': name an OpenCL device (see `python -m harness devices`)")
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, device=args.device))
    out = run_config(cfg, only=args.only, resume=args.resume, root=Path(args.results))
    print(out)
    return 0
