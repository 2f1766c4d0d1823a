"""Game-like stand-ins for Fairy Forest and Conference: dense objects in a low-polygon environment.

Both real scenes mix a few huge triangles (ground, walls, table tops) that each overlap hundreds of
grid cells with dense objects (a fairy, mushrooms, chairs) whose triangles are far smaller than a
cell, and mid-size cards (grass, leaves, blinds) in between. That mix is what makes their grids
different from a scan's: many references per triangle, a larger non-empty fraction, and so a
smaller gain from compression. The stand-ins build the same mix from `primitives` with instancing
(one array operation per kind of object); the share of each kind was calibrated against the
paper's uncompressed/compressed grid memory ratio (`calibrate.py`). A final triangle strip hidden
in the environment makes the count exact.
"""

from __future__ import annotations

import numpy as np

from harness.errors import GridbenchError
from harness.scenes.primitives import (
    Part,
    box_lattice,
    instance,
    merge,
    quad_grid,
    rotation_y,
    strip,
    to_ellipsoid,
    wave_noise,
)


def _blob(n: tuple[int, int, int], rng: np.random.Generator, bumpiness: float = 0.15, f: float = 3.0) -> Part:
    """A closed, bumpy unit blob (radius about 1) with n lattice subdivisions."""
    lat, faces = box_lattice(*n)
    d = to_ellipsoid(lat)
    r = 1.0 + bumpiness * wave_noise(d, rng, 12, f, 4 * f)
    return d * r[:, None], faces


def _box(n: tuple[int, int, int]) -> Part:
    """A closed unit box [-1, 1]^3 with n subdivisions (flat faces)."""
    return box_lattice(*n)


def _sheet(nu: int, nv: int, height_fn=None) -> Part:
    """An open unit sheet in x-z ([-1, 1]^2 at y = 0, or displaced by height_fn(x, z)), normal +y."""
    u, v, faces = quad_grid(nu, nv)
    x, z = u * 2 - 1, v * 2 - 1
    y = height_fn(x, z) if height_fn else np.zeros_like(x)
    # quad_grid winds CCW seen from +w for (u, v, w) right-handed; (x, z, y) is left-handed: flip
    return np.stack([x, y, z], axis=1), faces[:, ::-1].copy()


def _cards(
    k: int,
    rng: np.random.Generator,
    width: float,
    height: float,
    area: tuple[float, float, float, float],
    ground,
    tilt: float = 0.3,
    segments: int = 1,
    clear: float = 0.0,
) -> Part:
    """k thin upright quads (grass blades, leaves) of `segments` quads each, scattered over area."""
    u, v, faces = quad_grid(1, segments)
    base = np.stack([(u - 0.5) * width, v * height, np.zeros_like(u)], axis=1)
    base[:, 2] += tilt * height * v**2  # curved blade
    x = rng.uniform(area[0], area[1], k)
    z = rng.uniform(area[2], area[3], k)
    inside = np.hypot(x, z) < clear  # keep a clearing around the origin: push those outwards
    if inside.any():
        r = np.maximum(np.hypot(x[inside], z[inside]), 1e-9)
        x[inside] *= clear / r
        z[inside] *= clear / r
    t = np.stack([x, ground(x, z) - 0.02 * height, z], axis=1)
    s = rng.uniform(0.6, 1.4, (k, 1)) * np.ones((1, 3))
    return instance((base, faces), rotation_y(rng.uniform(0, 2 * np.pi, k)), s, t)


def _fill(parts: list[Part], target: int, p0, along, across) -> Part:
    have = sum(len(f) for _, f in parts)
    if have > target:
        raise GridbenchError(
            f"this stand-in's fixed parts alone have {have} triangles, more than the {target} "
            "asked for: use a larger scale"
        )
    return strip(target - have, np.asarray(p0, float), np.asarray(along, float), np.asarray(across, float))


def _subdivider(s: float):
    """Subdivisions of a part at scale s: n * sqrt(s) (at least 1), so the layout is the same at every scale."""
    root = min(1.0, s) ** 0.5 if s < 1 else s**0.5
    return lambda n: max(1, round(n * root))


def _scaled_count(base: int, s: float, lo: int = 1) -> int:
    return max(lo, round(base * s))


