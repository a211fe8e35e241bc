"""Ground the robot cannot climb, from one bubble (2.3, 3.2.1): where along each pan the ground
first gets steeper than ``robot.max_slope_deg``, and the stops a failed move leaves behind.

The thesis' slope map (:func:`bubble_explore.terrain.slope_map`) gives one slope per pan, along
the pan. The base tips on the full gradient of the ground, across the heading too (a side slope
of 26 degrees stops it as one ahead does), so :func:`steep_stops` also fits the ground's gradient
on a grid of the bubble's levelled ground returns: per ``cell`` m cell the mean of its returns,
per cell a plane z = a + b x + c y through its 3 x 3 neighbours' means (least squares), steep
where atan(|(b, c)|) exceeds the limit.

Two stops stand in for ground the bubble does not see (within about a metre of the base, under
its lowest ray): the steep cells the bubble before saw there, and the point ahead of each
failed move (:func:`bump_stop`; complete strategy)."""

from __future__ import annotations

import math

import numpy as np

from bubble_explore.config import ExploreConfig
from bubble_explore.explorer.interfaces import Observation
from bubble_explore.explorer.openings import free_range, obstacle_profile, stop_at

CELL_M = 0.25  # grid cell of the ground fit, m: 3 cells span about a track's length
REACH_M = 8.0  # the fit's reach from the robot, m (beyond a step's length plus its margin)
_MIN_CELLS = 5  # of 9 in a fit with data
# the ground within about this far of the base is under the bubble's lowest ray: the previous
# bubble's steep cells stand in for it (:func:`point_stops`)
NEAR_M = 2.0


def levelled_points(obs: Observation) -> np.ndarray:
    """(n_tilt, n_pan, 3) the bubble's returns in the levelled robot frame (x forward, z up, the
    sensor at z = 0), turned by the base's attitude (``obs.attitude``, REP-103) when known; NaN
    where no finite return."""
    from bubble_explore.explorer.terrain_align import levelling

    t = obs.tilts[:, None]
    p = obs.pans[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(t) * np.cos(p), np.cos(t) * np.sin(p), np.sin(t)), -1)
    if obs.attitude is not None:
        d = d @ levelling(float(obs.attitude[0]), float(obs.attitude[1])).T
    with np.errstate(invalid="ignore"):
        r = np.where(np.isfinite(obs.ranges), obs.ranges, np.nan)
    return d * r[..., None]


def ground_slope_grid(obs: Observation, ground: np.ndarray, cell: float = CELL_M,
                      reach: float = REACH_M) -> tuple:  # fmt: skip
    """(slope (n, n) rad, NaN where unknown; the grid's origin offset, m): the ground's gradient
    magnitude per ``cell`` of a square grid centred on the robot, from the returns ``ground``
    (n_tilt, n_pan bool) of :func:`levelled_points`."""
    from scipy import ndimage

    pts = levelled_points(obs)[ground]
    n = 2 * int(math.ceil(reach / cell)) + 1
    lo = -0.5 * n * cell
    ij = np.floor((pts[:, :2] - lo) / cell).astype(np.int64)
    keep = np.all((ij >= 0) & (ij < n), axis=1) & np.isfinite(pts[:, 2])
    flat = ij[keep, 0] * n + ij[keep, 1]
    cnt = np.bincount(flat, minlength=n * n).reshape(n, n)
    w = (cnt > 0).astype(np.float64)

    def mean(v):  # per cell the mean of its returns' coordinate v (the fit's points)
        return np.bincount(flat, weights=v, minlength=n * n).reshape(n, n) / np.maximum(cnt, 1)

    gx, gy, z = (mean(pts[keep, a]) for a in range(3))
    k = np.ones((3, 3))

    def s(a):
        return ndimage.correlate(a * w, k, mode="constant")

    sw = s(np.ones_like(z))
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my, mz = s(gx) / sw, s(gy) / sw, s(z) / sw
        cxx, cyy, cxy = (
            s(gx * gx) / sw - mx * mx,
            s(gy * gy) / sw - my * my,
            s(gx * gy) / sw - mx * my,
        )
        cxz, cyz = s(gx * z) / sw - mx * mz, s(gy * z) / sw - my * mz
        det = cxx * cyy - cxy * cxy
        b = (cyy * cxz - cxy * cyz) / det
        c = (cxx * cyz - cxy * cxz) / det
        full = (2.0 / 3.0) * cell * cell  # a full 3 x 3 window's variance along an axis
        ok = (sw >= _MIN_CELLS) & (det > 0.25 * full * full) & (w > 0)
        slope = np.where(ok, np.arctan(np.hypot(b, c)), np.nan)
    return slope, lo


