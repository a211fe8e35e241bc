"""Local exploration directions (thesis 3.2.1) on 1000 x 56 bubbles: the C++ core
(``directions.find``: OpenCV components merged across the seam) against a numpy +
``scipy.ndimage.label`` implementation of the same rules (``directions.find_numpy``), in one process
on the same data; the two must agree before they are timed. Writes ``directions.json`` / ``.md``."""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

DEG = math.pi / 180


def _best_of(fn, repeat: int, number: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _bubbles():
    from bubble_explore import BubbleGrid, sim

    grid = BubbleGrid(1000, -30.0 * DEG, 25.0 * DEG, 56)  # 0.36 deg pans, 1 deg tilts
    out = {}
    office = sim.office(seed=1)
    laser = sim.Laser3D(grid, max_range=30.0, noise_std=0.01, dropout=0.01, seed=1)
    out["office corridor"] = laser.scan(office, (12.0, 0.0, 0.3))
    planetary = sim.planetary(seed=0)
    laser = sim.Laser3D(grid, max_range=30.0, noise_std=0.01, dropout=0.01, seed=2)
    out["planetary"] = laser.scan(planetary, planetary.starts[0])
    # p2at_met-like scan that stops below the horizon.
    low = BubbleGrid(1000, -16.0 * DEG, -5.0 * DEG, 56)
    laser = sim.Laser3D(low, max_range=30.0, noise_std=0.01, seed=3)
    out["planetary, tilts -16..-5 deg"] = laser.scan(planetary, planetary.starts[0])
    return out


def _same(a, b) -> bool:
    if not all(
        np.array_equal(getattr(a, n), getattr(b, n))
        for n in ("explored", "blocked", "binary", "labels")
    ):
        return False
    da = [(d.pan_index, d.extension_cells, round(d.utility, 9)) for d in a.directions]
    db = [(d.pan_index, d.extension_cells, round(d.utility, 9)) for d in b.directions]
    return da == db and len(a.narrow) == len(b.narrow)


def main(out_dir) -> dict:
    from bubble_explore import directions as D

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = {}
    for name, bubble in _bubbles().items():
        fast = D.find(bubble)
        ref = D.find_numpy(bubble)
        if not _same(fast, ref):
            raise RuntimeError(f"{name}: core and numpy reference disagree")
        t_core = _best_of(lambda b=bubble: D.find(b), repeat=7, number=20)
        t_ref = _best_of(lambda b=bubble: D.find_numpy(b), repeat=5, number=3)
        cases[name] = {
            "shape": list(bubble.ranges.shape),
            "components": fast.num_components,
            "directions": len(fast.directions),
            "narrow": len(fast.narrow),
            "core_ms": 1e3 * t_core,
            "numpy_scipy_ms": 1e3 * t_ref,
            "speedup": t_ref / t_core,
        }
    result = {
        "benchmark": "directions.find vs numpy + scipy.ndimage.label (same rules, same output)",
        "target_speedup": 20.0,
        "cases": cases,
        "min_speedup": min(c["speedup"] for c in cases.values()),
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "timing": "best of repeats, one thread, same process and data",
    }
    (out_dir / "directions.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        "# directions.find (thesis 3.2.1)",
        "",
        "C++ core vs numpy + scipy.ndimage.label of the same rules; outputs checked identical.",
        "",
        "| bubble | shape | components | directions | core ms | numpy+scipy ms | speedup |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, c in cases.items():
        lines.append(
            f"| {name} | {c['shape'][0]}x{c['shape'][1]} | {c['components']} | "
            f"{c['directions']} | {c['core_ms']:.3f} | {c['numpy_scipy_ms']:.2f} | "
            f"{c['speedup']:.1f}x |"
        )
    lines += ["", f"Target >= 20x; minimum measured {result['min_speedup']:.1f}x.", ""]
    (out_dir / "directions.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main(Path(__file__).parent / "results")
