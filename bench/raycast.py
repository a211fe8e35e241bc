"""Ray casting a 1000 x 56 bubble on the planetary world: bubble-explore's Embree 3 caster
(C++ core) against trimesh + embreex on the same mesh and the same rays, in one process.

Also times one simulated place (Laser3D scan -> Bubble) against the real sensor's scan time it
stands for. We take that time as 5.6 s: 56 tilt lines, each one sweep of a 2D scanner at the
URG-04LX's 10 Hz (0.1 s per sweep, reference/PROTOCOLS.md); a pan/tilt rig with such a sensor
cannot scan faster (real pan/tilt units are slower still). Writes raycast.json and raycast.md.
"""

from __future__ import annotations

import json
import math
import platform
import sys
from pathlib import Path

import numpy as np

from bench.common import best_of

DEG = math.pi / 180
REAL_SCAN_TIME_S = 56 * 0.1


def _rays(world, laser, poses):
    origins, dirs = [], []
    for pose in poses:
        t = laser.world_from_sensor(world, pose)
        d = laser._dirs @ t[:3, :3].T
        dirs.append(d)
        origins.append(np.broadcast_to(t[:3, 3], d.shape))
    return np.vstack(origins), np.vstack(dirs)


def main(out_dir) -> dict:
    import embreex
    import trimesh
    from bubble_explore import BubbleGrid, sim
    from embreex import mesh_construction, rtcore_scene
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    world = sim.planetary(seed=0)
    mesh = world.mesh
    grid = BubbleGrid(1000, -30.0 * DEG, -2.5 * DEG, 56)  # 0.36 deg pans, 0.5 deg tilts
    max_range = 30.0
    laser = sim.Laser3D(grid, max_range=max_range, mast_height=0.8)
    rng = np.random.default_rng(0)
    poses = []
    while len(poses) < 4:
        x, y = rng.uniform(-25, 25), rng.uniform(-55, 55)
        if world.is_free(x, y, radius=0.5):
            poses.append((x, y, rng.uniform(-np.pi, np.pi)))
    origins, dirs = _rays(world, laser, poses)
    n_rays = len(dirs)
    n_bubble = grid.n_pan * grid.n_tilt

    # Ours: one call per bubble (shared origin), single thread, and all hardware threads.
    caster = world.caster
    per_bubble = [
        (origins[i * n_bubble], dirs[i * n_bubble : (i + 1) * n_bubble]) for i in range(4)
    ]

    def ours(threads=1):
        return [caster.cast(o, d, max_range, threads) for o, d in per_bubble]

    ours()
    t_ours = best_of(ours, 5)
    t_ours_mt = best_of(lambda: ours(0), 5)
    r_ours = np.concatenate(ours())

    # trimesh + embreex: the same mesh, the same rays, first hit only.
    tm = trimesh.Trimesh(mesh.vertices, mesh.triangles, process=False)
    inter = RayMeshIntersector(tm)

    def peer():
        out = []
        for o, d in per_bubble:
            oo = np.broadcast_to(o, d.shape)
            loc, idx_ray, _ = inter.intersects_location(oo, d, multiple_hits=False)
            r = np.full(len(d), np.inf)
            r[idx_ray] = np.linalg.norm(loc - oo[idx_ray], axis=1)
            r[r > max_range] = np.inf
            out.append(r)
        return out

    peer()
    t_peer = best_of(peer, 5)
    r_peer = np.concatenate(peer())

    # embreex alone (its distance output), to show what the wrapper costs.
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, mesh.vertices[mesh.triangles].astype(np.float32))

    def raw():
        out = []
        for o, d in per_bubble:
            oo = np.ascontiguousarray(np.broadcast_to(o, d.shape), dtype=np.float32)
            res = scene.run(oo, d.astype(np.float32), output=1)
            r = np.where(res["geomID"] != -1, res["tfar"], np.inf).astype(np.float64)
            r[r > max_range] = np.inf
            out.append(r)
        return out

    raw()
    t_raw = best_of(raw, 5)
    r_raw = np.concatenate(raw())

    both = np.isfinite(r_ours) & np.isfinite(r_peer)
    agree_hit = float(np.mean(np.isfinite(r_ours) == np.isfinite(r_peer)))
    max_diff = float(np.max(np.abs(r_ours[both] - r_peer[both]))) if both.any() else 0.0
    both_raw = np.isfinite(r_ours) & np.isfinite(r_raw)
    max_diff_raw = float(np.max(np.abs(r_ours[both_raw] - r_raw[both_raw])))

    # One simulated place: scan (terrain pose, ray cast, noise) -> Bubble.
    noisy = sim.Laser3D(grid, max_range=max_range, noise_std=0.01, dropout=0.01, seed=1)
    place = best_of(lambda: [noisy.scan(world, p) for p in poses], 5) / len(poses)

    rays_ours = n_rays / t_ours
    rays_peer = n_rays / t_peer
    result = {
        "world": repr(world),
        "triangles": int(mesh.n_triangles),
        "rays": n_rays,
        "bubbles": len(poses),
        "grid": repr(grid),
        "max_range_m": max_range,
        "ours_rays_per_s_1_thread": rays_ours,
        "ours_rays_per_s_all_threads": n_rays / t_ours_mt,
        "trimesh_embreex_rays_per_s": rays_peer,
        "embreex_raw_rays_per_s": n_rays / t_raw,
        "ratio_vs_trimesh_embreex_1_thread": rays_ours / rays_peer,
        "ratio_vs_embreex_raw_1_thread": rays_ours / (n_rays / t_raw),
        "hit_agreement_vs_trimesh": agree_hit,
        "max_range_difference_vs_trimesh_m": max_diff,
        "max_range_difference_vs_embreex_raw_m": max_diff_raw,
        "place_time_s": place,
        "real_scan_time_s": REAL_SCAN_TIME_S,
        "place_speedup_vs_real_sensor": REAL_SCAN_TIME_S / place,
        "targets": {"ratio_vs_trimesh_embreex": ">= 1.0", "place_speedup": ">= 100"},
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "trimesh": trimesh.__version__,
        "embreex": getattr(embreex, "__version__", "?"),
    }
    (out_dir / "raycast.json").write_text(json.dumps(result, indent=2) + "\n")
    md = [
        "# Ray casting: 1000 x 56 bubbles on the planetary world",
        "",
        f"{result['triangles']} triangles, {len(poses)} bubbles ({n_rays} rays), max range "
        f"{max_range:g} m, same mesh and rays for every caster, one process. Best of 5.",
        "",
        "| caster | rays/s | ratio (ours / it) |",
        "| --- | ---: | ---: |",
        f"| bubble-explore Embree 3, 1 thread | {rays_ours:,.0f} | |",
        f"| bubble-explore Embree 3, all threads | {n_rays / t_ours_mt:,.0f} | |",
        f"| trimesh + embreex (first hit) | {rays_peer:,.0f} | "
        f"{result['ratio_vs_trimesh_embreex_1_thread']:.2f} |",
        f"| embreex alone (distances) | {n_rays / t_raw:,.0f} | "
        f"{result['ratio_vs_embreex_raw_1_thread']:.2f} |",
        "",
        f"Hit/no-hit agreement with trimesh: {agree_hit:.5f}; largest range difference where "
        f"both hit: {max_diff:.2e} m.",
        "",
        f"One simulated place (terrain pose + ray cast + noise + Bubble): {place * 1e3:.1f} ms, "
        f"{result['place_speedup_vs_real_sensor']:.0f}x faster than the {REAL_SCAN_TIME_S:g} s "
        "a real pan/tilt scan takes (56 sweeps at the URG-04LX's 10 Hz).",
        "",
        "Run: `.venv/bin/python -m bench.run --only raycast`.",
    ]
    (out_dir / "raycast.md").write_text("\n".join(md) + "\n")
    return result


if __name__ == "__main__":
    print(json.dumps(main(Path(__file__).parent / "results"), indent=2))
