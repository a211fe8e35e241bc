"""A planar stand-in world for team runs: a bounded field with round obstacles and straight walls.

It answers what a team run needs exactly and fast: ranges along a fan of rays (the bubble's
horizontal parallel), the ground seen from a place within the coverage radius (the thesis' area,
the ground polygon of the highest usable tilt parallel, clipped by what blocks the view), and the
free area for true coverage. Obstacles are circles (x, y, r) and segments (x0, y0, x1, y1); the
field's rectangle bounds the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box


@dataclass
class Field2D:
    bounds: tuple  # (xmin, ymin, xmax, ymax), metres
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    name: str = "field"

    def __post_init__(self):
        xmin, ymin, xmax, ymax = (float(v) for v in self.bounds)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(
                f"bounds must be (xmin, ymin, xmax, ymax) with max > min: {self.bounds}"
            )
        self.bounds = (xmin, ymin, xmax, ymax)
        self.circles = np.asarray(self.circles, dtype=float).reshape(-1, 3)
        self.segments = np.asarray(self.segments, dtype=float).reshape(-1, 4)
        edges = np.array(
            [
                [xmin, ymin, xmax, ymin],
                [xmax, ymin, xmax, ymax],
                [xmax, ymax, xmin, ymax],
                [xmin, ymax, xmin, ymin],
            ]
        )
        self._all_segments = np.vstack([self.segments, edges])
        self._free = None

    @property
    def free_area(self):
        """The traversable ground: the rectangle less the obstacles (shapely geometry)."""
        if self._free is None:
            shape = box(*self.bounds)
            if len(self.circles):
                rocks = shapely.union_all([Point(x, y).buffer(r, 32) for x, y, r in self.circles])
                shape = shape.difference(rocks)
            self._free = shape
        return self._free

    def is_free(self, xy, clearance: float = 0.0) -> bool:
        x, y = float(xy[0]), float(xy[1])
        xmin, ymin, xmax, ymax = self.bounds
        if not (
            xmin + clearance <= x <= xmax - clearance and ymin + clearance <= y <= ymax - clearance
        ):
            return False
        if len(self.circles):
            d = np.hypot(self.circles[:, 0] - x, self.circles[:, 1] - y) - self.circles[:, 2]
            if np.any(d < clearance):
                return False
        if len(self.segments):
            if np.any(_point_segment_distance(x, y, self.segments) < clearance):
                return False
        return True

    def ray_ranges(self, xy, angles, max_range: float) -> np.ndarray:
        """Distance along each world-frame angle to the first obstacle; +inf beyond max_range."""
        ox, oy = float(xy[0]), float(xy[1])
        a = np.asarray(angles, dtype=float)
        dx, dy = np.cos(a), np.sin(a)
        best = np.full(a.shape, np.inf)
        if len(self.circles):
            cx = self.circles[:, 0] - ox
            cy = self.circles[:, 1] - oy
            r = self.circles[:, 2]
            proj = dx[:, None] * cx[None, :] + dy[:, None] * cy[None, :]
            perp2 = (cx * cx + cy * cy)[None, :] - proj * proj
            disc = r[None, :] ** 2 - perp2
            with np.errstate(invalid="ignore"):
                sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
            t0 = proj - sq
            t1 = proj + sq
            t = np.where(t0 >= 0, t0, np.where(t1 >= 0, 0.0, np.nan))  # inside a rock: blocked
            t = np.where(np.isnan(t), np.inf, t)
            best = np.minimum(best, t.min(axis=1))
        s = self._all_segments
        ex = s[:, 2] - s[:, 0]
        ey = s[:, 3] - s[:, 1]
        wx = s[:, 0] - ox
        wy = s[:, 1] - oy
        den = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx[None, :] * ey[None, :] - wy[None, :] * ex[None, :]) / den
            u = (wx[None, :] * dy[:, None] - wy[None, :] * dx[:, None]) / den
        ok = (np.abs(den) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf)
        best = np.minimum(best, t.min(axis=1))
        best[best > max_range] = np.inf
        return best

    def visible_polygon(self, xy, radius: float, n_rays: int = 120) -> Polygon:
        """The ground seen from ``xy`` within ``radius``: a fan of rays clipped at the obstacles."""
        a = np.arange(n_rays) * (2 * math.pi / n_rays)
        r = np.minimum(self.ray_ranges(xy, a, radius), radius)
        pts = np.column_stack([xy[0] + r * np.cos(a), xy[1] + r * np.sin(a)])
        poly = Polygon(pts)
        if not poly.is_valid:
            poly = shapely.make_valid(poly)
        return poly.intersection(box(*self.bounds))


def _point_segment_distance(x, y, seg):
    ax, ay, bx, by = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    vx, vy = bx - ax, by - ay
    ll = np.maximum(vx * vx + vy * vy, 1e-12)
    t = np.clip(((x - ax) * vx + (y - ay) * vy) / ll, 0, 1)
    return np.hypot(ax + t * vx - x, ay + t * vy - y)


def open_field(width: float = 60.0, height: float = 60.0) -> Field2D:
    """An empty rectangle centred on the origin."""
    return Field2D((-width / 2, -height / 2, width / 2, height / 2), name="open")


def planetary_field(seed: int = 0) -> Field2D:
    """A 60 m x 120 m planetary-like field (the p2at_met extent, x -45..15, y -100..20).

    Scattered rocks, a crater rim, and two outcrop ridges; seeded.
    """
    rng = np.random.default_rng(seed)
    bounds = (-45.0, -100.0, 15.0, 20.0)
    circles = []
    # Crater rim: an arc of boulders with a gap, near the middle.
    for a in np.linspace(0.3, 2 * math.pi - 0.3, 14):
        circles.append([-15 + 7 * math.cos(a), -40 + 7 * math.sin(a), 1.2])
    # Outcrop ridges: chains of overlapping rocks.
    for x0, y0, x1, y1 in [(-45, -65, -25, -62), (-5, -15, 15, -20)]:
        for t in np.linspace(0, 1, 10):
            circles.append([x0 + t * (x1 - x0), y0 + t * (y1 - y0), 1.5])
    # Scattered rocks away from the thesis' starts.
    starts = np.array([[-17.4, 10.5], [-19.2, -76.4], [13.4, -93.4], [-38.4, -11.0],
                       [-0.4, -44.5], [-14.9, -76.0]])  # fmt: skip
    while len(circles) < 14 + 20 + 40:
        x = rng.uniform(bounds[0], bounds[2])
        y = rng.uniform(bounds[1], bounds[3])
        r = rng.uniform(0.4, 1.5)
        if np.min(np.hypot(starts[:, 0] - x, starts[:, 1] - y)) > r + 3:
            circles.append([x, y, r])
    return Field2D(bounds, np.array(circles), name="planetary")


def webots_outdoor_field(seed: int = 0) -> Field2D:
    """An outdoor field for three robots (thesis Figure 4.2): 50 m x 50 m with big obstacles."""
    rng = np.random.default_rng(seed)
    bounds = (-25.0, -25.0, 25.0, 25.0)
    circles = [[-8, 8, 3.0], [10, 12, 2.5], [6, -9, 3.5], [-12, -12, 2.0], [16, -2, 2.0]]
    while len(circles) < 15:
        x, y = rng.uniform(-22, 22, 2)
        if min(math.hypot(x - c[0], y - c[1]) for c in circles) > 6:
            circles.append([x, y, rng.uniform(0.6, 1.5)])
    walls = [[-20, 20, -5, 20], [5, -20, 20, -20]]
    return Field2D(bounds, np.array(circles), np.array(walls, dtype=float), name="webots_outdoor")


FIELDS = {"open": open_field, "planetary": planetary_field, "webots_outdoor": webots_outdoor_field}
