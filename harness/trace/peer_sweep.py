"""`python -m harness peer-sweep`: every Embree mode on a stand-in's primary rays, and the mode
each config's measured set (`measured_modes` of its `render.embree_modes`) picks, against the best
of the full sweep. It checks that the peer is found rather than configured: a config's pick should
be within a few percent of the sweep's best on every testbed, whatever ISA Embree runs at
(GRIDBENCH_EMBREE_ISA=avx2 measures an AVX2 machine's peer on an AVX-512 one).

All modes are timed in one process, interleaved round by round (every mode once per round), so
a slow stretch of a shared machine affects them alike; medians of the rounds.
"""

from __future__ import annotations

import statistics


def register(subparsers) -> None:
    p = subparsers.add_parser("peer-sweep", help="every Embree mode on a stand-in; each config's pick vs the best")
    p.add_argument("--scene", default="buddha")
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--configs", nargs="*", default=["smoke", "paper"], help="configs whose measured sets are judged")
    p.add_argument("--quality", nargs="*", default=["medium", "high"], help="BVH qualities of the sweep")
    p.set_defaults(func=sweep_command)


def sweep(scene, modes, size: int, rounds: int) -> tuple[dict, int]:
    """Median C++ trace seconds of every mode on the scene's camera rays (interleaved by round), and the ray count."""
    from harness.trace.peer import PeerScenes
    from harness.trace.rays import camera_rays

    rays, _ = camera_rays(scene.camera, size, size)
    peers = PeerScenes(scene.mesh, modes)
    times: dict = {m: [] for m in peers.modes}
    for m in peers.modes:
        peers.time(m, rays)  # warm-up, and every BVH built before the first timed round
    for _ in range(max(1, rounds)):
        for m in peers.modes:
            times[m].append(peers.time(m, rays))
    return {m: statistics.median(ts) for m, ts in times.items()}, rays.n


def sweep_command(args) -> int:
    from harness.config import config_path, load_config
    from harness.limits import check_size
    from harness.scenes import load_scene
    from harness.trace.peer import ALL_MODES, PeerMode, measured_modes, peer_info

    check_size("--size", args.size)
    sets = {name: measured_modes(load_config(config_path(name)).render.embree_modes) for name in args.configs}
    full = [m for m in map(PeerMode.parse, ALL_MODES) if m.quality in args.quality]
    modes = list(dict.fromkeys([*full, *(m for s in sets.values() for m in s if m.quality in args.quality)]))
    scene = load_scene(args.scene, scale=args.scale)
    med, n = sweep(scene, modes, args.size, args.rounds)
    info = peer_info()
    print(
        f"Embree {info.get('version', '?')} at {info.get('isa_target', '?')} ({info.get('device_config', '?')}, "
        f"native packets {info.get('native_packets', '?')}); {scene.name}, {scene.mesh.n_triangles} triangles, "
        f"{args.size}² primary rays, medians of {args.rounds} interleaved rounds"
    )
    best = min(med, key=med.__getitem__)
    for m in sorted(med, key=med.__getitem__):
        print(f"  {m.name:24s} {n / med[m] / 1e6:8.2f} Mrays/s {med[best] / med[m]:7.1%} of the best")
    for name, s in sets.items():
        pick = min((m for m in s if m in med), key=med.__getitem__)
        print(f"{name}: picks {pick.name} at {med[best] / med[pick]:.1%} of the sweep's best ({best.name})")
    return 0
