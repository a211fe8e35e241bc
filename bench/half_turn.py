"""The half turn of a turn-and-scan bubble measured by the laser
(``bubble_explore.hardware.motion.half_turn_from_overlap``) against odometry's.

The simulator's URG-04LX (``sim.Hokuyo``, 1 % range noise, and noise-free) scans from standable
poses of the ``office`` and of generated multi-room floors and mazes (tuning seeds), then again
after a true half turn of pi plus a slip error drawn uniformly within +-10 deg; odometry is
taken to believe exactly pi. Per world and noise: the measured turn's error (median, 90th
percentile, largest, deg), the share of views where no turn was measured (a featureless view:
odometry's is kept) and the time per measure. Writes ``bench/results/half_turn.json`` and ``.md``.

Targets, with the range noise: the 90th percentile within 0.25 deg (under a beam, 0.35 deg) and
at most 2 % of views off by more than 1 deg (a wrong minimum in a repeating view), against
odometry's slip of several degrees.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
TARGET_P90_DEG = 0.25
TARGET_GROSS = 0.02  # views off by more than 1 deg
POSES = 100


def _worlds():
    from bubble_explore import sim
    from bubble_explore.sim import generate

    yield "office", sim.office()
    for kind, seed in (("rooms", 0), ("rooms", 1), ("maze", 0), ("maze", 1)):
        yield f"{kind}_{seed}", generate.generate(kind, seed)


def run_world(name, world, noise: bool, rng) -> dict:
    from bubble_explore import sim
    from bubble_explore.hardware import motion

    hok = sim.Hokuyo(mount_height=0.4, noise=noise, seed=int(rng.integers(1 << 30)))
    inc = 2 * math.pi / 1024
    amin = (44 - 384) * inc
    xmin, ymin, xmax, ymax = world.region.bounds
    errs, none, spent = [], 0, 0.0
    while len(errs) + none < POSES:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if not world.standable(np.array([x]), np.array([y]))[0, 0]:
            continue
        pose = np.array([x, y, rng.uniform(-math.pi, math.pi)])
        true_turn = math.pi + math.radians(rng.uniform(-10.0, 10.0))
        first = hok.scan(world, pose)
        second = hok.scan(world, pose + np.array([0.0, 0.0, true_turn]))
        t0 = time.perf_counter()
        est = motion.half_turn_from_overlap(first, second, amin, inc, math.pi)
        spent += time.perf_counter() - t0
        if est is None:
            none += 1
            continue
        errs.append(abs(math.degrees(math.remainder(est - true_turn, 2 * math.pi))))
    e = np.array(errs)
    return {
        "world": name,
        "noise": noise,
        "views": POSES,
        "median_deg": float(np.median(e)),
        "p90_deg": float(np.percentile(e, 90)),
        "max_deg": float(e.max()),
        "gross": float(np.mean(e > 1.0)),
        "unmeasured": none / POSES,
        "ms_per_measure": 1000.0 * spent / POSES,
    }


def main(out_dir=None):
    from bench.common import machine, machine_line

    out = Path(out_dir) if out_dir else ROOT / "results"
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20)
    rows = [run_world(n, w, noise, rng) for n, w in _worlds() for noise in (True, False)]
    m = machine()
    worst = max(r["p90_deg"] for r in rows if r["noise"])
    gross = max(r["gross"] for r in rows if r["noise"])
    met = worst <= TARGET_P90_DEG and gross <= TARGET_GROSS
    res = {"rows": rows, "target_p90_deg": TARGET_P90_DEG, "target_gross": TARGET_GROSS,
           "met": met, "machine": m}  # fmt: skip
    (out / "half_turn.json").write_text(json.dumps(res, indent=2))
    lines = [
        "# The half turn of a turn-and-scan bubble, measured by the laser",
        "",
        "`python -m bench.run --only half_turn`: the simulator's URG-04LX, a true half turn of pi "
        "plus a slip error within +-10 deg, odometry believing pi; the error of "
        "`half_turn_from_overlap` against the true turn over 100 standable views per world.",
        "",
        "| world | range noise | median deg | p90 deg | max deg | off > 1 deg | unmeasured | ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['world']} | {'1 %' if r['noise'] else 'none'} | {r['median_deg']:.3f} | "
            f"{r['p90_deg']:.3f} | {r['max_deg']:.3f} | {r['gross']:.3f} | {r['unmeasured']:.2f} | "
            f"{r['ms_per_measure']:.1f} |"
        )
    lines += [
        "",
        f"Targets with the range noise: p90 within {TARGET_P90_DEG} deg, at most "
        f"{TARGET_GROSS:.0%} of views off by more than 1 deg: {'met' if met else 'NOT met'} "
        f"(worst p90 {worst:.3f} deg, worst share off {gross:.3f}). Odometry's error here is the "
        "slip itself, up to 10 deg. ms: the time per measure (numpy), at the load below.",
        "",
        machine_line(m),
    ]
    (out / "half_turn.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    import sys

    main(sys.argv[1] if len(sys.argv) > 1 else None)