def fairy_forest(n_triangles: int, rng: np.random.Generator, progress=None) -> Part:
    """A forest clearing (20 x 20 units, trees up to 9 high) around a dense fairy figure.

    Environment: a coarse rolling ground (huge triangles), a ring of low-poly boulders and rock
    walls. Mid-size: grass blades and fern cards over the ground. Dense: tree trunks and canopies,
    mushrooms, flowers, and the fairy at the centre (triangles far below a cell).
    """
    s = n_triangles / 173_980

    def hills(x, z):
        return 0.35 * np.sin(1.3 * x + 0.5) * np.cos(1.1 * z) + 0.15 * np.sin(3.1 * x * z / 10)

    def ground_fn(x, z):
        return hills(x / 10, z / 10)

    sub = _subdivider(s)
    parts: list[Part] = []
    # ground: 10 x 10 units per unit of x/10
    g = _sheet(sub(24), sub(24), hills)
    parts.append((g[0] * [10, 1, 10], g[1]))
    # rock walls around the clearing (low poly, tall)
    wall_v, wall_f = _sheet(sub(6), sub(3), lambda x, z: 0.6 * np.sin(5 * x + 2 * z))
    for ang in np.arange(4) * (np.pi / 2):
        R = rotation_y(np.array([ang]))[0]
        v = wall_v * [10, 1, 3]  # x across, y = bump depth, z = height before rotation
        v = np.stack([v[:, 0], v[:, 2] + 3, v[:, 1] - 10], axis=1)
        parts.append((v @ R.T, wall_f))
    # boulders: low poly blobs
    kb = 14
    bang = rng.uniform(0, 2 * np.pi, kb)
    brad = rng.uniform(6.5, 9.5, kb)
    bt = np.stack([brad * np.cos(bang), np.zeros(kb), brad * np.sin(bang)], axis=1)
    bt[:, 1] = ground_fn(bt[:, 0], bt[:, 2])
    parts.append(
        instance(_blob((2, 2, 2), rng, 0.2), rotation_y(rng.uniform(0, 6.3, kb)), rng.uniform(0.6, 1.6, (kb, 3)), bt)
    )
    if progress:
        progress(0.2)
    # trees: dense trunks and canopies
    kt = 5
    tang = rng.uniform(1.05 * np.pi, 1.95 * np.pi, kt)  # behind the clearing, seen from the camera
    trad = rng.uniform(3.5, 7.0, kt)
    tt = np.stack([trad * np.cos(tang), np.zeros(kt), trad * np.sin(tang)], axis=1)
    tt[:, 1] = ground_fn(tt[:, 0], tt[:, 2])
    trunk = _blob((sub(6), sub(40), sub(6)), rng, 0.1)
    trunk = (trunk[0] * [0.35, 3.0, 0.35] + [0, 3.0, 0], trunk[1])
    parts.append(instance(trunk, rotation_y(rng.uniform(0, 6.3, kt)), rng.uniform(0.8, 1.2, (kt, 1)) * np.ones(3), tt))
    canopy = _blob((sub(20), sub(14), sub(20)), rng, 0.25)
    canopy = (canopy[0] * [2.2, 1.6, 2.2] + [0, 6.8, 0], canopy[1])
    parts.append(instance(canopy, rotation_y(rng.uniform(0, 6.3, kt)), rng.uniform(0.8, 1.2, (kt, 1)) * np.ones(3), tt))
    # mushrooms and flowers: small dense blobs on the ground
    km = _scaled_count(40, s**0.5)
    mt = np.stack([rng.uniform(-8, 8, km), np.zeros(km), rng.uniform(-8, 8, km)], axis=1)
    mt[:, 1] = ground_fn(mt[:, 0], mt[:, 2]) + 0.1
    cap = _blob((sub(8), sub(4), sub(8)), rng, 0.05)
    cap = (cap[0] * [0.25, 0.12, 0.25] + [0, 0.25, 0], cap[1])
    stem = _blob((sub(4), sub(6), sub(4)), rng, 0.05)
    stem = (stem[0] * [0.06, 0.15, 0.06] + [0, 0.05, 0], stem[1])
    mush = merge([cap, stem])
    parts.append(instance(mush, rotation_y(rng.uniform(0, 6.3, km)), rng.uniform(0.5, 1.5, (km, 1)) * np.ones(3), mt))
    if progress:
        progress(0.5)
    # the fairy: one dense figure at the centre
    nf = sub(28)
    fairy = _blob((nf, 3 * nf, nf), rng, 0.2, 4.0)
    fy = ground_fn(np.zeros(1), np.zeros(1))[0]
    parts.append((fairy[0] * [0.18, 0.5, 0.15] + [0, fy + 0.5, 0], fairy[1]))
    wing = _sheet(_scaled_count(30, s**0.5), _scaled_count(20, s**0.5), lambda x, z: 0.05 * np.sin(4 * x))
    for side in (-1, 1):
        wv = wing[0] * [0.3, 1, 0.4]
        wv = np.stack([side * (wv[:, 0] + 0.3), wv[:, 2] + fy + 0.75, wv[:, 1] - 0.1], axis=1)
        parts.append((wv, wing[1]))
    # grass blades and fern cards: mid-size triangles spanning a few cells
    have = sum(len(f) for _, f in parts)
    rest = n_triangles - have
    ferns = max(0, int(rest * 0.25) // 8)
    parts.append(_cards(ferns, rng, 0.5, 1.2, (-9.5, 9.5, -9.5, 9.5), ground_fn, 0.6, 4, clear=3.0))
    blades = max(0, (n_triangles - have - 8 * ferns) // 2 - 1)
    parts.append(_cards(blades, rng, 0.08, 1.2, (-9.8, 9.8, -9.8, 9.8), ground_fn, 0.3, 1, clear=2.5))
    parts.append(_fill(parts, n_triangles, (-9.9, -1.0, -9.9), (0.01, 0, 0), (0, 0, 0.01)))
    if progress:
        progress(0.9)
    return merge(parts)


def conference(n_triangles: int, rng: np.random.Generator, progress=None) -> Part:
    """A conference room (30 x 9 x 20 units): a long table among rows of dense chairs.

    Environment: the room box (a few huge triangles), coarsely panelled walls and ceiling, the table
    top, window frames. Mid-size: blinds (long strips spanning cells), ceiling lamps. Dense: chairs
    (bumpy cushions, back rests, rounded legs), a potted plant and items on the table.
    """
    s = n_triangles / 282_760
    sub = _subdivider(s)
    parts: list[Part] = []
    room = _box((1, 1, 1))
    parts.append((room[0] * [15, 4.5, 10] + [0, 4.5, 0], room[1][:, ::-1].copy()))  # faces inward
    # floor carpet and ceiling panels: coarse sheets
    floor = _sheet(sub(16), sub(10))
    parts.append((floor[0] * [14.9, 1, 9.9] + [0, 0.01, 0], floor[1]))
    ceil = _sheet(sub(12), sub(8), lambda x, z: 0.5 * (np.abs(np.sin(6 * x)) + np.abs(np.sin(6 * z))))
    parts.append((ceil[0] * [14.9, -1, 9.9] + [0, 8.9, 0], ceil[1]))
    # wall panelling: coarse relief sheets in front of the four walls
    panel_v, panel_f = _sheet(sub(24), sub(8), lambda x, z: 0.25 * np.abs(np.sin(9 * x)) * (np.abs(z) < 0.8))
    for ang, half in ((0.0, 15), (np.pi / 2, 10), (np.pi, 15), (1.5 * np.pi, 10)):
        R = rotation_y(np.array([ang]))[0]
        depth = 10 if half == 15 else 15
        v = np.stack([panel_v[:, 0] * (half - 0.1), panel_v[:, 2] * 3.5 + 4.5, depth - 0.05 - panel_v[:, 1]], axis=1)
        parts.append((v @ R.T, panel_f))
    # table: a box top and four thick legs
    top = _box((sub(8), 1, sub(4)))
    parts.append((top[0] * [8, 0.08, 2.5] + [0, 2.4, 0], top[1]))
    leg = _box((sub(2), sub(6), sub(2)))
    lt = np.array([[x, 1.2, z] for x in (-7, 7) for z in (-2, 2)], float)
    parts.append(instance((leg[0] * [0.15, 1.2, 0.15], leg[1]), rotation_y(np.zeros(4)), np.ones((4, 3)), lt))
    if progress:
        progress(0.2)
    # chairs around the table: seat, back (bumpy cushions) and legs
    kc = max(6, round(18 * s**0.25))
    lsub = (sub(3), sub(10), sub(3))
    leg_tris = 16 * (lsub[0] * lsub[1] + lsub[1] * lsub[2] + lsub[0] * lsub[2])
    nc = max(1, round(np.sqrt(max(1.0, (0.7 * n_triangles / kc - leg_tris) / 16))))
    seat = _blob((nc, nc // 2 + 1, nc), rng, 0.04)
    seat = (seat[0] * [0.55, 0.12, 0.55] + [0, 1.4, 0], seat[1])
    back = _blob((nc, nc, nc // 2 + 1), rng, 0.04)
    back = (back[0] * [0.55, 0.6, 0.1] + [0, 2.3, -0.6], back[1])
    cleg = _blob(lsub, rng, 0.0)
    cleg = merge(
        [(cleg[0] * [0.05, 0.7, 0.05] + [sx * 0.45, 0.7, sz * 0.45], cleg[1]) for sx in (-1, 1) for sz in (-1, 1)]
    )
    chair = merge([seat, back, cleg])
    xs = np.linspace(-7, 7, 8)
    ct = np.array([[x, 0, z] for x in xs for z in (-3.4, 3.4)] + [[-9.2, 0, 0], [9.2, 0, 0]], float)
    crot = np.array([0.0 if z < 0 else np.pi for _, _, z in ct[:-2]] + [np.pi / 2, -np.pi / 2])
    ct, crot = ct[:kc], crot[:kc]
    parts.append(instance(chair, rotation_y(crot + rng.normal(0, 0.1, kc)), np.ones((kc, 3)), ct))
    if progress:
        progress(0.5)
    # ceiling lamps: rows of boxes
    lamp = _box((sub(6), 1, sub(2)))
    lt = np.array([[x, 8.6, z] for x in np.linspace(-12, 12, sub(7)) for z in (-5, 0, 5)], float)
    lamp_shade = (lamp[0] * [1.0, 0.1, 0.3], lamp[1])
    parts.append(instance(lamp_shade, rotation_y(np.zeros(len(lt))), np.ones((len(lt), 3)), lt))
    # a potted plant in a corner: dense leaves
    pot = _blob((sub(12), sub(12), sub(12)), rng, 0.02)
    parts.append((pot[0] * [0.6, 0.6, 0.6] + [13, 0.6, 8], pot[1]))
    # items on the table: cups, papers (dense little blobs)
    ki = sub(12)
    cup = _blob((sub(6), sub(8), sub(6)), rng, 0.0)
    it = np.stack([rng.uniform(-7, 7, ki), np.full(ki, 2.6), rng.choice([-1.6, 1.6], ki)], axis=1)
    parts.append(instance((cup[0] * [0.08, 0.12, 0.08], cup[1]), rotation_y(np.zeros(ki)), np.ones((ki, 3)), it))
    # window blinds on the long walls: long slats (mid-size, span many cells)
    slat_u, slat_v, slat_f = quad_grid(sub(8), 1)
    slat = np.stack([slat_u * 24 - 12, slat_v * 0.12, np.zeros_like(slat_u)], axis=1), slat_f
    ys = 0.8 + 0.12 * np.arange(sub(60))
    st = np.array([[0, y, z] for z in (-9.9, 9.9) for y in ys], float)
    parts.append(instance(slat, rotation_y(np.zeros(len(st))), np.ones((len(st), 3)), st))
    # the plant's leaves take what is left but a little for the exact fill
    have = sum(len(f) for _, f in parts)
    leaves = max(0, (n_triangles - have - 8) // 4)
    parts.append(_cards(leaves, rng, 0.18, 0.5, (12.3, 13.7, 7.3, 8.7), lambda x, z: np.full_like(x, 1.1), 0.5, 2))
    parts.append(_fill(parts, n_triangles, (-14.9, 0.02, -9.9), (0.02, 0, 0), (0, 0, 0.02)))
    if progress:
        progress(0.9)
    return merge(parts)
