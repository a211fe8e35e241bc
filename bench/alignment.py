"""Pose correction (thesis 3.3) against the registration peers a user would pick, on identical
simulated scan pairs (office world, 1000 x 56 bubble, 1 cm range noise, 10 % slip and Gaussian
encoder noise), in one process:

- heading: ``pose.heading_offset`` (DFT circular cross-correlation over pan, refined below one pan
  step) vs small_gicp GICP (one thread) and kiss-icp, after a turn in place;
- translation: ``pose.align`` (projective point-to-plane on the bubble grid) vs the same peers,
  after a straight drive of 1-20 m, all started from the same odometry.

Errors are against the simulator's true motion; times are the best of three runs per pair, then
the median over pairs. Writes ``alignment.json`` and ``alignment.md``."""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

DEG = math.pi / 180


def _relative(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    d = np.asarray(b[:2]) - np.asarray(a[:2])
    return np.array(
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], math.remainder(b[2] - a[2], 2 * math.pi)]
    )


def _matrix(m):
    x, y, a = m
    t = np.eye(4)
    t[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    t[0, 3], t[1, 3] = x, y
    return t


def _planar(t):
    return np.array([t[0, 3], t[1, 3], math.atan2(t[1, 0], t[0, 0])])


def _timed(fn, repeat=3):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def _free(world, rng, xs, ys, alphas):
    while True:
        p = (rng.uniform(*xs), rng.uniform(*ys), rng.uniform(*alphas))
        if not world.collides(p[0], p[1], 0.4):
            return p


def _pairs(kind: str, n: int, seed: int):
    from bubble_explore import BubbleGrid, sim

    world = sim.office(seed=1)
    grid = BubbleGrid(1000, -30 * DEG, 25 * DEG, 56)
    laser = sim.Laser3D(grid, max_range=30.0, noise_std=0.01, seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        if kind == "rotation":
            start = _free(world, rng, (2, 25), (-0.4, 0.4), (-3, 3))
        else:
            start = _free(world, rng, (1.0, 1.2), (-0.3, 0.3), (-0.05, 0.05))
        robot = sim.Robot(world, start, slip=0.1, encoder_noise=0.05, seed=1000 * seed + i)
        b0, t0, o0 = laser.scan(world, robot.true_pose), robot.true_pose, robot.odometry
        if kind == "rotation":
            robot.rotate(rng.uniform(-1.0, 1.0))
        else:
            robot.translate(rng.uniform(1.0, 20.0))
        b1, t1, o1 = laser.scan(world, robot.true_pose), robot.true_pose, robot.odometry
        out.append((b0, b1, _relative(t0, t1), _relative(o0, o1)))
    return out


def _small_gicp(b0, b1, init, **kw):
    import small_gicp

    r = small_gicp.align(
        b0.to_points(), b1.to_points(), init_T_target_source=_matrix(init), num_threads=1, **kw
    )
    return _planar(r.T_target_source)


def _kiss(b0, b1, init):
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.data.max_range = 30.0
    cfg.data.deskew = False
    cfg.mapping.voxel_size = 0.3
    cfg.registration.max_num_threads = 1
    k = KissICP(cfg)
    p0, p1 = b0.to_points(), b1.to_points()
    k.register_frame(p0, np.zeros(len(p0)))
    k.last_delta = _matrix(init)  # start from odometry like the others
    k.register_frame(p1, np.zeros(len(p1)))
    return _planar(k.last_pose)


def _summary(errors, times):
    return {
        "median_error": float(np.median(errors)),
        "max_error": float(np.max(errors)),
        "median_ms": 1e3 * float(np.median(times)),
    }


def main(out_dir, n_pairs: int = 10) -> dict:
    from bubble_explore import pose as P

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    heading = {}
    pairs = _pairs("rotation", n_pairs, seed=1)
    methods = {
        "bubble heading_offset": lambda b0, b1, init: (0.0, 0.0, P.heading_offset(b0, b1).dalpha),
        "small_gicp GICP (defaults)": _small_gicp,
        "small_gicp GICP (0.1 m voxels, tight)": lambda b0, b1, init: _small_gicp(
            b0,
            b1,
            init,
            downsampling_resolution=0.1,
            rotation_epsilon=1e-5,
            translation_epsilon=1e-5,
        ),  # fmt: skip
        "kiss-icp": _kiss,
    }
    for name, fn in methods.items():
        errs, times = [], []
        for b0, b1, truth, odom in pairs:
            est, dt = _timed(lambda fn=fn, b0=b0, b1=b1, odom=odom: fn(b0, b1, odom))
            errs.append(abs(math.remainder(est[2] - truth[2], 2 * math.pi)) / DEG)
            times.append(dt)
        heading[name] = _summary(errs, times) | {"unit": "deg"}

    translation = {}
    pairs = _pairs("translation", n_pairs, seed=2)
    methods = {
        "bubble align": lambda b0, b1, init: np.array(P.align(b0, b1, init).motion),
        "small_gicp GICP (defaults)": _small_gicp,
        "small_gicp GICP (0.1 m voxels, tight)": methods["small_gicp GICP (0.1 m voxels, tight)"],
        "kiss-icp": _kiss,
        "odometry": lambda b0, b1, init: np.asarray(init),
    }
    for name, fn in methods.items():
        errs, herrs, times = [], [], []
        for b0, b1, truth, odom in pairs:
            est, dt = _timed(lambda fn=fn, b0=b0, b1=b1, odom=odom: fn(b0, b1, odom))
            errs.append(math.hypot(est[0] - truth[0], est[1] - truth[1]))
            herrs.append(abs(math.remainder(est[2] - truth[2], 2 * math.pi)) / DEG)
            times.append(dt)
        translation[name] = _summary(errs, times) | {
            "unit": "m",
            "median_heading_error_deg": float(np.median(herrs)),
        }

    ref_h = heading["small_gicp GICP (defaults)"]
    ours_h = heading["bubble heading_offset"]
    ref_t = translation["small_gicp GICP (defaults)"]
    ours_t = translation["bubble align"]
    result = {
        "benchmark": "pose correction vs small_gicp / kiss-icp on identical simulated scan pairs",
        "data": "office world, 1000x56 bubble, 1 cm noise, 10 % slip, 5 % encoder noise",
        "pairs": n_pairs,
        "heading": heading,
        "translation": translation,
        "targets": {
            "heading_speedup_vs_small_gicp": {
                "target": 10.0,
                "measured": ref_h["median_ms"] / ours_h["median_ms"],
                "error_ratio": ours_h["median_error"] / max(ref_h["median_error"], 1e-12),
            },
            "align_error_ratio_vs_small_gicp": {
                "target": 1.2,
                "measured": ours_t["median_error"] / max(ref_t["median_error"], 1e-12),
                "time_ratio": ours_t["median_ms"] / ref_t["median_ms"],
            },
            "heading_median_error_deg": {"target": 0.1, "measured": ours_h["median_error"]},
            "translation_median_error_m": {"target": 0.02, "measured": ours_t["median_error"]},
        },
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "timing": "best of 3 per pair, median over pairs; one thread each",
    }
    (out_dir / "alignment.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = ["# Pose correction (thesis 3.3) vs small_gicp and kiss-icp", "", result["data"], ""]
    for title, table, unit in (("Heading after a turn in place", heading, "deg"),
                               ("Translation after a 1-20 m drive", translation, "m")):  # fmt: skip
        lines += [f"## {title}", "", f"| method | median error ({unit}) | max error | median ms |",
                  "| --- | --- | --- | --- |"]  # fmt: skip
        for name, r in table.items():
            lines.append(
                f"| {name} | {r['median_error']:.4g} | {r['max_error']:.4g} | "
                f"{r['median_ms']:.2f} |"
            )
        lines.append("")
    hs = result["targets"]["heading_speedup_vs_small_gicp"]
    ae = result["targets"]["align_error_ratio_vs_small_gicp"]
    lines += [
        f"heading_offset vs small_gicp (defaults): {hs['measured']:.1f}x faster (target >= 10x), "
        f"error ratio {hs['error_ratio']:.2f} (target <= 1).",
        f"align vs small_gicp (defaults): error ratio {ae['measured']:.2f} (target <= 1.2), "
        f"time ratio {ae['time_ratio']:.2f} (target <= 1).",
        "",
    ]
    (out_dir / "alignment.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main(Path(__file__).parent / "results")