def steep_stops(obs: Observation, config: ExploreConfig, ground: np.ndarray,
                cell: float = CELL_M, reach: float = REACH_M) -> tuple:  # fmt: skip
    """((n_pan,) horizontal distance along each pan to the first ground (:func:`ground_slope_grid`
    of the returns ``ground``) steeper than ``robot.max_slope_deg``, within a cell of the pan's
    line (the heading drifts), +inf where none is seen within ``reach``; (K, 2) robot-frame
    centres of the steep cells). Not steep: a cell within 2 cells of a cell holding an obstacle
    return (not ``ground``), and a steep cell with no steep neighbour."""
    from scipy import ndimage

    slope, lo = ground_slope_grid(obs, ground, cell, reach)
    with np.errstate(invalid="ignore"):
        steep = slope > math.radians(config.robot.max_slope_deg)
    n = steep.shape[0]
    # the foot of an obstacle is the obstacle mask's (a return on it counted as ground tilts
    # the fit), and one steep cell alone is a stray return: a slope spans cells
    pts = levelled_points(obs)[np.isfinite(obs.ranges) & ~ground]
    ij = np.floor((pts[:, :2] - lo) / cell).astype(np.int64)
    ij = ij[np.all((ij >= 0) & (ij < n), axis=1)]
    near = np.zeros(steep.shape, dtype=bool)
    near[ij[:, 0], ij[:, 1]] = True
    steep &= ~ndimage.binary_dilation(near, np.ones((5, 5), dtype=bool))
    steep &= ndimage.correlate(steep.astype(np.int64), np.ones((3, 3), dtype=np.int64),
                               mode="constant") >= 2  # fmt: skip
    ci, cj = np.nonzero(steep)
    xy = np.column_stack([(ci + 0.5) * cell + lo, (cj + 0.5) * cell + lo])
    steep = ndimage.binary_dilation(steep, np.ones((3, 3), dtype=bool))
    s = np.arange(0.0, reach, 0.5 * cell)
    c, sn = np.cos(obs.pans), np.sin(obs.pans)
    i = np.floor((s[None, :] * c[:, None] - lo) / cell).astype(np.int64)
    j = np.floor((s[None, :] * sn[:, None] - lo) / cell).astype(np.int64)
    inside = (i >= 0) & (i < n) & (j >= 0) & (j < n)
    hit = np.zeros(i.shape, dtype=bool)
    hit[inside] = steep[i[inside], j[inside]]
    first = np.argmax(hit, axis=1)
    return np.where(hit.any(axis=1), s[first], np.inf), xy


def bump_stop(pose, heading: float, config: ExploreConfig) -> np.ndarray:
    """Map-frame point a failed move leaves (blocked, too steep): half the robot's width plus
    0.1 m ahead of where it stopped, along the move's ``heading``: what stopped it stands
    there, seen or not (the bubble sees no ground within about a metre of the base)."""
    lead = 0.5 * config.robot.width_m + 0.1
    return np.array([pose[0] + lead * math.cos(heading), pose[1] + lead * math.sin(heading)])


def bump_stops(obs: Observation, pose, bumps: list, near: float) -> np.ndarray:
    """(n_pan,) stops of the bubble at ``pose`` from the remembered ``bumps`` ((where the robot
    stood, the stop point) map-frame pairs) of moves that failed within ``near`` m of here:
    each stop point at its distance along the nearest pan; +inf elsewhere."""
    q = [b for a, b in bumps if math.hypot(a[0] - pose[0], a[1] - pose[1]) <= near]
    return point_stops(obs, pose, np.reshape(q, (-1, 2)), 0.0, math.inf)


