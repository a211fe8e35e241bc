"""The explorer's decisions: local (3.2.1) and depth-first global exploration (3.2.2) on a
:class:`~bubble_explore.topomap.TopoMap`, one decision at a time (see the package docstring)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bubble_explore.config import ExploreConfig
from bubble_explore.explorer.backtrack import Backtrack
from bubble_explore.explorer.complete import SUNFLOWER, CompleteStrategy
from bubble_explore.explorer.ground import GroundStops
from bubble_explore.explorer.interfaces import (
    Action,
    DirectionFinder,
    Motion,
    Observation,
    PoseCorrector,
)
from bubble_explore.explorer.openings import (
    find_openings,
    footprint,
    free_range,
    free_ranges,
    obstacle_mask,
)
from bubble_explore.se2 import compose, wrap_angle
from bubble_explore.topomap import (
    Candidate,
    Status,
    TopoMap,
    bubble_descriptor,
    quantize_descriptor,
    seen_ring,
)


@dataclass
class ClosureRecord:
    """One node-assignment decision, with the truth for evaluating loop closures."""

    move: int
    assigned: int | None
    nearest: int | None
    distance_m: float
    descriptor_distance: float
    rejected_by_descriptor: bool
    true_pose: list | None = None


class Explorer(CompleteStrategy, GroundStops):
    """Local (3.2.1) + depth-first global exploration (3.2.2) on a :class:`TopoMap`.

    ``reach_limit(xy, heading, step) -> metres`` (optional, e.g.
    :meth:`DatasetBackend.reach_limit`): how far from map-frame ``xy`` along ``heading`` the
    robot may go (at most ``step``); a direction's free range is capped by it, so a move stays
    inside the area the backend serves, and a direction that leaves it at once is failed (out
    of bounds) like one blocked by an obstacle.

    ``utility(explorer, node, candidate) -> float | None`` replaces a candidate's own utility
    (nu rho, 3.3) when choosing the best direction at ``node``; returning None, NaN or -inf
    prunes that candidate (see :meth:`prune_candidate`).

    ``slope_fn(obs) -> {"theta", "lambda1"}`` (optional, e.g. :func:`default_slope_fn`): the
    bubble's local slope map (2.3) per pan; a move stops before a slope steeper than
    ``robot.max_slope_deg`` (:meth:`_slope`) and the place stores the map."""

    def __init__(
        self,
        config: ExploreConfig | None = None,
        start_pose=(0.0, 0.0, 0.0),
        directions: DirectionFinder | None = None,
        corrector: PoseCorrector | None = None,
        utility: Callable[[Explorer, int, Candidate], float] | None = None,
        slope_fn: Callable[[Observation], dict] | None = None,
        robot_id: int = 0,
        reach_limit: Callable[[np.ndarray, float, float], float] | None = None,
        bounds=None,
    ):
        self.config = config or ExploreConfig()
        m = self.config.map
        self.map = TopoMap(
            tau_p=self.config.tau_p(),
            use_descriptor=m.use_descriptor,
            descriptor_threshold=m.descriptor_threshold,
            prune_angle=math.radians(m.prune_angle_deg),
        )
        self.pose = np.asarray(start_pose, dtype=np.float64).reshape(3).copy()
        self.directions = directions
        self.corrector = corrector
        self.utility = utility
        self.slope_fn = slope_fn
        self.robot_id = robot_id
        self.reach_limit = reach_limit
        self.bounds = None if bounds is None else tuple(float(v) for v in bounds)
        self.current: int | None = None
        self.stack: list = []
        self.pending: Action | None = None
        self.done = False
        self.moves = 0
        self.closures: list = []
        self.decision_s: list = []
        self.update_s: list = []  # start and on_arrival: directions, descriptor, assignment
        self.correct_s: list = []  # of which pose correction (3.3)
        self.corrections = {"applied": 0, "rejected": 0, "failed": 0}  # per status (3.3)
        self.log: list = []  # one entry per base: estimated and true pose, node, kind
        self.goals: list = []  # queued goto targets, map-frame (x, y)
        self._ground_r: float | None = None  # ground-seeing radius of the sensor, m
        self.backtrack = Backtrack(self)  # back-tracking and detours, with their state
        self._via: dict | None = None  # the second leg of a move through an opening
        self._recenter: int | None = None  # node the robot last moved back onto
        # the seen-ground pruning's inputs per node when it last pruned nothing more, and the
        # places' rings: the same inputs give the same answer, so it is not computed again
        self._seen_memo: dict = {}
        self._rings_memo: tuple | None = None
        # team hook: the seen rings teammates reported, (centre (2,), uint8 ring) in this map's
        # frame; the seen-ground pruning counts them as its own places' (team.messages)
        self.heard_rings: list = []
        if self.config.explorer.detour_tries > 0:
            import scipy.ndimage  # noqa: F401  (the detour's planner; imported once here)
            import scipy.sparse.csgraph  # noqa: F401
        self._last_obs: Observation | None = None
        self._seen_targets: set = set()  # (place, footprint point) that gave a gap target
        self._frontier: dict = {}  # (place, candidate) -> the unseen gap's point it goes to
        self._seen_memo_union = None
        self._walls: dict = {}  # place -> (M, 2, 2) obstacle faces it saw (complete strategy)
        self._walls_memo = None
        self._gain_memo: dict = {}
        # complete strategy: (where the robot stood, map-frame stop point) of each failed move;
        # a bubble within tau_p of one stops there (:meth:`_apply_bumps`): no retry into it
        self._bumps: list = []
        # steep ground (map frame, (K, 2)) the bubble before the current one saw near the
        # robot, and the current one's: the ground under the lowest ray is what the one before saw
        self._steep_prev = self._steep_last = np.zeros((0, 2))

    # building places
    def _make_place(self, obs: Observation, descriptor=None) -> int:
        cfg = self.config
        m = cfg.map
        if self._ground_r is None:
            down = [t for t in obs.tilts if t < -1e-9]
            reach = [obs.sensor_height / math.tan(-t) for t in down]
            reach = [r for r in reach if r <= obs.max_range]
            self._ground_r = max(reach) if reach else 0.0
        # stored as uint8 log-scale codes: an appearance signature needs no more
        if descriptor is None:
            descriptor = bubble_descriptor(
                obs.ranges, m.descriptor_rows, m.descriptor_harmonics, obs.max_range
            )
        desc = quantize_descriptor(descriptor)
        self._slope(obs)  # the slope stops first: every free range below ends at them
        cands = []
        gaps = {}  # candidate index -> the opening it goes through (complete strategy)
        if self.directions is not None:
            ex = cfg.explorer
            obst = obstacle_mask(obs, cfg)
            found = [(float(p), float(u), None) for p, u in self.directions(obs)]
            tags = [] if ex.strategy == "complete" else None
            if ex.openings and ex.cap_by_free_range:
                found = self._with_openings(obs, found, obst, tags)
            else:
                found = [(p, u, ln, None) for p, u, ln in found]
            c, s_ = math.cos(self.pose[2]), math.sin(self.pose[2])
            for n_found, (pan, util, length, via) in enumerate(found):
                if via is not None:  # robot frame -> map frame
                    via = (float(self.pose[0] + c * via[0] - s_ * via[1]),
                           float(self.pose[1] + s_ * via[0] + c * via[1]))  # fmt: skip
                if util < ex.min_utility:
                    continue
                if tags and tags[n_found] is not None:
                    gaps[len(cands)] = tags[n_found]
                fr = free_range(obs, pan, cfg, obst) if ex.cap_by_free_range else math.inf
                if via is not None and ex.strategy == "complete":
                    # two legs round the door's frame: the first was found clear to the
                    # door's front, the second is checked from there; the straight line
                    # (through the frame) says nothing of the move, nor of its target
                    fr = max(fr, length + ex.margin_m)
                heading = wrap_angle(self.pose[2] + pan)
                if self.reach_limit is not None:
                    # the world's edge (a data set's served area) counts as an obstacle
                    lim = float(self.reach_limit(self.pose[:2], heading, ex.step_m))
                    fr = min(fr, lim + ex.margin_m)
                if self.bounds is not None and ex.cap_by_free_range:
                    fr = min(fr, self._to_bounds(heading))
                cands.append(
                    Candidate(
                        heading=heading,
                        utility=float(util),
                        free_range=fr,
                        pan=float(pan),
                        length=length,
                        via=via,
                    )
                )
        slope = self._slope(obs)
        fp = footprint(obs, self.pose)
        ring = None
        if cfg.explorer.prune_seen is not None and fp is not None and len(fp) >= 3:
            ring = seen_ring(self.pose[:2], fp, self._ground_r or obs.max_range)
        i = self.map.add_place(
            self.pose,
            candidates=cands,
            descriptor=desc,
            seen_ring=ring,
            slope=slope,
            ranges=obs.ranges.astype(np.float32) if m.keep_bubbles else None,
            footprint=fp,
            true_pose=None if obs.true_pose is None else np.asarray(obs.true_pose, float).copy(),
            robot=self.robot_id,
        )
        if cfg.explorer.strategy == "complete":
            full, hit = footprint(obs, self.pose, max_points=360, hits=True)
            if full is not None and len(full) >= 3:
                self._walls[i] = self._wall_segments(full, hit, self.pose[:2])
                if self.directions is not None:
                    self._add_gaps(self.map.place(i), full, 1, obs=obs)
        c, s_ = math.cos(self.pose[2]), math.sin(self.pose[2])
        for k, o in gaps.items():  # the ground beside a door's far side, map frame
            tang = np.array([-o.normal[1], o.normal[0]])
            pts = [o.mid + 1.5 * o.normal + 1.5 * sg * tang for sg in (1.0, -1.0)]
            self._frontier[(i, k)] = tuple(
                (
                    float(self.pose[0] + c * q[0] - s_ * q[1]),
                    float(self.pose[1] + s_ * q[0] + c * q[1]),
                )
                for q in pts
            )
        return i

    def _keep_frontier(self, i: int) -> None:
        """Complete strategy: a direction toward an unseen gap (:meth:`add_seen_targets`) is not
        pruned by the rules of 3.3.4 (its target may lie near a known place: the gap is behind
        an occluder from there); it is pruned once the gap is seen."""
        from shapely import contains_xy

        place = self.map.place(i)
        seen = None
        for k, cand in enumerate(place.candidates):
            pt = self._frontier.get((i, k))
            if pt is None or cand.status not in (Status.PRUNED, Status.UNEXPLORED):
                continue
            seen = self._seen_ground() if seen is None else seen
            gone = all(contains_xy(seen, *q) for q in pt)
            cand.status = Status.PRUNED if gone else Status.UNEXPLORED

    def _to_bounds(self, heading: float) -> float:
        """Distance from the robot along ``heading`` to the edge of the world's bounds, less
        half the robot's width: the area to explore ends there (beyond it, nothing to see); a
        move stops ``margin_m`` before it as before an obstacle."""
        x0, x1, y0, y1 = self.bounds
        m = 0.5 * self.config.robot.width_m
        c, s_ = math.cos(heading), math.sin(heading)
        x, y = self.pose[0], self.pose[1]
        t = math.inf
        if c > 1e-12:
            t = min(t, (x1 - m - x) / c)
        elif c < -1e-12:
            t = min(t, (x0 + m - x) / c)
        if s_ > 1e-12:
            t = min(t, (y1 - m - y) / s_)
        elif s_ < -1e-12:
            t = min(t, (y0 + m - y) / s_)
        return max(t, 0.0)

    def _with_openings(self, obs: Observation, found: list, obst, tags=None) -> list:
        """The directions with the bubble's openings (:func:`find_openings`), as (pan,
        utility, length, via) with via a robot-frame point or None. A direction that points
        into an opening the robot can cross (its corridor clear until past the gap's line)
        aims through the opening's middle instead; an opening within reach that no direction
        points into becomes a direction of utility nu rho (3.3, its pan extension times the
        range seen through it); one too oblique to cross from here is reached by two legs, via
        a point 0.8 m in front of its middle, then square through it. Any other direction
        stops abeam of the nearest opening in a wall along it when that is between 1.05 tau_p
        and ``abeam_stretch`` steps away (from there it is crossed square on).

        ``tags`` (the complete strategy), a list: filled with the opening each returned
        direction goes through (else None), and gaps between things get a direction too."""
        ex = self.config.explorer
        found = [(p, u, ln, None) for p, u, ln in found]
        opens = find_openings(obs, self.config, obst)
        if not opens:
            return found
        far = ex.abeam_stretch * ex.step_m
        near = 1.05 * self.map.tau_p
        ways = []  # (opening, pan, length, via) of the openings within reach
        for o in opens:
            if o.passable and o.cross <= far:
                fr = free_range(obs, o.pan, self.config, obst)
                # complete strategy: at least as far as makes a new place (a door beside it)
                want = o.length if tags is None else max(o.length, near)
                ways.append((o, o.pan, min(want, fr - ex.margin_m, far), None))
                continue
            a = o.mid - 0.8 * o.normal  # in front of the gap's middle, on the robot's side
            t = o.mid + 1.2 * o.normal
            if tags is not None and float(np.hypot(*t)) < near:
                # complete strategy, a door beside the robot: the target farther through it,
                # as far as makes a new place (1.05 tau_p from here), at most 3 m past it
                mn = float(o.mid @ o.normal)
                s_ = -mn + math.sqrt(max(mn * mn - float(o.mid @ o.mid) + near * near, 0.0))
                t = o.mid + min(max(s_, 1.2), 3.0) * o.normal
            da, dt = float(np.hypot(*a)), float(np.hypot(*t))
            if not (0.3 <= da <= far and near <= dt <= far):
                continue
            if free_range(obs, math.atan2(a[1], a[0]), self.config, obst) < da + 0.3:
                continue
            ways.append((o, float(math.atan2(t[1], t[0])), dt, a))

        def inside(pan, o):
            a, b = o.pans
            return wrap_angle(pan - a) >= -1e-9 and wrap_angle(pan - a) <= wrap_angle(b - a) + 1e-9

        out, used = [], set()
        for pan, util, length, _ in found:
            fr = free_range(obs, pan, self.config, obst)
            hit = [k for k, w in enumerate(ways) if inside(pan, w[0])]
            used.update(hit)
            # re-aimed only when the direction itself would not get through the opening
            blocked = [k for k in hit if fr - ex.margin_m < ways[k][0].cross + 0.3]
            if blocked:
                _, wpan, wlen, via = ways[blocked[0]]
                out.append((wpan, util, wlen, via))
                if tags is not None:
                    tags.append(ways[blocked[0]][0])
                continue
            u = np.array([math.cos(pan), math.sin(pan)])
            stops = []
            for o in opens:  # openings in a wall along the move: stop abeam of them
                s_, lat = float(o.mid @ u), abs(float(o.mid[0] * u[1] - o.mid[1] * u[0]))
                along = abs(float((o.right - o.left) @ u)) / o.width
                if near <= s_ <= min(far, fr - ex.margin_m) and 0.5 <= lat <= 4.0 and along > 0.85:
                    stops.append(s_)
            out.append((pan, util, min(stops) if stops else length, None))
            if tags is not None:
                tags.append(ways[hit[0]][0] if hit else None)
        for k, (o, wpan, wlen, via) in enumerate(ways):
            if k in used or any(abs(wrap_angle(wpan - q[0])) < math.radians(15) for q in out):
                continue
            if not o.wall and tags is None:  # a gap between things: no direction of its own
                continue
            out.append((wpan, o.extent * o.depth, wlen, via))
            if tags is not None:
                tags.append(o)
        return out

    def start(self, obs: Observation) -> int:
        """The first place: the mother node."""
        if self.current is not None:
            raise RuntimeError("start: the explorer has already started")
        t0 = time.perf_counter()
        self._slope(obs)
        self._remember_steep(obs)
        i = self._make_place(obs)
        self.update_s.append(time.perf_counter() - t0)  # the first place's directions too
        self.current = i
        self.stack = [i]
        self._last_obs = obs
        self._log(obs, i, "start")
        return i

    def _log(self, obs, node, kind, estimate=None):
        est = self.pose if estimate is None else estimate
        self.log.append(
            {
                "move": self.moves,
                "node": node,
                "kind": kind,
                "pose": [float(v) for v in self.pose],
                "estimate": [float(v) for v in est],
                "true_pose": None if obs.true_pose is None else [float(v) for v in obs.true_pose],
            }
        )

    # team hooks
    def prune_candidate(self, node: int, k: int, target: int | None = None) -> None:
        """Rule out candidate ``k`` of ``node`` (e.g. its target is covered by another robot):
        status ``pruned``, optionally recording the known node it leads to. Pruned candidates
        are never taken, and a node whose candidates are all pruned, taken or failed is
        skipped by the back-track. ValueError for an unknown node or index."""
        if node not in self.map.graph:
            raise ValueError(f"prune_candidate: no node {node!r} in the map")
        cands = self.map.place(node).candidates
        if not isinstance(k, (int, np.integer)) or not 0 <= int(k) < len(cands):
            raise ValueError(f"prune_candidate: k must index node {node}'s {len(cands)} candidates")
        cands[int(k)].status = Status.PRUNED
        if target is not None:
            cands[int(k)].target = int(target)

    def goto(self, goal) -> None:
        """Queue a map-frame target point (x, y): the next :meth:`decide` returns a ``goto``
        action straight to it (a collision stops it early; the place reached is used either
        way), the place reached is folded into the map like an explored one (new node or loop
        closure, edge from the current node, pushed on the depth-first stack) and the
        depth-first exploration carries on from there. Several goals are visited in order; a
        goal within tau_p of the robot is dropped. Restarts a finished explorer."""
        g = np.asarray(goal, dtype=np.float64).reshape(-1)
        if g.size < 2 or g.size > 3 or not np.all(np.isfinite(g)):
            raise ValueError(f"goto: goal must be finite (x, y[, alpha]), got {goal!r}")
        self.goals.append((float(g[0]), float(g[1])))
        self.done = False

    # deciding
    def own_utility(self, cand: Candidate) -> float:
        """The explorer's own score of a candidate, without the ``utility`` hook: ``order``
        ``farthest``, the longest free range first (whole metres, capped at the step's reach of
        the sensor), then nu rho (3.3): a corridor before the doors along it; ``utility``, nu
        rho alone."""
        if self.config.explorer.order == "farthest":
            fr = min(cand.free_range, self._last_obs.max_range if self._last_obs else 30.0)
            return math.floor(fr) + cand.utility / (1.0 + abs(cand.utility))
        return cand.utility

    def _utility(self, i: int, cand: Candidate) -> float:
        if self.utility is None:
            return self.own_utility(cand)
        u = self.utility(self, i, cand)
        u = math.nan if u is None else float(u)
        if math.isnan(u) or u == -math.inf:
            cand.status = Status.PRUNED  # pruned by the hook
            return -math.inf
        return u

    def decide(self) -> Action | None:
        """The next action, or None when exploration is finished (back at the mother node with
        no unexplored direction left)."""
        if self.current is None:
            raise RuntimeError("decide: call start(obs) first")
        if self.done:
            return None
        t0 = time.perf_counter()
        try:
            act = self._decide()
        finally:
            self.decision_s.append(time.perf_counter() - t0)
        self.pending = act
        if act is None:
            self.done = True
        return act

    def _decide(self) -> Action | None:
        ex = self.config.explorer
        i = self.current
        p = self.map.place(i)
        while self.goals:  # hand-over targets first
            gx, gy = self.goals[0]
            d = np.array([gx, gy]) - self.pose[:2]
            dist = float(np.hypot(*d))
            if dist <= self.map.tau_p:
                self.goals.pop(0)
                continue
            return Action(
                "goto", i, float(math.atan2(d[1], d[0])), dist, point=(float(gx), float(gy))
            )
        if self._via is not None:  # the second leg of a move through an opening
            v, self._via = self._via, None
            if v["node"] == i:
                k = v["candidate"]
                vec = np.asarray(v["target"]) - self.pose[:2]
                heading = float(math.atan2(vec[1], vec[0]))
                d = float(np.hypot(*vec))
                if self._last_obs is not None:
                    pan = wrap_angle(heading - self.pose[2])
                    d = min(d, free_range(self._last_obs, pan, self.config) - ex.margin_m)
                if d >= ex.min_step_m:
                    return Action("explore", i, heading, d, candidate=k)
                p.candidates[k].status = Status.FAILED
        while True:  # local step: best unexplored direction with room to move
            self._prune(i)
            k = self.map.best_candidate(i, lambda n, c: self._utility(n, c))
            if k is None:
                break
            cand = p.candidates[k]
            d = cand.move_length(ex.step_m, ex.margin_m)
            heading = cand.heading
            shortest = max(ex.min_step_m, 1.05 * self.map.tau_p)
            if d >= shortest and self._last_obs is not None and ex.cap_by_free_range:
                off = float(np.hypot(*(self.pose[:2] - p.c)))
                if self._last_obs.__dict__.get("_bumped"):  # a move failed near here
                    pan = wrap_angle(heading - self.pose[2])
                    d = min(d, free_range(self._last_obs, pan, self.config) - ex.margin_m)
                if off > 0.2:  # back at the place but not on it: aim at the same target
                    v = p.c + d * np.array([math.cos(heading), math.sin(heading)]) - self.pose[:2]
                    aim = float(math.atan2(v[1], v[0]))
                    fr = free_ranges(self._last_obs, [wrap_angle(aim - self.pose[2]),
                                     wrap_angle(heading - self.pose[2])], self.config)  # fmt: skip
                    to_aim = min(float(np.hypot(*v)), fr[0] - ex.margin_m)
                    along = min(d, fr[1] - ex.margin_m)  # else the same heading from here
                    heading, d = (aim, to_aim) if to_aim >= along else (heading, along)
                    if d < shortest and off > 0.5 and self._recenter != i:
                        # blocked from where the robot stands: first back onto the place
                        self._recenter = i
                        v = p.c - self.pose[:2]
                        return Action("backtrack", i, float(math.atan2(v[1], v[0])),
                                      off, target=int(i), goal=int(i))  # fmt: skip
            # a move shorter than tau_p would land on this very node (3.15)
            if d < shortest:
                cand.status = Status.FAILED
                continue
            if cand.via is not None:  # first to the front of the opening, then through it
                vec = np.asarray(cand.via) - self.pose[:2]
                if float(np.hypot(*vec)) > 0.3:
                    u = np.array([math.cos(cand.heading), math.sin(cand.heading)])
                    tgt = p.c + cand.move_length(ex.step_m, ex.margin_m) * u
                    self._via = {"node": i, "candidate": k, "target": [float(v) for v in tgt]}
                    cand.status = Status.TAKEN
                    self.backtrack.blocked = None
                    return Action("explore", i, float(math.atan2(vec[1], vec[0])),
                                  float(np.hypot(*vec)), candidate=k, via=True)  # fmt: skip
            cand.status = Status.TAKEN
            self._recenter = None
            # exploring from here: a blocked back-track is planned anew
            self.backtrack.blocked = None
            return Action("explore", i, heading, float(d), candidate=k)
        if (ex.strategy == "complete" and self.backtrack.blocked is None
                and self.backtrack.nearest_open() is None and self.add_seen_targets()):  # fmt: skip
            return self._decide()  # new targets: the local step, or the nearest open node
        return self.backtrack.decide()  # global step: back-track

    def _prune(self, i: int) -> None:
        """3.3.4 (directions to known places), and with ``prune_seen`` the directions whose
        target lies in ground the map has already seen: the disc a bubble at the target would
        see (inside the world's bounds) is sampled at 64 points spread evenly over its area
        (a sunflower pattern), a point is seen when it lies inside some place's seen ring
        (per 10 degree bin of that place, nearer than the ring's radius), and the direction is
        pruned when at least ``prune_seen`` of the points are seen."""
        if self.config.explorer.strategy == "complete":
            self._prune_by_gain(i)
        else:
            self._prune_thesis(i)

    def _prune_thesis(self, i: int) -> None:
        ex = self.config.explorer
        self.map.prune(i, ex.step_m, ex.margin_m)
        thr = ex.prune_seen
        if thr is None:
            return
        place = self.map.place(i)
        open_ = place.unexplored()
        if not open_:
            return
        cs, rings = self._rings()
        if cs is None:
            return
        # what a bubble at the target would see: a disc of the ground-seeing radius
        rad = ex.prune_seen_radius_m or self._ground_r
        if not rad:
            if place.seen_ring is None:
                return
            rad = float(np.percentile(place.seen_ring, 90)) / 10.0
        key = (self._rings_memo[0], rad, thr, len(self._frontier), ex.step_m, ex.margin_m,
               self.bounds,
               ex.cap_by_free_range, float(place.pose[0]), float(place.pose[1]),
               tuple((k, c.heading, c.free_range, c.length) for k, c in
                     ((k, place.candidates[k]) for k in open_)))  # fmt: skip
        if self._seen_memo.get(i) == key:
            return  # the same targets against the same rings: nothing more to prune
        unit = SUNFLOWER
        nb = rings.shape[1]
        # every open direction's 64 points at once (one point's test does not depend on the
        # others': the same values as one direction at a time)
        r_k = [min(rad, max(2.0, 2.0 * place.candidates[k].free_range))
               if ex.cap_by_free_range else rad for k in open_]  # fmt: skip
        tgt = np.array([self.map.predicted_target(i, k, ex.step_m, ex.margin_m) for k in open_])
        q = tgt[:, None, :] + np.array(r_k)[:, None, None] * unit[None, :, :]  # (K, 64, 2)
        inb = np.ones(q.shape[:2], dtype=bool)
        if self.bounds is not None:  # the world's outside is never going to be seen
            x0, x1, y0, y1 = self.bounds
            inb = (q[..., 0] >= x0) & (q[..., 0] <= x1) & (q[..., 1] >= y0) & (q[..., 1] <= y1)
        rel = q.reshape(1, -1, 2) - cs[:, None, :]
        b = np.floor(np.arctan2(rel[..., 1], rel[..., 0]) % (2 * math.pi) * nb / (2 * math.pi))
        b = np.clip(b.astype(int), 0, nb - 1)
        r = np.take_along_axis(rings, b, axis=1)
        seen = (np.hypot(rel[..., 0], rel[..., 1]) <= r).any(axis=0).reshape(inb.shape)
        n_in = inb.sum(axis=1).tolist()
        n_seen = (seen & inb).sum(axis=1).tolist()
        for k, m, s_ in zip(open_, n_in, n_seen):
            if (m == 0 or s_ / m >= thr) and (i, k) not in self._frontier:
                place.candidates[k].status = Status.PRUNED
        left = [k for k in open_ if place.candidates[k].status == Status.UNEXPLORED]
        self._seen_memo[i] = key[:-1] + (tuple(v for v in key[-1] if v[0] in left),)

    def _rings(self):
        """(centres (N, 2), seen-ring radii (N, bins) in m) of the places that have a ring."""
        ps = [p for p in self.map.places() if p.seen_ring is not None]
        heard = self.heard_rings
        if not ps and not heard:
            return None, None
        token = tuple((id(p), id(p.seen_ring), p.pose[0], p.pose[1]) for p in ps) + (len(heard),)
        memo = self._rings_memo
        if memo is not None and memo[0] == token:
            return memo[1], memo[2]
        cs = np.array([p.c for p in ps] + [c for c, _ in heard], dtype=np.float64).reshape(-1, 2)
        rings = np.array([p.seen_ring for p in ps] + [r for _, r in heard], dtype=np.float64)
        rings = rings / 10.0
        self._rings_memo = (token, cs, rings, ps)  # the places kept: their ids stay theirs
        return cs, rings

    # arriving
    def on_arrival(self, obs: Observation, motion: Motion) -> int:
        """Fold the place reached by the pending action into the map; returns its node."""
        t0 = time.perf_counter()
        try:
            return self._on_arrival(obs, motion)
        finally:
            self.update_s.append(time.perf_counter() - t0)

    def _on_arrival(self, obs: Observation, motion: Motion) -> int:
        act = self.pending
        if act is None:
            raise RuntimeError("on_arrival: no pending action (call decide first)")
        self.pending = None
        self.moves += 1
        self._slope(obs)
        prev_pose = self.pose.copy()
        # 3.12-3.14: dead reckoning from the measured rotation and distance
        # the rotation happens first, then a straight move along the new heading
        dalpha, dist = (float(v) for v in motion.odometry)
        odom = np.array([dist * math.cos(dalpha), dist * math.sin(dalpha), dalpha])
        delta = odom
        if (
            self.corrector is not None
            and self.config.explorer.pose_correction == "align"
            and self._last_obs is not None
        ):
            t0 = time.perf_counter()
            res = self.corrector(self._last_obs, obs, odom)
            status = getattr(res, "status", "applied")  # a plain corrector returns the step
            delta = np.asarray(getattr(res, "delta", res), dtype=np.float64).reshape(3)
            self.correct_s.append(time.perf_counter() - t0)
            self.corrections[status] = self.corrections.get(status, 0) + 1
        self.pose = np.array(compose(prev_pose, delta))
        estimate = self.pose.copy()  # before the node assigner may re-localize it
        if not motion.ok and self.config.explorer.strategy == "complete":
            self._bump(obs)
        self._remember_steep(obs)
        self._apply_bumps(obs)
        src = act.from_node
        if act.via:  # in front of the opening: no place here, the second leg follows
            if not motion.ok:
                self.map.place(src).candidates[act.candidate].status = Status.FAILED
                self._via = None
            self._last_obs = obs
            self._log(obs, src, act.kind, estimate)
            return src

        if act.kind == "explore":
            cand = self.map.place(src).candidates[act.candidate]
            if not motion.ok:
                cand.status = Status.FAILED
        if act.kind == "goto" and self.goals:
            self.goals.pop(0)  # reached, or stopped on the way: given up either way
        node = self._assign(obs, act, motion.ok)
        if act.kind == "explore":
            cand = self.map.place(src).candidates[act.candidate]
            if node != src:
                cand.target = node
        if node != src:
            self.map.add_edge(src, node, traversed=True)
        if act.kind == "backtrack" and act.target is not None:
            self.backtrack.after_move(act, node, motion.ok)
        self.current = node
        if not self.stack or self.stack[-1] != node:
            if act.kind in ("explore", "goto") or self.map.place(node).unexplored():
                self.stack.append(node)
        self._last_obs = obs
        self._log(obs, node, act.kind, estimate)
        return node

    def _assign(self, obs: Observation, act: Action, ok: bool = True) -> int:
        m = self.config.map
        if act.kind == "backtrack" and act.target is not None:
            # returning on purpose to a known place: it is that place when the move was
            # driven (within 2 tau_p of where the map has it) or stopped within tau_p of it
            tgt = self.map.place(act.target)
            reach = (2.0 if ok and not act.detour else 1.0) * self.map.tau_p
            if np.hypot(*(self.pose[:2] - tgt.c)) <= reach:
                tgt.visits += 1
                if self.config.explorer.relocalize:
                    self.pose[:2] = tgt.c  # re-localize on the known place
                return act.target
        # the descriptor only where the node assigner needs it (not on a planned return)
        desc = bubble_descriptor(
            obs.ranges, m.descriptor_rows, m.descriptor_harmonics, obs.max_range
        )
        a = self.map.assign(self.pose, desc)
        self.closures.append(
            ClosureRecord(
                self.moves,
                a.node,
                a.nearest,
                a.distance_m,
                a.descriptor_distance,
                a.rejected_by_descriptor,
                None if obs.true_pose is None else [float(v) for v in obs.true_pose],
            )
        )
        if a.node is not None:
            self.map.place(a.node).visits += 1
            return a.node
        return self._make_place(obs, desc)

    # state for resume
    def state(self) -> dict:
        return {
            "pose": [float(v) for v in self.pose],
            "current": self.current,
            "stack": list(self.stack),
            "done": self.done,
            "moves": self.moves,
            "log": self.log,
            "closures": [c.__dict__ for c in self.closures],
            "decision_s": list(self.decision_s),
            "update_s": list(self.update_s),
            "correct_s": list(self.correct_s),
            "corrections": dict(self.corrections),
            "goals": [list(g) for g in self.goals],
            "blocked": self.backtrack.blocked,
            "tries": dict(self.backtrack.tries),
            "via": self._via,
            "reopened": self.backtrack.reopened,
            "kept": self.backtrack.kept,
            "recenter": self._recenter,
            "seen_targets": sorted([int(a), int(b)] for a, b in self._seen_targets),
            "walls": {str(k): np.asarray(v).tolist() for k, v in sorted(self._walls.items())},
            "bumps": [[[float(v) for v in a], [float(v) for v in q]] for a, q in self._bumps],
            "steep": [self._steep_prev.tolist(), self._steep_last.tolist()],
            "frontier": [
                [int(a), int(b), [list(q) for q in v]]
                for (a, b), v in sorted(self._frontier.items())
            ],
        }

    def load_state(self, st: dict, tmap: TopoMap) -> None:
        self.map = tmap
        self.pose = np.array(st["pose"], dtype=np.float64)
        self.current = st["current"]
        self.stack = list(st["stack"])
        self.done = bool(st["done"])
        self.moves = int(st["moves"])
        self.log = list(st["log"])
        self.closures = [ClosureRecord(**c) for c in st["closures"]]
        self.decision_s = list(st["decision_s"])
        self.update_s = list(st.get("update_s", []))
        self.correct_s = list(st.get("correct_s", []))
        self.corrections = dict.fromkeys(("applied", "rejected", "failed"), 0)
        self.corrections.update(st.get("corrections", {}))
        self.goals = [tuple(g) for g in st.get("goals", [])]
        self.backtrack.blocked = st.get("blocked")
        self.backtrack.tries = dict(st.get("tries", {}))
        self._via = st.get("via")
        self.backtrack.reopened = int(st.get("reopened", 0))
        self.backtrack.kept = st.get("kept")
        self._recenter = st.get("recenter")
        self._seen_targets = {(int(a), int(b)) for a, b in st.get("seen_targets", [])}
        self._frontier = {
            (int(a), int(b)): tuple(tuple(q) for q in v) for a, b, v in st.get("frontier", [])
        }
        self._seen_memo_union = None
        self._walls = {
            int(k): np.asarray(v, dtype=np.float64).reshape(-1, 2, 2)
            for k, v in st.get("walls", {}).items()
        }
        self._walls_memo = None
        self._gain_memo = {}
        self._bumps = [(np.asarray(a, dtype=np.float64), np.asarray(q, dtype=np.float64))
                       for a, q in st.get("bumps", [])]  # fmt: skip
        self._steep_prev, self._steep_last = (np.asarray(v, dtype=np.float64).reshape(-1, 2)
                                              for v in st.get("steep", [[], []]))  # fmt: skip
