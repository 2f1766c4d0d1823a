"""Run configuration: TOML files mapped onto frozen dataclasses, defaults in one place.

A config names the scenes and the experiments of a run (configs/paper.toml, configs/smoke.toml).
Every table and key is checked: an unknown key, a wrong type or a value out of range raises
GridbenchError naming the file, the dotted key and what is allowed. Unknown scenes and missing
mesh files are caught here too, before anything runs.

    [run]          name, device, repeats, repeat_budget_s, frames, cpu_reference
    [grid]         rho, overlap, row_order, time_other_row_order
    [render]       size, layouts, embree_threads, embree_modes, skip, slices, slice_packets, slice_culls,
                   triangles, paper_walk_triangles, lists, costs
    [[scenes]]     name (a stand-in or hard case, or a mesh file), scale, seed, label, effects
    [experiments]  which artefacts to produce: table1, table2, figure1, figure3, figure4, figure5
    [figure5]      scene, scales (the FILLOFFSETS sweep), repeats
    [accuracy]     intersections, traversals, overlaps, layout, size, frames, crack_scenes,
                   crack_directions, embree, scenes (the variants' error and cost)
    [scale]        scene, triangles, variants, embree_modes, size, frames (the sizes sweep)
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

from harness import ROOT, limits, options
from harness.errors import GridbenchError
from harness.grids.layouts import layout_of
from harness.trace.effects import Effects

if typing.TYPE_CHECKING:
    from _typeshed import DataclassInstance  # the type checker's name for "any dataclass"
from harness.trace.peer import VALID_MODES

ARTEFACTS = ("table1", "table2", "figure1", "figure3", "figure4", "figure5", "accuracy", "scale")
SCENELESS = ("figure5", "scale")  # artefacts that make their own scenes: a config of only these lists none
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".gltf")


@dataclass(frozen=True)
class RunSection:
    name: str = "run"
    device: str = ""  # OpenCL device spec; empty = PoCL CPU (or PYOPENCL_CTX)
    repeats: int = 5  # timed build repeats after one warm-up
    repeat_budget_s: float = 0.0  # > 0: a build timing stops repeating once its runs took this long
    frames: int = 5  # timed frames after one warm-up frame
    cpu_reference: bool = True
    # Compile the run's programs on every core before the first scene (harness.experiments.warmup):
    # for runs whose compiles outweigh the warm-up's own work, as the paper config's do.
    warmup: bool = False


@dataclass(frozen=True)
class GridSection:
    rho: float = 5.0
    overlap: str = "exact"
    row_order: str = "increasing"
    # Beyond the paper: FILLOFFSETS also timed in the other row order on the same domain bits
    # (first-fit-decreasing), with the NH it packs to; opt-in, it is the build's slowest stage
    time_other_row_order: bool = False


@dataclass(frozen=True)
class RenderSection:
    size: int = 1024
    layouts: tuple[str, ...] = options.LAYOUTS
    embree_threads: tuple[int, ...] = (1, 2)  # threads of the agreement reference's trace (the largest is used)
    # The C++ Embree peer's modes (harness.trace.peer): the fastest on each scene is the speed peer.
    embree_modes: tuple[str, ...] = ("1i-robust-medium", "16c-robust-medium", "1i-fast-medium", "16c-fast-medium")
    skip: tuple[int, ...] = ()  # block edges of extra compressed and rank frames with empty-space skipping
    slices: tuple[int, ...] = ()  # block edges (0: none) of extra compressed and rank frames with the slice walk
    slice_packets: tuple[int, ...] = (8,)  # rays per packet of the slice walk (8: float8 lanes, 16: float16)
    slice_culls: tuple[str, ...] = ("bounds",)  # the slice walk's cull: triangle bounds, or boxed references
    # the triangles' forms on the device: every variant is traced in each ("flat": the default;
    # "indexed": the mesh's own arrays, variants named <variant>+indexed)
    triangles: tuple[str, ...] = ("flat",)
    # the forms of the paper's walk alone (each layout by the device's packet), where they differ
    # from `triangles` (empty: the same), e.g. ["indexed"]: the mesh's own arrays, as the paper stores them
    paper_walk_triangles: tuple[str, ...] = ()
    # the reference lists' forms: every variant of the compressed and rank grids is traced in each
    # but the boxes cull's ("plain": the default; "runs": run words, variants named <variant>+runs)
    lists: tuple[str, ...] = ("plain",)
    # opt-in: each one-level variant's cost ladder after its frames (harness.trace.costs): its time
    # per ray split into tests, triangle loads, entry reads, cell lookups and the walk itself
    costs: bool = False


@dataclass(frozen=True)
class SceneEntry:
    name: str
    scale: float = 1.0
    seed: int = 0
    label: str = ""  # display name; default: the paper's scene name
    # what a frame of the scene simulates (harness.trace.effects): "diffuse" as in the paper, plus
    # "shadows" and "ao" / "ao:N" (N rays per hit); only declared effects are compiled and run
    effects: tuple[str, ...] = ("diffuse",)


@dataclass(frozen=True)
class ExperimentsSection:
    table1: bool = True
    table2: bool = True
    figure1: bool = True
    figure3: bool = True
    figure4: bool = True
    figure5: bool = True
    accuracy: bool = False  # opt-in: every variant on every scene is a long measurement
    scale: bool = False  # opt-in: a scan from 1 M triangles to what fits here (configs/scale.toml)

    def enabled(self) -> tuple[str, ...]:
        return tuple(a for a in ARTEFACTS if getattr(self, a))


@dataclass(frozen=True)
class Figure5Section:
    scene: str = "thai_statue"
    scales: tuple[float, ...] = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)
    repeats: int = 3


@dataclass(frozen=True)
class AccuracySection:
    intersections: tuple[str, ...] = options.INTERSECTIONS
    traversals: tuple[str, ...] = ("dda", "robust")
    overlaps: tuple[str, ...] = options.OVERLAPS
    layout: str = "compressed"
    size: int = 1024  # timed frames of size x size primary rays; their hits are the compared ones
    frames: int = 3  # timed traces per variant after one warm-up trace
    crack_scenes: tuple[str, ...] = ("watertight_sphere", "offset_1e6", "scaled_1e-6")  # closed meshes
    crack_directions: int = 8  # directions per crack target
    embree: bool = True  # Embree with robust mode on and off beside the grid variants
    scenes: tuple[str, ...] = ()  # the [[scenes]] entries measured (empty: every one)

    def measures(self, scene: str) -> bool:
        return not self.scenes or scene in self.scenes


@dataclass(frozen=True)
class ScaleSection:
    """The sizes sweep (harness.experiments.scale): one stand-in at each triangle count, each of
    `variants` (render variant names) and each Embree build of `embree_modes` measured alone."""

    scene: str = "lucy"
    triangles: tuple[int, ...] = ()
    variants: tuple[str, ...] = ("compressed", "rank+slices8+skip4+boxes", "rank+slices8+skip4+indexed+runs")
    embree_modes: tuple[str, ...] = ("16c-fast-medium", "16c-fast-medium-compact")
    size: int = 1024  # size x size primary rays from the stand-in's camera
    frames: int = 3  # timed traces per structure after one warm-up trace


@dataclass(frozen=True)
class Config:
    path: str
    text_hash: str
    run: RunSection = field(default_factory=RunSection)
    grid: GridSection = field(default_factory=GridSection)
    render: RenderSection = field(default_factory=RenderSection)
    scenes: tuple[SceneEntry, ...] = ()
    experiments: ExperimentsSection = field(default_factory=ExperimentsSection)
    figure5: Figure5Section = field(default_factory=Figure5Section)
    accuracy: AccuracySection = field(default_factory=AccuracySection)
    scale: ScaleSection = field(default_factory=ScaleSection)


TABLES = tuple(f.name for f in dataclasses.fields(Config) if f.name not in ("path", "text_hash", "scenes"))
_Section = typing.TypeVar("_Section", bound="DataclassInstance")  # a *Section dataclass, or SceneEntry

CHOICES = {  # each option's values from harness.options, the one vocabulary
    "grid.overlap": options.OVERLAPS,
    "grid.row_order": options.ROW_ORDERS,
    "render.layouts": options.ALL_LAYOUTS,
    "render.skip": tuple(b for b in options.SKIP_BLOCKS if b),  # extra frames: 0 would repeat the plain walk
    "render.slices": options.SKIP_BLOCKS,
    "render.slice_packets": options.SLICE_PACKETS,
    "render.slice_culls": options.SLICE_CULLS,
    "render.triangles": options.TRIANGLE_FORMS,
    "render.paper_walk_triangles": options.TRIANGLE_FORMS,
    "render.lists": options.LIST_FORMS,
    "render.embree_modes": VALID_MODES,
    "accuracy.intersections": options.INTERSECTIONS,
    "accuracy.traversals": tuple(options.WALKS),
    "accuracy.overlaps": options.OVERLAPS,
    "accuracy.layout": options.LAYOUTS,
}
POSITIVE = {
    "run.repeats",
    "run.frames",
    "grid.rho",
    "render.size",
    "scenes.scale",
    "figure5.scales",
    "figure5.repeats",
    "scale.triangles",
    "scale.size",
    "scale.frames",
    "render.embree_threads",
    "accuracy.size",
    "accuracy.frames",
    "accuracy.crack_directions",
}
# Lists that must name at least one value: an empty one measures nothing in silence (no frames
# of any layout, no accuracy variant, no Embree thread count to take the largest of).
NON_EMPTY = {
    "render.layouts",
    "render.embree_threads",
    "render.slice_packets",
    "render.slice_culls",
    "accuracy.intersections",
    "accuracy.traversals",
    "accuracy.overlaps",
    "scale.variants",
}
# Upper bounds (harness.limits says where each comes from); every float must also be finite.
BOUNDS = {
    "run.repeats": limits.check_repeats,
    "run.repeat_budget_s": limits.check_budget,
    "run.frames": limits.check_repeats,
    "figure5.repeats": limits.check_repeats,
    "accuracy.frames": limits.check_repeats,
    "accuracy.crack_directions": limits.check_repeats,
    "scenes.seed": limits.check_seed,
    "render.embree_threads": limits.check_threads,
    "render.size": limits.check_size,
    "accuracy.size": limits.check_size,
    "scale.size": limits.check_size,
    "scale.frames": limits.check_repeats,
}
RUN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")  # a folder name under results/, never hidden or a path


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def _check_value(where: str, key: str, value, tp):
    """Coerce `value` to the annotated type `tp` or raise naming the key."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise GridbenchError(f"{where}: {key} must be a list of {_type_name(item_tp)}, got {value!r}")
        return tuple(_check_value(where, f"{key}[{i}]", v, item_tp) for i, v in enumerate(value))
    ok = (
        isinstance(value, bool)
        if tp is bool
        else isinstance(value, int) and not isinstance(value, bool)
        if tp is int
        else isinstance(value, (int, float)) and not isinstance(value, bool)
        if tp is float
        else isinstance(value, str)
    )
    if not ok:
        raise GridbenchError(f"{where}: {key} must be {_type_name(tp)}, got {value!r} ({type(value).__name__})")
    return float(value) if tp is float else value


