"""The complete strategy's part of the explorer (``explorer.strategy: complete``): the ground
the places saw, the obstacle faces they saw, the information gain of a direction against both,
and the occlusion gaps of a footprint as directions. :class:`CompleteStrategy` is a mixin of
:class:`~bubble_explore.explorer.core.Explorer`; its methods read the explorer's map and memos."""

from __future__ import annotations

import math

import numpy as np

from bubble_explore.explorer.openings import free_range
from bubble_explore.se2 import wrap_angle
from bubble_explore.topomap import Candidate, Status


def _sunflower(n: int = 64) -> np.ndarray:
    """(n, 2) points spread evenly over the unit disc (a sunflower pattern)."""
    k = np.arange(n) + 0.5
    ang = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.sqrt(k / float(n))[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])


SUNFLOWER = _sunflower()  # sample points of a disc, for the gain and seen-ground tests
SUNFLOWER.flags.writeable = False


class CompleteStrategy:
    """Seen ground, seen walls, gains and gap directions of the complete strategy."""

    def _seen_ground(self):
        """The ground the places saw: the union of their footprints (map frame) clipped to the
        ground-seeing radius, kept while no place is added."""
        import shapely
        from shapely.geometry import Polygon

        ps = [p for p in self.map.places() if p.footprint is not None and len(p.footprint) >= 3]
        memo = self._seen_memo_union
        if memo is not None and memo[0] == len(ps):
            return memo[1]
        reach = self._ground_r or math.inf  # farther, the ground is not seen (open space)
        polys = []
        for p in ps:
            rel = np.asarray(p.footprint, dtype=np.float64) - p.c
            d = np.hypot(rel[:, 0], rel[:, 1])
            f = np.minimum(1.0, reach / np.maximum(d, 1e-9))[:, None]
            polys.append(Polygon(p.c + rel * f).buffer(0))
        u = shapely.union_all(polys) if polys else Polygon()
        shapely.prepare(u)
        self._seen_memo_union = (len(ps), u)
        return u

    @staticmethod
    def _wall_segments(fp, hit, c) -> np.ndarray:
        """(M, 2, 2) map-frame segments between consecutive footprint points that are both
        returns and at about the same range (within 0.3 m plus 5 %): the obstacles' faces the
        place saw. Ground behind them is not what a bubble in front would see."""
        fp = np.asarray(fp, dtype=np.float64)
        d = np.hypot(*(fp - np.asarray(c, dtype=np.float64)[:2]).T)
        nxt = np.roll(np.arange(len(fp)), -1)
        ok = hit & hit[nxt] & (np.abs(d[nxt] - d) <= 0.3 + 0.05 * np.minimum(d, d[nxt]))
        return np.stack([fp[ok], fp[nxt[ok]]], axis=1)

    def _seen_walls(self):
        """(the ground the places saw, the obstacle faces they saw as one prepared geometry),
        kept while no place is added."""
        import shapely

        n = len(self._walls)
        memo = self._walls_memo
        if memo is not None and memo[0] == n:
            return memo[1], memo[2]
        segs = [w for w in self._walls.values() if len(w)]
        walls = shapely.multilinestrings(np.concatenate(segs)) if segs else None
        if walls is not None:
            shapely.prepare(walls)
        self._walls_memo = (n, self._seen_ground(), walls)
        return self._walls_memo[1], walls

    def _gain(self, tgt: np.ndarray, radius) -> np.ndarray:
        """Information gain of targets (K, 2) (complete strategy): the part of a disc round
        each (``radius`` (K,), 64 sunflower points, inside the world's bounds) that no place
        has seen (outside the union of the places' footprints) and that the target would see
        (the straight line to it crosses no obstacle face a place saw)."""
        import shapely

        seen_u, walls = self._seen_walls()
        q = tgt[:, None, :] + np.asarray(radius)[:, None, None] * SUNFLOWER[None, :, :]
        inb = np.ones(q.shape[:2], dtype=bool)
        if self.bounds is not None:
            x0, x1, y0, y1 = self.bounds
            inb = (q[..., 0] >= x0) & (q[..., 0] <= x1) & (q[..., 1] >= y0) & (q[..., 1] <= y1)
        unseen = inb & ~shapely.contains_xy(seen_u, q[..., 0], q[..., 1])
        if walls is not None and unseen.any():
            kk, jj = np.nonzero(unseen)
            lines = shapely.linestrings(
                np.stack([tgt[kk], q[kk, jj]], axis=1).reshape(-1, 2), indices=np.repeat(
                    np.arange(len(kk)), 2))  # fmt: skip
            unseen[kk, jj] = ~shapely.intersects(lines, walls)
        return unseen.sum(axis=1) / float(q.shape[1])

    @staticmethod
    def _shadows(fp, c):
        """The occlusion edges of a footprint ``fp`` (map frame) seen from ``c``: consecutive
        ring points whose range jumps by more than 1 m (behind a door's frame, a pillar, a
        corner). Per edge (index of its far point, the bearing and range of the point beside
        it on the far side, the nearer range, the middle of the unseen gap, map frame, and the
        side of the far ground: +1 counter-clockwise of the occluder's edge, -1 clockwise)."""
        fp = np.asarray(fp, dtype=np.float64)
        rel = fp - np.asarray(c, dtype=np.float64)[:2]
        d = np.hypot(rel[:, 0], rel[:, 1])
        nxt = np.roll(np.arange(len(fp)), -1)
        out = []
        for k in np.flatnonzero(np.abs(d[nxt] - d) > 1.0):
            far, near = (nxt[k], k) if d[nxt[k]] > d[k] else (k, nxt[k])
            # the bearing a little into the far side, off the occluder's edge
            step = 1 if (far - near) % len(fp) == 1 else -1
            side = (far + step) % len(fp)
            ang = float(math.atan2(rel[side, 1], rel[side, 0]))
            out.append((int(far), ang, float(d[side]), float(d[near]),
                        0.5 * (fp[far] + fp[near]), step))  # fmt: skip
        return out

    def _add_gaps(self, p, fp, tag, seen=None, obs=None) -> int:
        """Complete strategy: each occlusion edge of footprint ``fp`` of place ``p``
        (:meth:`_shadows`) whose gap is not yet seen (its middle outside ``seen``, when given)
        becomes an unexplored direction of ``p``, along the far side of the edge (turned off
        the occluder's edge by the angle half the robot's width plus ``opening_clearance_m``
        subtends at its range) to 1 m past the occluder, or 1.05 tau_p when that is farther (at
        most 0.8 m short of the far ground and ``step_m``; capped by the free range of ``obs``,
        the place's bubble, when given),
        kept against pruning until the gap is seen (:meth:`_keep_frontier`); once per edge and
        none within 1.5 m of a gap that has one. Returns how many were added."""
        from shapely import contains_xy

        ex = self.config.explorer
        shortest = max(ex.min_step_m, 1.05 * self.map.tau_p)
        added = 0
        clear = 0.5 * self.config.robot.width_m + ex.opening_clearance_m
        for k, ang, d_far, d_near, mid, side in self._shadows(fp, p.c):
            key = (p.id, tag * 100000 + k)
            if key in self._seen_targets:
                continue
            if seen is not None and contains_xy(seen, float(mid[0]), float(mid[1])):
                continue
            # a direction that failed (blocked on the way) does not speak for its gap: else
            # the gap is never tried from another place and the run ends with it unseen
            if any(
                math.hypot(mid[0] - a, mid[1] - b) < 1.5
                for (n, j), pts in self._frontier.items()
                if self.map.place(n).candidates[j].status != Status.FAILED
                for a, b in pts
            ):
                continue  # that gap has a direction already
            if self.bounds is not None:
                x0, x1, y0, y1 = self.bounds
                if not (x0 <= mid[0] <= x1 and y0 <= mid[1] <= y1):
                    continue
            # the ray just past the occluder's edge grazes it: a robot of width w on it hits
            # the edge (a door jamb with the corridor's wall beyond it in line). Its body
            # clears the edge by ``clear`` along the bearing turned that far into the far side
            ang = float(wrap_angle(ang + side * math.asin(min(1.0, clear / max(d_near, 1e-9)))))
            pan = float(wrap_angle(ang - p.pose[2]))
            # at least the shortest move that makes a new place (a door beside the robot:
            # 1 m past its jamb is not yet out of this place's reach) where the far ground
            # leaves room for it
            length = min(max(d_near + 1.0, shortest), d_far - 0.8, ex.step_m)
            fr = length + ex.margin_m
            if obs is not None:
                fr = min(fr, free_range(obs, pan, self.config))
            if min(length, fr - ex.margin_m) < shortest:
                continue
            self._seen_targets.add(key)
            self._frontier[(p.id, len(p.candidates))] = ((float(mid[0]), float(mid[1])),)
            p.candidates.append(Candidate(heading=ang, utility=length, free_range=fr, pan=pan,
                                          length=length))  # fmt: skip
            added += 1
        return added

    def add_seen_targets(self) -> int:
        """Complete strategy, before finishing: the occlusion edges of every place's stored
        footprint whose gaps no place has seen yet become directions (:meth:`_add_gaps`).
        Returns how many were added."""
        seen = self._seen_ground()
        added = 0
        for p in self.map.places():
            if p.footprint is not None and len(p.footprint) >= 3:
                added += self._add_gaps(p, p.footprint, 0, seen)
        return added

    def _prune_by_gain(self, i: int) -> None:
        """Complete strategy: a direction the thesis' rules prune (3.3.4 and ``prune_seen``)
        stays open while its information gain (:meth:`_gain`: a disc of the ground-seeing
        radius, at most twice its free range and at least 2 m, round its target, as an area) is
        at least ``min_gain_m2``: pruned only when it leads to a known place or seen ground
        *and* little unseen ground in sight of its target."""
        ex = self.config.explorer
        place = self.map.place(i)
        before = place.unexplored()
        if not before:
            return
        self._prune_thesis(i)
        if self._frontier:
            self._keep_frontier(i)  # the gaps not seen yet
        cut = [k for k in before if place.candidates[k].status == Status.PRUNED]
        if not cut:
            return
        key = (len(self._walls), tuple((k, c.heading, c.free_range, c.length) for k, c in
               ((k, place.candidates[k]) for k in cut)))  # fmt: skip
        keep = self._gain_memo.get(i)
        if keep is None or keep[0] != key:
            rad = ex.prune_seen_radius_m or self._ground_r or 10.0
            r_k = np.array([min(rad, max(2.0, 2.0 * place.candidates[k].free_range)) for k in cut])
            tgt = np.array([self.map.predicted_target(i, k, ex.step_m, ex.margin_m) for k in cut])
            area = self._gain(tgt, r_k) * math.pi * np.square(r_k)  # m^2
            keep = (key, [k for k, g in zip(cut, area.tolist()) if g >= ex.min_gain_m2])
            self._gain_memo[i] = keep
        for k in keep[1]:
            place.candidates[k].status = Status.UNEXPLORED
