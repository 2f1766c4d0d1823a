"""`python -m harness interleave`: named variants and Embree traced in rounds in one process, and the
spread of the paired ratios across processes.

On a shared machine only ratios measured side by side mean anything, and even they move between
processes: where the buffers land in memory moves one variant against another in the same process
by more than many of the differences being measured (docs/RESULTS.md). This command is the
measurement the speed criteria of the large-models and trace-speed work are read from:

- one process: the stand-in's grids (one per layout), a tracer per variant (`--variants`, render
  variant names, sharing their layout's buffers), and the fastest coherent fast Embree mode on its
  default BVH (found by timing the 4, 8 and 16-ray packets first); every variant's warm-up hits
  compared with the first variant's; then `--rounds` rounds, each tracing every variant and Embree
  once, in reverse order every other round; per variant the median device time (Embree: its C++
  wall time), its speed as a fraction of the process's fastest variant of ours and against
  Embree, and its device bytes per triangle (`GridTracer.footprint`);
- `--processes N`: the same in N fresh processes one after another, and per variant the median
  and range of each figure over them. `--budget B` names the fastest variant within B device
  bytes per triangle in each process, and the median of its fraction of that process's fastest.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass

import numpy as np

EMBREE = "embree (fastest coherent)"
DEFAULT_VARIANTS = (
    "compressed",
    "rank+slices8+skip4+boxes",
    "compressed+slices8+skip4+boxes",
    "rank+slices16+skip4",
    "rank+slices8+skip4+bins+indexed+runs",
    "compressed+slices8+skip4+bins+indexed+runs",
    "rank+slices16+skip4+indexed+runs",
)


@dataclass
class Measured:
    """One variant's figures in one process (Embree's row: `EMBREE`, its mode in `mode`)."""

    scene: str
    variant: str
    mode: str | None  # Embree's row: the mode the process found fastest
    seconds: float  # median trace time of the rounds
    mrays: float
    of_fastest: float | None  # the process's fastest variant of ours: its time over this one's
    vs_embree: float  # Embree's time over this one's: above 1, ours is faster
    bytes_per_triangle: float | None
    agreement: float | None  # share of rays whose triangle equals the first variant's


def measure_scene(device, name: str, scale: float, size: int, variants, rounds: int) -> list[Measured]:
    """Every variant and the fastest Embree mode of one stand-in, traced in `rounds` interleaved rounds."""
    from harness.cl import StageTimes
    from harness.experiments.render_variants import variant_table
    from harness.grids.build import build_grid
    from harness.scenes import load_scene
    from harness.trace.peer import PeerScenes, measured_modes
    from harness.trace.rays import camera_rays
    from harness.trace.tracer import GridTracer

    table = variant_table()
    scene = load_scene(name, scale=scale)
    rays, _ = camera_rays(scene.camera, size, size)
    peers = PeerScenes(scene.mesh, measured_modes(["16c-fast-medium"]))
    mode, _ = peers.fastest(rays, repeats=3)
    grids: dict[str, tuple] = {}
    tracers = {}
    for v in variants:
        layout, options = table[v]
        if layout not in grids:
            grids[layout] = (build_grid(device, scene.mesh, layout).grid, {})
        grid, shared = grids[layout]
        tracers[v] = GridTracer(device, scene.mesh, grid, options, shared=shared)
    rays_d = next(iter(tracers.values())).upload(rays)
    first = None
    agreement = {}
    for v, tracer in tracers.items():  # warm-up: compiled, paged in, and the hits compared
        hits = tracer.trace(rays_d)
        first = hits.prim if first is None else first
        agreement[v] = float(np.mean(hits.prim == first))
    peers.time(mode, rays)
    times: dict[str, list[float]] = {v: [] for v in (*tracers, EMBREE)}
    order = list(times)
    for r in range(rounds):
        for key in order if r % 2 == 0 else order[::-1]:
            if key == EMBREE:
                times[key].append(peers.time(mode, rays))
                continue
            stage = StageTimes()
            tracers[key].trace(rays_d, stage)
            times[key].append(stage.seconds()["trace_primary"])
    med = {k: statistics.median(v) for k, v in times.items()}
    fastest = min(med[v] for v in tracers)
    n = scene.mesh.n_triangles
    out = []
    for key, seconds in med.items():
        ours = key != EMBREE
        out.append(
            Measured(
                name,
                key,
                None if ours else mode.name,
                seconds,
                rays.n / seconds / 1e6,
                fastest / seconds if ours else None,
                med[EMBREE] / seconds,
                sum(tracers[key].footprint().values()) / n if ours else None,
                agreement[key] if ours else None,
            )
        )
    return out


def spread(values: list[float]) -> tuple[float, float, float]:
    """(median, least, greatest)."""
    return statistics.median(values), min(values), max(values)


def spread_text(values: list[float]) -> str:
    m, lo, hi = spread(values)
    return f"{m:.3f} [{lo:.3f}, {hi:.3f}]"


def best_within(rows: list[Measured], budget: float) -> Measured | None:
    """The fastest variant of ours within `budget` device bytes per triangle."""
    fits = [r for r in rows if r.bytes_per_triangle is not None and r.bytes_per_triangle <= budget]
    return min(fits, key=lambda r: r.seconds, default=None)


def print_summary(processes: list[list[Measured]], budget: float | None) -> None:
    """Per scene and variant the median and range over the processes of each figure."""
    rows = [r for p in processes for r in p]
    n = len(processes)
    print(f"{n} process{'es' if n > 1 else ''}: median [least, greatest] over them")
    print(
        f"{'scene':13s} {'variant':44s} {'B/tri':>6s} {'Mrays/s':>8s} {'of our fastest':>21s} "
        f"{'vs Embree':>21s} {'agree%':>8s}"
    )
    for scene in dict.fromkeys(r.scene for r in rows):
        for variant in dict.fromkeys(r.variant for r in rows if r.scene == scene):
            mine = [r for r in rows if r.scene == scene and r.variant == variant]
            m = spread([r.mrays for r in mine])[0]
            vs = spread_text([r.vs_embree for r in mine])
            ofs = [r.of_fastest for r in mine if r.of_fastest is not None]
            of = spread_text(ofs) if ofs else "-"
            b = f"{mine[0].bytes_per_triangle:6.1f}" if mine[0].bytes_per_triangle is not None else f"{'-':>6s}"
            if variant == EMBREE:
                vs = ", ".join(dict.fromkeys(str(r.mode) for r in mine))  # its mode in each process
            agree = [r.agreement for r in mine if r.agreement is not None]
            a = f"{100 * min(agree):8.3f}" if agree else f"{'-':>8s}"
            print(f"{scene:13s} {variant:44s} {b} {m:8.2f} {of:>21s} {vs:>21s} {a}")
        if budget is not None:
            picks = [best_within([r for r in p if r.scene == scene], budget) for p in processes]
            got = [p for p in picks if p is not None]
            if not got:
                print(f"{scene:13s} no variant within {budget:g} B per triangle")
                continue
            fractions = [p.of_fastest for p in got if p.of_fastest is not None]
            names = ", ".join(dict.fromkeys(p.variant for p in got))
            print(
                f"{scene:13s} fastest within {budget:g} B per triangle: {names}; "
                f"of our fastest {spread_text(fractions)}"
            )


def register(subparsers) -> None:
    from harness.scenes import STANDINS

    p = subparsers.add_parser(
        "interleave", help="variants and Embree in interleaved rounds; the spread over processes (printed)"
    )
    p.add_argument("--scenes", nargs="*", default=list(STANDINS))
    p.add_argument("--scale", type=float, default=1.0, help="stand-in size relative to the paper")
    p.add_argument("--size", type=int, default=1024, help="size x size primary rays from the scene's camera")
    p.add_argument("--variants", nargs="*", default=list(DEFAULT_VARIANTS), help="render variant names")
    p.add_argument("--rounds", type=int, default=7, help="timed rounds, every variant and Embree once per round")
    p.add_argument("--processes", type=int, default=1, help="fresh processes to repeat the whole in, one after another")
    p.add_argument("--budget", type=float, default=None, help="device bytes per triangle: name the fastest within")
    p.add_argument("--device", default=None, help="OpenCL device spec (default: PoCL CPU)")
    p.add_argument("--json", default=None, help=argparse.SUPPRESS)  # where a child process writes its rows
    p.set_defaults(func=interleave_command)


def check_args(args) -> None:
    """Every flag checked before any work: a typo must not come after minutes of it."""
    from harness.errors import GridbenchError
    from harness.experiments.render_variants import checked_variants
    from harness.limits import check_positive, check_repeats, check_size
    from harness.scenes import check_standin_names

    check_size("--size", args.size)
    check_repeats("--rounds", args.rounds)
    check_repeats("--processes", args.processes)
    check_positive("--scale", args.scale)
    if args.budget is not None:
        check_positive("--budget", args.budget)
    check_standin_names("--scenes", args.scenes)
    if not args.variants:
        raise GridbenchError("--variants: name at least one render variant")
    checked_variants("--variants", args.variants)


def one_process(args) -> list[Measured]:
    """Every scene's rows; a scene that fails (out of memory, say) is named on stderr and the
    others are still measured, as the benchmark does."""
    from harness.cl import Device

    device = Device(args.device)
    rows = []
    for name in args.scenes:
        try:
            rows += measure_scene(device, name, args.scale, args.size, list(dict.fromkeys(args.variants)), args.rounds)
        except Exception as exc:  # one scene's failure must not lose the others
            print(f"[{name}: failed: {type(exc).__name__}: {exc}]", file=sys.stderr, flush=True)
    return rows


def child(args, path: str) -> list[Measured]:
    """The rows of one fresh process running this command with --processes 1."""
    from harness.errors import GridbenchError

    cmd = [sys.executable, "-m", "harness", "interleave", "--scenes", *args.scenes, "--scale", str(args.scale)]
    cmd += ["--size", str(args.size), "--variants", *args.variants, "--rounds", str(args.rounds), "--json", path]
    if args.device:
        cmd += ["--device", args.device]
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise GridbenchError(f"interleave: a child process failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    for line in done.stderr.splitlines():  # a scene the child could not measure
        if line.startswith("["):
            print(line, file=sys.stderr, flush=True)
    with open(path) as f:
        return [Measured(**r) for r in json.load(f)]


def interleave_command(args) -> int:
    check_args(args)
    if args.json:  # a child: write the rows, print nothing
        rows = one_process(args)
        with open(args.json, "w") as f:
            json.dump([asdict(r) for r in rows], f)
        return 0
    if args.processes == 1:
        processes = [one_process(args)]
    else:
        processes = []
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.processes):
                processes.append(child(args, os.path.join(tmp, f"p{i}.json")))
                print(f"[process {i + 1} of {args.processes} done]", flush=True)
    print_summary(processes, args.budget)
    return 0