def _section(where: str, prefix: str, cls: type[_Section], table) -> _Section:
    if not isinstance(table, dict):
        raise GridbenchError(f"{where}: [{prefix}] must be a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise GridbenchError(f"{where}: unknown key {prefix}.{unknown[0]}; allowed keys: {', '.join(names)}")
    values = {}
    for name, raw in table.items():
        key = f"{prefix}.{name}"
        rule = re.sub(r"\[\d+\]", "", key)  # scenes[2].scale -> scenes.scale
        v = _check_value(where, key, raw, hints[name])
        items = [(f"{key}[{i}]", x) for i, x in enumerate(v)] if isinstance(v, tuple) else [(key, v)]
        for at, item in items:
            if rule in CHOICES and item not in CHOICES[rule]:
                raise GridbenchError(f"{where}: {at} = {item!r} is not one of {', '.join(map(str, CHOICES[rule]))}")
            if rule in POSITIVE and not item > 0:
                raise GridbenchError(f"{where}: {at} must be positive, got {item!r}")
            limits.check_finite(f"{where}: {at}", item)
            if rule in BOUNDS:
                BOUNDS[rule](f"{where}: {at}", item)
        if isinstance(v, tuple):
            _check_unique(where, key, v)
            if rule in NON_EMPTY and not v:
                raise GridbenchError(f"{where}: {key} = [] names nothing to measure; list at least one value")
        values[name] = v
    try:
        return cls(**values)
    except TypeError as exc:  # a required key is missing
        raise GridbenchError(f"{where}: [{prefix}] {exc}") from None


def _check_unique(where: str, key: str, items: tuple) -> None:
    """A list names each value once: a second one is a typo or a value kept in silence."""
    for i, x in enumerate(items):
        if x in items[:i]:
            raise GridbenchError(f"{where}: {key}[{i}] = {x!r} is listed twice; give each value once")


def _check_scene(where: str, key: str, name: str, base: Path) -> str:
    from harness.scenes import SCENES

    if name.lower().endswith(MESH_SUFFIXES):
        path = Path(name) if Path(name).is_absolute() else (base / name)
        if not path.is_file():
            raise GridbenchError(f"{where}: {key} = {name!r}: mesh file {path} does not exist")
        return str(path)
    if name not in SCENES:
        raise GridbenchError(
            f"{where}: {key} = {name!r} is not a known scene; known: {', '.join(SCENES)}"
            f" (or give a {'/'.join(MESH_SUFFIXES)} file)"
        )
    return name


def _check_sizes(where: str, sized, rho: float) -> None:
    """Stand-ins have known triangle counts: check their memory and the grid's cells before the run."""
    from harness.scenes import STANDINS, check_standin_scale

    for key, name, scale in sized:
        if name in STANDINS:
            n = check_standin_scale(f"{where}: {key} ({name})", name, scale)
            limits.check_triangles(f"{where}: {key} ({name})", n)
            limits.check_cells(f"{where}: grid.rho", rho, n)


def check_figure5(where: str, f5: Figure5Section, asked: bool) -> None:
    """Figure 5 asked for (the [experiments] switch, or `--only figure5`) needs sweep points."""
    if asked and not f5.scales:
        raise GridbenchError(
            f"{where}: figure5.scales = [] gives Figure 5 no sweep points; "
            "list scales, or set experiments.figure5 = false"
        )


def check_scale(where: str, section: ScaleSection, asked: bool) -> None:
    """The scale sweep asked for (the [experiments] switch, or `--only scale`) needs sizes."""
    if asked and not section.triangles:
        raise GridbenchError(
            f"{where}: scale.triangles = [] gives the scale experiment no sizes; "
            "list triangle counts, or set experiments.scale = false"
        )


def load_config(path: str | Path) -> Config:
    path = Path(path)
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise GridbenchError(f"cannot read config {where}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise GridbenchError(
            f"{where}, line {line}: not UTF-8 text (byte {exc.start}); a config is TOML in UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GridbenchError(f"{where}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - set(TABLES) - {"scenes"})
    if unknown:
        raise GridbenchError(f"{where}: unknown table [{unknown[0]}]; allowed: {', '.join([*TABLES, 'scenes'])}")

    def table(name: str, cls: type[_Section]) -> _Section:
        return _section(where, name, cls, data.get(name, {}))

    run, grid, render = table("run", RunSection), table("grid", GridSection), table("render", RenderSection)
    experiments = table("experiments", ExperimentsSection)
    f5, accuracy = table("figure5", Figure5Section), table("accuracy", AccuracySection)
    scale = table("scale", ScaleSection)
    raw_scenes = data.get("scenes", [])
    sceneless = all(a in SCENELESS for a in experiments.enabled())
    if not isinstance(raw_scenes, list) or (not raw_scenes and not sceneless):
        raise GridbenchError(f"{where}: needs at least one [[scenes]] entry with a name")
    scenes = []
    for i, entry in enumerate(raw_scenes):
        s = _section(where, f"scenes[{i}]", SceneEntry, entry)
        try:
            declared = Effects.parse(s.effects).defines()
        except GridbenchError as exc:
            raise GridbenchError(f"{where}: scenes[{i}].effects: {exc}") from None
        for layout in render.layouts:  # a layout's tracer refuses the effects its program lacks (two_level's)
            try:
                layout_of(layout).trace_options(options.TraceOptions(), declared)
            except GridbenchError as exc:
                raise GridbenchError(
                    f"{where}: scenes[{i}].effects = {list(s.effects)}: render.layouts names {layout}, whose tracer "
                    f"shades primary hits only (effects: diffuse): {exc}"
                ) from None
        scenes.append(dataclasses.replace(s, name=_check_scene(where, f"scenes[{i}].name", s.name, path.parent)))
    names = [s.name for s in scenes]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise GridbenchError(f"{where}: scene {dupes[0]!r} is listed twice in [[scenes]]")
    _check_scene(where, "figure5.scene", f5.scene, path.parent)
    check_figure5(where, f5, experiments.figure5)
    check_scale(where, scale, experiments.scale)
    from harness.experiments.scale import check_section

    check_section(where, scale)  # its names and sizes, asked for or not
    if not RUN_NAME.fullmatch(run.name):
        raise GridbenchError(
            f"{where}: run.name = {run.name!r} must be a plain folder name (letters, digits, "
            "'_', '.', '-', not starting with '.' or '-')"
        )
    rho = grid.rho
    sized = [(f"scenes[{i}].scale = {s.scale:g}", s.name, s.scale) for i, s in enumerate(scenes)]
    sized += [(f"figure5.scales[{i}] = {x:g}", f5.scene, x) for i, x in enumerate(f5.scales)]  # also for --only
    _check_sizes(where, sized, rho)
    for i, name in enumerate(accuracy.crack_scenes):
        _check_scene(where, f"accuracy.crack_scenes[{i}]", name, path.parent)
    accuracy = dataclasses.replace(
        accuracy, scenes=_entries(where, "accuracy.scenes", accuracy.scenes, raw_scenes, names)
    )
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return Config(
        str(path),
        digest,
        run,
        grid,
        render,
        tuple(scenes),
        experiments=experiments,
        figure5=f5,
        accuracy=accuracy,
        scale=scale,
    )


def _entries(where: str, key: str, given, raw_scenes, names) -> tuple[str, ...]:
    """The [[scenes]] names that `key` lists, each as written there or as the entry resolved it."""
    resolved = {entry.get("name"): name for entry, name in zip(raw_scenes, names, strict=True)}
    resolved.update({n: n for n in names})
    for i, name in enumerate(given):
        if name not in resolved:
            raise GridbenchError(
                f"{where}: {key}[{i}] = {name!r} is not a [[scenes]] entry; the entries: {', '.join(names)}"
            )
    return tuple(resolved[n] for n in given)


def config_path(name_or_path: str) -> Path:
    """`smoke` -> configs/smoke.toml; any existing path is taken as it is."""
    p = Path(name_or_path)
    if p.exists() or p.suffix == ".toml":
        return p
    return ROOT / "configs" / f"{name_or_path}.toml"