def point_stops(obs: Observation, pose, pts: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n_pan,) stops of the bubble at ``pose`` at the map-frame points ``pts`` (K, 2) that lie
    ``lo`` to ``hi`` m from it: each at its distance along the nearest pan; +inf elsewhere."""
    out = np.full(obs.pans.size, np.inf)
    if len(pts) == 0:
        return out
    c, s_ = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = pts[:, 0] - pose[0], pts[:, 1] - pose[1]
    x, y = c * dx + s_ * dy, -s_ * dx + c * dy
    d = np.hypot(x, y)
    keep = (d >= lo) & (d <= hi)
    if not keep.any():
        return out
    step = 2 * math.pi / obs.pans.size  # pans evenly spaced from obs.pans[0]
    k = (
        np.round((np.arctan2(y[keep], x[keep]) - obs.pans[0]) / step).astype(np.int64)
        % obs.pans.size
    )
    np.minimum.at(out, k, d[keep])
    return out


def to_map(pose, xy: np.ndarray) -> np.ndarray:
    """Robot-frame points (K, 2) of a base at ``pose`` in the map frame."""
    c, s_ = math.cos(pose[2]), math.sin(pose[2])
    xy = np.reshape(xy, (-1, 2))
    return np.column_stack([pose[0] + c * xy[:, 0] - s_ * xy[:, 1],
                            pose[1] + s_ * xy[:, 0] + c * xy[:, 1]])  # fmt: skip


class GroundStops:
    """The explorer's stops for ground it cannot climb (a mixin of
    :class:`~bubble_explore.explorer.Explorer`: its ``config``, ``pose``, ``map``, ``slope_fn``,
    ``_bumps``, ``_steep_prev`` and ``_steep_last``)."""

    def _slope(self, obs: Observation) -> dict:
        """3.2.1 with the bubble's local slope map (2.3, ``slope_fn(obs)``: per bubble pan the
        slope ``theta``, rad, and the distance to its start ``lambda1``, m): along a pan whose
        slope is steeper than the robot climbs (``robot.max_slope_deg``) the bubble's free
        range ends where the slope starts (:func:`stop_at`), so a move stops ``margin_m``
        before it and a direction whose slope starts too near is inaccessible (failed without
        moving). Returns the slope map as the place stores it: ``map.slope_pans`` pans evenly
        spaced from pan 0, float16, each the nearest bubble pan's; {} without ``slope_fn``."""
        if self.slope_fn is None:
            return {}
        memo = obs.__dict__.get("_slope")
        if memo is not None:
            return memo
        sm = self.slope_fn(obs)
        theta = np.asarray(sm["theta"], dtype=np.float64)
        lam = np.asarray(sm["lambda1"], dtype=np.float64)
        lim = math.radians(self.config.robot.max_slope_deg)
        with np.errstate(invalid="ignore"):
            steep = np.isfinite(lam) & (np.abs(theta) > lim)
        # a slope that is the face of an obstacle (a wall, a rock: it starts within 1 m of
        # the nearest obstacle return) is the obstacle mask's; terrain is what starts before
        steep &= lam < obstacle_profile(obs, self.config) - 1.0
        stops = np.where(steep, np.maximum(lam, 0.0), np.inf)
        if "steep_at" in sm:  # the ground's full gradient: a side slope stops the base too
            stops = np.minimum(stops, np.asarray(sm["steep_at"], dtype=np.float64))
            obs.__dict__["_steep_xy"] = np.asarray(sm.get("steep_xy", np.zeros((0, 2))))
        stop_at(obs, self.config, stops)
        n = self.config.map.slope_pans
        want = np.arange(n) * (2 * np.pi / n)
        diff = np.abs((obs.pans[None, :] - want[:, None] + np.pi) % (2 * np.pi) - np.pi)
        idx = np.argmin(diff, axis=1)
        memo = {"theta": theta[idx].astype(np.float16), "lambda1": lam[idx].astype(np.float16)}
        obs.__dict__["_slope"] = memo
        return memo

    def _apply_bumps(self, obs: Observation) -> None:
        """Complete strategy: the bubble ``obs`` (taken at ``self.pose``) stops at the points
        where moves that failed within tau_p of here were stopped (:func:`bump_stops`): what
        stopped them (a slope, a rock) may lie where the bubble sees no ground, within about a
        metre of the base, and a direction, back-track or detour into it is not tried again."""
        if "_bumped" in obs.__dict__:
            return
        stops = bump_stops(obs, self.pose, self._bumps, self.map.tau_p)
        obs.__dict__["_bumped"] = bool(np.isfinite(stops).any())  # a move failed near here
        # and the steep ground the bubble before saw where this one sees none (not under the
        # base itself: it stands there)
        near = point_stops(obs, self.pose, self._steep_prev, 0.5 * self.config.robot.width_m,
                           NEAR_M)  # fmt: skip
        stops = np.minimum(stops, near)
        if np.isfinite(stops).any():
            stop_at(obs, self.config, stops)

    def _bump(self, obs: Observation) -> None:
        """A move failed and the robot stands where it stopped (``self.pose``), facing the move:
        unless the bubble ``obs`` shows what stopped it (an obstacle return in the robot's
        corridor within 0.3 m of the stop point, :func:`bump_stop`), the stop point is
        remembered (:meth:`_apply_bumps`)."""
        q = bump_stop(self.pose, self.pose[2], self.config)
        if free_range(obs, 0.0, self.config) > float(np.hypot(*(q - self.pose[:2]))) + 0.3:
            self._bumps.append((self.pose[:2].copy(), q))

    def _remember_steep(self, obs: Observation) -> None:
        """The bubble ``obs`` (at ``self.pose``) becomes the last one whose steep ground near
        the robot the next bubble uses (:meth:`_apply_bumps`)."""
        self._steep_prev = self._steep_last
        self._steep_last = to_map(self.pose, obs.__dict__.get("_steep_xy", np.zeros((0, 2))))
