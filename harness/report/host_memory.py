"""The run's phases side by side: wall time and peak host memory, and that peak per triangle.

Reads meta.json's `wall_s`, `peak_rss_bytes`, `start_rss_bytes`, `base_rss_bytes` and `triangles`
(harness.results, harness.host_memory). A phase's bytes per triangle are its peak over the run's
resident set before its first scene (`base_rss_bytes`: the interpreter, OpenCL and Embree's
libraries), divided by its scene's triangles: the cost that grows with the model.
"""

from __future__ import annotations

from harness.report.html import MISSING, esc, mbytes, table


def scene_of(key: str) -> str:
    """The scene of a phase key "measurement/scene[/sub...]" ("scene/NAME" is a scene's loading)."""
    parts = key.split("/")
    return parts[1] if len(parts) > 1 else ""


def per_triangle(peak: float, base: float, triangles: float | None) -> float | None:
    return (peak - base) / triangles if triangles else None


def phase_rows(meta: dict) -> list[tuple[str, float | None, float, float | None]]:
    """(phase key, wall seconds or None, peak bytes, bytes per triangle or None) by key: each
    measurement and scene, then the phases nested in it."""
    peaks = meta.get("peak_rss_bytes") or {}
    walls = meta.get("wall_s") or {}
    base = float(meta.get("base_rss_bytes") or 0)
    tris = {scene_of(k): n for k, n in (meta.get("triangles") or {}).items()}
    out = []
    for key, peak in sorted(peaks.items()):
        wall = walls.get(key)
        out.append(
            (
                key,
                float(wall) if wall is not None else None,
                float(peak),
                per_triangle(peak, base, tris.get(scene_of(key))),
            )
        )
    return out


def phases_table(meta: dict) -> str:
    """The table, or "" for a run recorded before peaks were (no `peak_rss_bytes`)."""
    rows = phase_rows(meta)
    if not rows:
        return ""
    body = [
        [
            esc(key),
            esc(f"{wall:.1f}") if wall is not None else MISSING,
            mbytes(peak),
            esc(f"{bpt:.0f}") if bpt is not None else MISSING,
        ]
        for key, wall, peak, bpt in rows
    ]
    method = meta.get("peak_rss_method", "?")
    base = meta.get("base_rss_bytes")
    caption = (
        f"Wall time and peak host memory (resident set, {esc(method)}) per phase; B/tri is the peak "
        f"over the {mbytes(base) if base else MISSING} the run held before its first scene, per triangle "
        "of the phase's scene. A nested phase (a layout's build, a render variant, the oracle, the peer) "
        "is keyed under its measurement's phase, whose peak includes it."
    )
    return table(["phase", "wall s", "peak host memory", "B/tri"], body, caption)
