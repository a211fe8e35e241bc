"""Writers of CPET3DM-like sets over the simulator's worlds, so the loader is exercised as the
real data would exercise it (thesis 2.5.2 and 3.4.1):

- ``p2at_met``-like: 102 locations on a 6 x 17 grid over :func:`planetary` (60 m x 120 m),
  f1 0..360 deg in 0.3 deg steps, f2 -16..-5 deg in 0.5 deg steps;
- ``a100_dome``-like: 50 well-spaced locations over :func:`dome` (40 m across),
  f1 in 0.36 deg steps, f2 -30..-3 deg in 0.5 deg steps.

Each scan's points are the Laser3D's returns in the sensor frame (no point where nothing was
hit), its pose the sensor's true world<-sensor transform, with the robot's pitch and roll.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bubble_explore.datasets.cpet3dm import write_cpet3dm
from bubble_explore.sim.sensors import Laser3D
from bubble_explore.sim.worlds import World, dome, planetary


def _progress(it, total, desc, progress):
    if not progress:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, unit="scan")


def _scans(world: World, laser: Laser3D, poses):
    for pose in poses:
        points, t = laser.scan_points(world, pose)
        yield points, t


def p2at_met_poses(world: World, seed: int = 0, shape=(6, 17), margin=(5.0, 4.0)):
    """(N, 3) poses on a ``shape`` grid over the world, each moved to the nearest free spot."""
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax = world.bounds
    xs = np.linspace(xmin + margin[0], xmax - margin[0], shape[0])
    ys = np.linspace(ymin + margin[1], ymax - margin[1], shape[1])
    poses = []
    for y in ys:
        for x in xs:
            p = (x, y) if world.is_free(x, y, radius=0.5) else world.nearest_free((x, y))[:2]
            poses.append((float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi))))
    return np.array(poses)


def a100_dome_poses(world: World, n: int = 50, seed: int = 0, radius: float = 17.0):
    """(n, 3) poses spread over the dome at least ~3.5 m apart (best-candidate sampling)."""
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:
        best, best_d = None, -1.0
        for _ in range(30):
            r, a = radius * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
            x, y = r * np.cos(a), r * np.sin(a)
            if not world.is_free(x, y, radius=0.5):
                continue
            d = min((np.hypot(x - p[0], y - p[1]) for p in poses), default=np.inf)
            if d > best_d:
                best, best_d = (x, y), d
        if best is not None:
            poses.append((float(best[0]), float(best[1]), float(rng.uniform(-np.pi, np.pi))))
    return np.array(poses)


def generate_p2at_met(
    out_dir,
    seed: int = 0,
    world: World | None = None,
    shape=(6, 17),
    noise_std: float = 0.01,
    progress: bool = False,
    set_name: str = "p2at_met",
) -> Path:
    """Write a p2at_met-like set under ``out_dir``; returns its folder."""
    from bubble_explore.bubble import BubbleGrid

    world = planetary(seed=seed) if world is None else world
    grid = BubbleGrid.from_degrees(0.3, -16.0, -5.0, 0.5)
    laser = Laser3D(grid, max_range=30.0, noise_std=noise_std, seed=seed)
    poses = p2at_met_poses(world, seed, shape)
    scans = _progress(_scans(world, laser, poses), len(poses), set_name, progress)
    return write_cpet3dm(out_dir, set_name, scans)


def generate_a100_dome(
    out_dir,
    seed: int = 0,
    world: World | None = None,
    n: int = 50,
    noise_std: float = 0.01,
    progress: bool = False,
    set_name: str = "a100_dome",
) -> Path:
    """Write an a100_dome-like set under ``out_dir``; returns its folder."""
    from bubble_explore.bubble import BubbleGrid

    world = dome(seed=seed) if world is None else world
    grid = BubbleGrid.from_degrees(0.36, -30.0, -3.0, 0.5)
    laser = Laser3D(grid, max_range=30.0, noise_std=noise_std, seed=seed)
    poses = a100_dome_poses(world, n, seed)
    scans = _progress(_scans(world, laser, poses), len(poses), set_name, progress)
    return write_cpet3dm(out_dir, set_name, scans)
