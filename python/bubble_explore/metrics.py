"""Exploration metrics: path length, places, covered area (the thesis' and the true one),
overlap between robots and mission time.

- Thesis-style covered area (Tables 3.1, 4.1): each place contributes the ground polygon traced
  by its bubble's highest usable tilt parallel (the thesis used f2 = -5 deg, the highest tilt its
  data always had): vertex k at horizontal distance rho cos(f2) along the world direction
  alpha + f1_k from the place; the covered area is the area of the union (shapely).
- True covered fraction: the union of the ground cells the simulator says were visible from the
  places, over the world's traversable area.
- Overlap between robots: sum of the robots' individual covered areas over the area of their
  union, minus one (0 = no overlap, 1 = two robots covered the same ground).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import unary_union


def _xy(positions, name="positions") -> np.ndarray:
    a = np.asarray(positions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] < 2:
        raise ValueError(f"{name} must have shape (N, 2) or (N, 3), got {a.shape}")
    return a[:, :2]


def path_length(positions) -> float:
    """Length (m) of the polyline through ``positions`` ((N, 2) points or (N, 3) poses
    (x, y, alpha); only x and y count)."""
    xy = _xy(positions)
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def n_places(places) -> int:
    """Number of places: of a graph (``number_of_nodes``) or of a sequence."""
    if hasattr(places, "number_of_nodes"):
        return int(places.number_of_nodes())
    return len(places)


def highest_usable_tilt(ranges, min_valid: float = 0.5, count_open: bool = False) -> int | None:
    """Row index of the highest tilt of ``ranges`` (n_tilt, n_pan) whose fraction of finite
    cells (and +inf cells if ``count_open``) is at least ``min_valid``; None if no row is."""
    r = np.asarray(ranges, dtype=np.float64)
    ok = np.isfinite(r) | (np.isposinf(r) if count_open else False)
    frac = ok.mean(axis=1)
    rows = np.nonzero(frac >= min_valid)[0]
    return int(rows[-1]) if len(rows) else None


def parallel_polygon(
    bubble, tilt_index: int | None = None, max_range: float | None = None, min_valid: float = 0.5
) -> Polygon:
    """The ground polygon of one place (world frame): the bubble's tilt parallel ``tilt_index``
    (default :func:`highest_usable_tilt`). NaN cells are skipped; +inf cells reach
    ``max_range`` cos(f2) if ``max_range`` is given, else are skipped. Empty if unusable."""
    r = np.asarray(bubble.ranges, dtype=np.float64)
    grid = bubble.grid
    if tilt_index is None:
        tilt_index = highest_usable_tilt(r, min_valid, count_open=max_range is not None)
        if tilt_index is None:
            return Polygon()
    row = r[tilt_index].copy()
    if max_range is not None:
        row[np.isposinf(row)] = float(max_range)
    ok = np.isfinite(row)
    if ok.sum() < 3:
        return Polygon()
    f2 = float(np.asarray(grid.tilts)[tilt_index])
    x, y, alpha = (float(v) for v in bubble.pose)
    pan = np.asarray(grid.pans)[ok] + alpha
    d = row[ok] * math.cos(f2)
    poly = Polygon(np.column_stack([x + d * np.cos(pan), y + d * np.sin(pan)]))
    return poly if poly.is_valid else shapely.make_valid(poly)


def covered_geometry(bubbles, max_range: float | None = None, min_valid: float = 0.5):
    """Union of the places' :func:`parallel_polygon` s."""
    polys = [parallel_polygon(b, None, max_range, min_valid) for b in bubbles]
    polys = [p for p in polys if not p.is_empty]
    return unary_union(polys) if polys else Polygon()


def covered_area_thesis(bubbles, max_range: float | None = None, min_valid: float = 0.5) -> float:
    """Thesis-style covered area (m^2) of the places' bubbles."""
    return float(covered_geometry(bubbles, max_range, min_valid).area)


def true_covered_mask(
    world,
    poses,
    sensor_height: float = 0.8,
    max_range: float = 30.0,
    resolution: float = 0.5,
    tilt_range=None,
):
    """(mask, xs, ys): union of :meth:`World.visible_ground` over ``poses`` (x, y, alpha)."""
    xs, ys = world.cell_centers(resolution)
    mask = np.zeros((len(ys), len(xs)), dtype=bool)
    for pose in poses:
        m, _, _ = world.visible_ground(pose, sensor_height, max_range, resolution, tilt_range)
        mask |= m
    return mask, xs, ys


def true_coverage(
    world,
    poses,
    sensor_height: float = 0.8,
    max_range: float = 30.0,
    resolution: float = 0.5,
    tilt_range=None,
    radius: float = 0.0,
) -> float:
    """Fraction of the world's traversable cells seen from ``poses`` (simulator truth)."""
    seen, _, _ = true_covered_mask(world, poses, sensor_height, max_range, resolution, tilt_range)
    free, _, _ = world.traversable_mask(resolution, radius)
    total = free.sum()
    return float((seen & free).sum() / total) if total else 0.0


def overlap(coverages, resolution: float | None = None) -> float:
    """Sum of individual covered areas over the area of their union, minus one. Each coverage
    is a shapely geometry or a boolean mask (all masks on the same grid)."""
    coverages = list(coverages)
    if not coverages:
        raise ValueError("coverages must not be empty")
    if all(isinstance(c, np.ndarray) for c in coverages):
        masks = [np.asarray(c, dtype=bool) for c in coverages]
        if len({m.shape for m in masks}) != 1:
            raise ValueError("coverage masks must all have the same shape")
        union = np.logical_or.reduce(masks).sum()
        total = sum(int(m.sum()) for m in masks)
    else:
        if any(isinstance(c, np.ndarray) for c in coverages):
            raise TypeError("coverages must be all shapely geometries or all boolean masks")
        union = unary_union(coverages).area
        total = sum(c.area for c in coverages)
    return float(total / union - 1.0) if union > 0 else 0.0


def mission_time(poses, speed: float = 1.0, turn_rate: float = 0.4) -> float:
    """Simulated seconds to visit ``poses`` in order at the robot's speeds (defaults: the
    Jaguar's measured 1.0 m/s and 0.4 rad/s): before each leg the robot turns in place to face
    it, then drives it. With (N, 3) poses the robot starts at the first pose's heading; with
    (N, 2) positions it starts facing the first leg."""
    a = np.asarray(poses, dtype=np.float64)
    xy = _xy(a, "poses")
    if not (speed > 0 and turn_rate > 0):
        raise ValueError("speed and turn_rate must be > 0")
    if len(xy) < 2:
        return 0.0
    d = np.diff(xy, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    headings = np.arctan2(d[:, 1], d[:, 0])
    heading = a[0, 2] if a.shape[1] >= 3 else headings[0]
    t = 0.0
    for h, length in zip(headings, lengths):
        if length == 0:
            continue
        turn = (h - heading + math.pi) % (2 * math.pi) - math.pi
        t += abs(turn) / turn_rate + length / speed
        heading = h
    return float(t)
