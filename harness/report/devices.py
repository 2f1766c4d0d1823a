"""The report of a run over several OpenCL devices: each device's own report, and one page with
their build and trace tables side by side.

A run that names several devices (`run.device = "pocl, intel"`, or `harness run --device
pocl,intel`) is one ordinary run per device (`results/<name>-<label>-<stamp>/`, each with its
own testbed and report) plus a folder `results/<name>-devices-<stamp>/` whose `devices.json`
lists them in order. This module builds every device's report and then
`reports/<name>-devices-<stamp>/index.html`: per scene the compressed build's stages, every
layout's build total and every traced variant's Mrays/s, one column per device, and Figure 5's
FILLOFFSETS crossover per device. Numbers in one column were measured in one process, but the
devices ran one after another, so a ratio between columns carries this machine's drift.
"""

from __future__ import annotations

import json
from pathlib import Path

from harness.errors import GridbenchError
from harness.report.data import STAGE_ORDER, RunData, crossovers
from harness.report.html import count, esc, note, page, section, table

DEVICES_FILE = "devices.json"


def is_multi_device(run_dir: Path) -> bool:
    return (Path(run_dir) / DEVICES_FILE).is_file()


def read_devices(run_dir: Path) -> list[dict]:
    """The device entries (spec, label, run) of a multi-device run, each run folder checked."""
    path = Path(run_dir) / DEVICES_FILE
    try:
        entries = json.loads(path.read_text())["devices"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise GridbenchError(f"{path}: not a device list ({exc})") from None
    for e in entries:
        if not (Path(run_dir).parent / e["run"]).is_dir():
            raise GridbenchError(f"{path}: the run of device {e['label']!r} ({e['run']}) is missing")
    return entries


def _ms(x) -> str:
    return "–" if x is None else f"{1e3 * x:,.1f}"


def _mrays(d: RunData, scene: str, variant: str) -> float | None:
    rays, t = d.med("render", scene, variant, "rays"), d.med("render", scene, variant, "trace_s")
    return rays / t / 1e6 if rays and t else None


def _scenes(datas: list[RunData], experiment: str) -> list[str]:
    out: list[str] = []
    for d in datas:
        out += [s for s in d.scenes(experiment) if s not in out]
    return out


def build_tables(labels: list[str], datas: list[RunData]) -> str:
    parts = []
    for scene in _scenes(datas, "build"):
        stages = [
            s
            for s in STAGE_ORDER
            if any(d.med("build", scene, "compressed", f"stage_{s}_s") is not None for d in datas)
        ]
        rows = [[esc(s)] + [_ms(d.med("build", scene, "compressed", f"stage_{s}_s")) for d in datas] for s in stages]
        layouts: list[str] = []
        for d in datas:
            layouts += [
                v for v in d.variants("build", scene) if v not in layouts and d.med("build", scene, v, "build_total_s")
            ]
        rows += [
            [f"<b>{esc(v)} total</b>"] + [_ms(d.med("build", scene, v, "build_total_s")) for d in datas]
            for v in layouts
        ]
        tris = next(
            (
                d.med("build", scene, "compressed", "triangles")
                for d in datas
                if d.med("build", scene, "compressed", "triangles")
            ),
            None,
        )
        parts.append(
            table(
                ["compressed build stage, ms (median)"] + [esc(x) for x in labels],
                rows,
                f"{esc(scene)}" + (f", {count(tris)} triangles" if tris else ""),
            )
        )
    return "".join(parts) or note("This run has no build rows.")


def trace_tables(labels: list[str], datas: list[RunData]) -> str:
    parts = []
    for scene in _scenes(datas, "render"):
        variants: list[str] = []
        for d in datas:
            variants += [
                v
                for v in d.variants("render", scene)
                if v not in variants and _mrays(d, scene, v) and not v.startswith("embree")
            ]
        best = [max((_mrays(d, scene, v) or 0) for v in variants) for d in datas]
        rows = []
        for v in variants:
            cells = []
            for d, b in zip(datas, best, strict=False):
                m = _mrays(d, scene, v)
                cells.append("–" if m is None else (f"<b>{m:.2f}</b>" if m == b else f"{m:.2f}"))
            rows.append([esc(v), *cells])
        parts.append(
            table(
                ["variant, Mrays/s (median trace)"] + [esc(x) for x in labels],
                rows,
                f"{esc(scene)}: the fastest variant on each device in bold",
            )
        )
    return "".join(parts) or note("This run has no render rows.")


def figure5_rows(labels: list[str], datas: list[RunData], report_dirs: list[str]) -> str:
    from harness.report.figsections import crossover_words, figure5_points

    rows, imgs = [], []
    for label, d, rdir in zip(labels, datas, report_dirs, strict=False):
        pts = figure5_points(d)
        if not pts:
            rows.append([esc(label), "no Figure 5 sweep in this run"])
            continue
        mx, tris, g, c, _ = (list(x) for x in zip(*pts, strict=False))
        rows.append([esc(label), esc(crossover_words(pts, crossovers(mx, tris, g, c)))])
        imgs.append(
            f'<figure><img src="../{esc(rdir)}/figure5.png" alt="Figure 5 on {esc(label)}" '
            f'style="max-width:48%"><figcaption>{esc(label)}</figcaption></figure>'
        )
    return table(["device", "FILLOFFSETS, OpenCL against single-threaded C++"], rows) + "".join(imgs)


def render_page(run_dir: Path, entries: list[dict], out: Path, report_dirs: list[str]) -> None:
    from harness.results import load_run

    labels, datas, metas = [], [], []
    for e in entries:
        df, meta = load_run(Path(run_dir).parent / e["run"])
        labels.append(e["label"])
        datas.append(RunData(df))
        metas.append(meta)
    bed_rows = []
    for e, m, rdir in zip(entries, metas, report_dirs, strict=False):
        tb = m.get("testbed", {})
        bed_rows.append(
            [
                f'<a href="../{esc(rdir)}/index.html">{esc(e["label"])}</a>',
                esc(e["spec"]),
                esc(tb.get("cl_platform", "")),
                esc(tb.get("cl_device", "")),
                esc(tb.get("cl_driver_version", "")),
                esc(tb.get("cl_tuning", "")),
            ]
        )
    body = [
        section(
            "devices",
            "Devices",
            table(["device (its full report)", "spec", "platform", "device", "driver", "tuning"], bed_rows)
            + note(
                "Each device ran the same config in its own run, one after another; every number "
                "below comes from that device's run. Ratios within a column were measured in one "
                "process; between columns they also carry the machine's drift between the runs."
            ),
        ),
        section("build", "Build stages per device (Table 1)", build_tables(labels, datas)),
        section("trace", "Trace speed per device (Table 2)", trace_tables(labels, datas)),
        section("figure5", "Figure 5: the FILLOFFSETS crossover per device", figure5_rows(labels, datas, report_dirs)),
    ]
    (out / "index.html").write_text(page(f"gridbench: {Path(run_dir).name}", "".join(body)))


def build_multi_report(run_dir: Path, out_root: Path) -> Path:
    """Every device's report, then the side-by-side page; `<out_root>/latest` points at it."""
    from harness.outputs import check_folder
    from harness.report.publish import build_report, point_latest, replace_folder

    run_dir = Path(run_dir).resolve()
    entries = read_devices(run_dir)
    root = check_folder(out_root, "--out")
    report_dirs = [build_report(run_dir.parent / e["run"], root).parent.name for e in entries]
    final = root / run_dir.name
    replace_folder(final, lambda tmp: render_page(run_dir, entries, tmp, report_dirs))
    point_latest(root, final)
    return final / "index.html"
