"""Team runs with the single-robot ``Explorer`` on the full simulator (``bubble_explore.sim``).

``ExplorerRobot`` gives an :class:`bubble_explore.explorer.Explorer` and its backend (simulated 3D
laser or Hokuyo, slip and encoder noise, pose correction) the three calls the event-driven team
simulation makes: ``sense()``, ``decide(scorer)``, ``travel(move)``. The strategy reaches the
explorer through its ``utility`` hook: before each decision the robot scores the unexplored
candidates of every node on its depth-first stack in one batch (so a strategy can compare them),
marks the ones the strategy rules out as pruned, and the hook returns the scores.

``explore`` is what ``bubble_explore.explore(world, starts, robots=N)`` hands over to.

Approximations (documented): the backend drives a move when it is decided (its duration is then
known and the robot is ready after it plus ``scan_time``); a robot that dies during a move is
left where the move ends, without sensing there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bubble_explore.metrics import team_metrics, true_footprint
from bubble_explore.se2 import wrap_angle
from bubble_explore.team.robot import Move


@dataclass
class _Node:
    id: int
    est: np.ndarray
    true: np.ndarray
    descriptor: np.ndarray


class ExplorerRobot:
    """One Explorer + backend, driven by the team simulation."""

    def __init__(self, rid, world, start, config, seed: int, scan_time: float | None = None):
        from bubble_explore.explorer import (
            Explorer,
            corrector_for,
            default_directions,
            make_backend,
        )

        self.id = int(rid)
        self.world = world
        self.config = config
        self.seed = int(seed)
        # the one time model (config.robot.scan_time_s), as the single robot's pipeline.run
        self.scan_time = float(config.robot.scan_time_s if scan_time is None else scan_time)
        self._sent_rings = 0  # places whose seen ring went out already (delta coding)
        self._heard: set = set()  # (robot, place) of the rings heard
        self._rings_by: dict = {}  # robot -> (centres (P, 2), ring radii (P, bins) m) heard
        self.divide = True  # drop (defer) targets in a nearer teammate's seen ground
        self._deferred: list = []  # (1 + teammate, target xy) dropped as that teammate's work
        start = np.asarray(start, dtype=float).reshape(-1)
        if start.size == 2:
            start = np.append(start, 0.0)
        self.backend = make_backend(world, start, config, self.seed)
        self.ex = Explorer(
            config,
            start,
            directions=default_directions(config),
            corrector=corrector_for(config),
            utility=self._utility,
            robot_id=self.id,
            reach_limit=getattr(self.backend, "reach_limit", None),
            bounds=getattr(world, "bounds", None),  # as the single-robot explore_single()
        )
        self._scorer = None
        self._scores: dict = {}
        self._motion = None
        self.est = start[:2].copy()
        self.true = start[:2].copy()
        self.path_true = [self.true.copy()]
        self.path_est = [self.est.copy()]
        self.coverage_polys = []
        self.coverage_polys_est = []
        self.distance = 0.0
        self.moves = 0
        self.finished = False
        self._blocked = 0  # back moves in a row that went nowhere (a collision stopped them)
        self._handed = False  # it has driven to a target handed over (goto)

    # what the team simulation reads
    @property
    def nodes(self):
        out = []
        for p in self.ex.map.places():
            tp = p.true_pose if p.true_pose is not None else p.pose
            out.append(_Node(p.id, np.asarray(p.pose[:2]), np.asarray(tp[:2]), p.descriptor))
        return out

    @property
    def edges(self):
        return [(min(a, b), max(a, b)) for a, b in self.ex.map.graph.edges]

    def _utility(self, explorer, i, cand):
        return self._scores.get((i, id(cand)), -math.inf)

    # what the team tells each other beyond positions (team.messages)
    def new_rings(self, piggyback: int = 0) -> list:
        """(place id, centre (2,), uint8 seen ring) of the places made since the last call, with
        the ``piggyback`` before them re-sent (a lost message loses no ring for good)."""
        ps = [p for p in self.ex.map.places() if p.seen_ring is not None]
        lo = max(0, min(self._sent_rings, len(ps)) - piggyback)
        self._sent_rings = len(ps)
        return [(int(p.id), np.asarray(p.c[:2], dtype=float), p.seen_ring) for p in ps[lo:]]

    def _teammates_ground(self, targets, origin, kn) -> np.ndarray:
        """Per target: it lies in ground teammate j reported seen (one of j's seen rings) and
        j is done (nothing was left beyond what it saw), or j is busy and nearer to it (where j
        is, or said it goes) than this robot: the direction is j's to follow (j holds the
        directions beyond its seen ground), so this robot drops it; of two busy robots that both
        saw it, the nearer keeps it. A silent teammate's ground is not dropped (hand-over)."""
        out = np.zeros(len(targets), dtype=int)  # 1 + the teammate whose work it is, 0: none
        mine = np.hypot(*(targets - self.est).T)
        now, silence = getattr(kn, "now", None), getattr(kn, "silence", math.inf)
        for j, (cs, rings) in self._rings_by.items():
            if j not in kn.current or j not in kn.heard_at:
                continue
            if kn.done.get(j, False):
                # done: it left nothing in what it saw; this robot drops a target there when
                # the ground 3 m beyond it is seen too (a room seen through its door is not)
                u = targets - origin
                u = u / np.maximum(np.hypot(*u.T), 1e-9)[:, None]
                near = self._seen_by_any(targets + 3.0 * u)
            elif now is not None and now - kn.heard_at[j] > silence:
                continue  # silent (dead or cut off): its ground is open again (hand-over)
            else:  # both robots' present positions, a metre to spare: never both drop it
                near = np.hypot(*(targets - kn.current[j]).T) + 1.0 < mine
            if not near.any():
                continue
            hit = _inside_rings(targets, cs, rings) & near & (out == 0)
            out[hit] = j + 1
        return out

    def reopen(self, kn, now: float, silence: float):
        """An idle robot takes up again the nearest target it left to a teammate that has since
        stopped or fallen silent, unless the team has seen it and the ground beyond (the
        done-teammate rule of :meth:`_teammates_ground`): a Move, or None."""
        keep, best, best_d = [], None, math.inf
        for owner, tg in self._deferred:
            j = owner - 1
            if not (kn.done.get(j, False) or now - kn.heard_at.get(j, -math.inf) > silence):
                keep.append((owner, tg))
                continue
            u = tg - self.est
            u = u / max(float(np.hypot(*u)), 1e-9)
            # a silent teammate may have left anything there: 3 m beyond must be seen too; a
            # done one explored what it reached, so 1 m beyond (3 m past a target by a wall
            # lies behind it, ground no one can see)
            beyond = 1.0 if kn.done.get(j, False) else 3.0
            if self._seen_by_any((tg + beyond * u)[None, :])[0] or self.knows_place(tg):
                continue  # seen, and beyond it too: nothing left there
            d = float(np.hypot(*(tg - self.est)))
            if d < best_d:
                if best is not None:
                    keep.append(best)
                best, best_d = (owner, tg), d
            else:
                keep.append((owner, tg))
        self._deferred = keep
        return None if best is None else self.goto(best[1])

    def seen_beyond(self, target, origin, beyond: float | None = None) -> bool:
        """Whether the ground ``beyond`` m (default two moves, 2 step_m) past ``target`` (away
        from ``origin``) is seen by this robot or the team: a silent robot's open target with
        nothing left behind it. Planetary, robot 1 dead at 30 % (against the fault-free run):
        3 or 5 m past leaves every target of the dead robot (0.967x the reachable coverage in
        0.60x the time); 10 m, 4 hand-overs, 0.987x in 0.92x; 15 m, 1.10x in 2.17x; no such
        test, 1.07x in 1.73x."""
        if beyond is None:
            beyond = 2.0 * float(self.config.explorer.step_m)
        tg = np.asarray(target, dtype=float)[:2]
        u = tg - np.asarray(origin, dtype=float)[:2]
        u = u / max(float(np.hypot(*u)), 1e-9)
        return bool(self._seen_by_any((tg + beyond * u)[None, :])[0])

    def _seen_by_any(self, pts) -> np.ndarray:
        """Per point: inside the seen ring of one of its own places or of those heard."""
        cs, rings = self.ex._rings()
        if cs is None:
            return np.zeros(len(pts), dtype=bool)
        return _inside_rings(pts, cs, rings)

    def hear_rings(self, sender: int, rings) -> None:
        """Teammate ``sender``'s seen rings: the explorer's seen-ground pruning counts them as
        its own places' (``Explorer.heard_rings``), so it drops directions the team has seen."""
        for pid, c, ring in rings:
            if (sender, pid) not in self._heard:
                self._heard.add((sender, pid))
                self.ex.heard_rings.append((np.asarray(c, dtype=float)[:2], ring))
                cs, rs = self._rings_by.get(sender, (np.zeros((0, 2)), np.zeros((0, len(ring)))))
                self._rings_by[sender] = (
                    np.vstack([cs, np.asarray(c, dtype=float)[None, :2]]),
                    np.vstack([rs, np.asarray(ring, dtype=float)[None, :] / 10.0]),
                )

    def sense(self) -> int:
        from shapely.geometry import Polygon

        n_before = len(self.ex.map)
        if self.ex.current is None:
            self.backend.reseed(self.seed, 0, 1)
            node = self.ex.start(self.backend.sense())
        else:
            self.backend.reseed(self.seed, self.ex.moves + 1, 1)
            node = self.ex.on_arrival(self.backend.sense(), self._motion)
        self.est = np.asarray(self.ex.pose[:2], dtype=float).copy()
        log = self.ex.log[-1]
        tp = log["true_pose"] if log["true_pose"] is not None else log["pose"]
        self.true = np.asarray(tp[:2], dtype=float)
        self.path_true.append(self.true.copy())
        self.path_est.append(self.est.copy())
        poly_t = poly_e = Polygon()
        if len(self.ex.map) > n_before:
            p = self.ex.map.place(node)
            if p.footprint is not None and len(p.footprint) >= 3:
                poly_e = Polygon(np.asarray(p.footprint, dtype=float)).buffer(0)
                poly_t = Polygon(true_footprint(p)).buffer(0)
        self.coverage_polys.append(poly_t)
        self.coverage_polys_est.append(poly_e)
        return node

    def _score_stack(self, scorer):
        ex = self.config.explorer
        self._scores = {}
        nodes = list(dict.fromkeys([self.ex.current] + list(self.ex.stack)))
        for i in nodes:
            p = self.ex.map.place(i)
            if not p.unexplored():  # nothing to prune or score (most of a deep stack)
                continue
            self.ex._prune(i)  # 3.3.4 and the ground seen by it and by the team (heard rings)
            ks = list(p.unexplored())
            if not ks:
                continue
            cands = [p.candidates[k] for k in ks]
            d = np.array([min(ex.step_m, max(c.free_range - ex.margin_m, 0.0)) for c in cands])
            h = np.array([c.heading for c in cands])
            origin = np.asarray(p.pose[:2], dtype=float)
            targets = origin + d[:, None] * np.column_stack([np.cos(h), np.sin(h)])
            # nu rho (3.3) for eq. 4.1; a strategy that keeps the explorer's own order (coverage)
            # ranks by its own utility, so a robot with nothing heard decides as it would alone
            own = getattr(scorer, "own_order", False)
            base = np.array([max(self.ex.own_utility(c) if own else c.utility, 1e-12)
                             for c in cands])  # fmt: skip
            s = np.asarray(scorer(origin, targets, base), dtype=float)
            kn = getattr(scorer, "knowledge", None)
            theirs = np.zeros(len(ks), dtype=bool)
            if kn is not None and self.divide:  # ground a teammate saw and is nearer to
                theirs = self._teammates_ground(targets, origin, kn)
            for k, c, v, t, tg in zip(ks, cands, s, theirs, targets):
                if t:  # deferred: taken up again if that teammate stops or falls silent
                    self.ex.prune_candidate(i, k)
                    self._deferred.append((int(t), tg.copy()))
                elif not np.isfinite(v):
                    self.ex.prune_candidate(i, k)  # ruled out by the team (covered by others)
                else:
                    self._scores[(i, id(c))] = float(v)

    def open_targets(self, limit: int = 12) -> list:
        """Planned places of the unexplored candidates on its depth-first stack (nearest
        first): what a teammate takes over when this robot falls silent."""
        ex = self.config.explorer
        out = []
        for i in dict.fromkeys([self.ex.current] + list(reversed(self.ex.stack))):
            if i is None:
                continue
            for k in self.ex.map.place(i).unexplored():
                out.append(np.asarray(self.ex.map.predicted_target(i, k, ex.step_m, ex.margin_m)))
        out.sort(key=lambda t: float(np.hypot(*(t[:2] - self.est))))
        return [t[:2].copy() for t in out[:limit]]

    def knows_place(self, xy) -> bool:
        """Whether one of its places lies within tau_p of ``xy`` (team frame)."""
        tau = self.config.tau_p()
        xy = np.asarray(xy, dtype=float)[:2]
        return any(float(np.hypot(*(np.asarray(p.pose[:2]) - xy))) < tau
                   for p in self.ex.map.places())  # fmt: skip

    def goto(self, goal):
        """Hand-over: drive to ``goal`` (the explorer's goto action) and explore from there."""
        self.ex.goto(np.asarray(goal, dtype=float)[:2])
        self.finished = False
        self._handed = True
        return self.decide(self._scorer)

    def decide(self, scorer):
        if self.finished:
            return None
        if scorer is not None:
            self._scorer = scorer
            self._score_stack(scorer)
        return self._act(self.ex.decide())

    def _act(self, act):
        stuck = self._handed and act is not None and act.kind == "backtrack"
        if act is None or (stuck and self._blocked >= BLOCKED_MOVES):
            self.finished = True
            return None
        self.backend.reseed(self.seed, self.ex.moves + 1, 0)
        motion = self.backend.drive(wrap_angle(act.heading - self.ex.pose[2]), act.distance)
        self._motion = motion
        dist = float(motion.odometry[1])
        self.distance += dist
        # a robot whose way back is blocked move after move after a hand-over's goto (its
        # depth-first stack can then lead through a wall) gives up rather than turn on the
        # spot; never before one, so a team of one is the single robot, move for move
        self._blocked = self._blocked + 1 if act.kind == "backtrack" and dist < 0.2 else 0
        target = self.est + act.distance * np.array([math.cos(act.heading), math.sin(act.heading)])
        kind = {"explore": "explore", "goto": "handover"}.get(act.kind, "back")
        return Move(
            kind,
            act.from_node,
            act.candidate,
            target,
            act.target,
            dist,
            float(motion.time_s) + self.scan_time,
        )

    def travel(self, move, fraction: float = 1.0):
        self.moves += 1


BLOCKED_MOVES = 4  # back moves in a row under 0.2 m each: the robot stops


def _inside_rings(pts, cs, rings) -> np.ndarray:
    """Per point (T, 2): inside one of the seen rings (centres (P, 2), radii (P, bins) m, per
    10 degree map-frame bin as ``topomap.seen_ring``)."""
    rel = np.asarray(pts, dtype=float)[:, None, :] - np.asarray(cs)[None, :, :]  # (T, P, 2)
    nb = rings.shape[1]
    b = np.floor(np.arctan2(rel[..., 1], rel[..., 0]) % (2 * math.pi) * nb / (2 * math.pi))
    b = np.clip(b.astype(int), 0, nb - 1)
    r = np.take_along_axis(np.broadcast_to(rings, (len(rel),) + rings.shape), b[..., None], 2)
    return (np.hypot(rel[..., 0], rel[..., 1]) <= r[..., 0]).any(axis=1)


def free_area(world):
    """Where the robots may go less the obstacles' footprints (shapely)."""
    import shapely

    fa = getattr(world, "free_area", None)
    if fa is not None:
        return fa
    region = world.region
    obs = [o.footprint for o in getattr(world, "obstacles", []) if o.footprint is not None]
    return region.difference(shapely.union_all(obs)) if obs else region


def explore(
    world,
    starts=None,
    robots: int | None = None,
    seed: int = 0,
    config=None,
    out=None,
    progress=None,
    strategy="coverage",
    faults=None,
    scan_time: float | None = None,
    coverage_radius: float | None = None,
):
    """Multi-robot exploration with the real explorer and simulator; ``ExploreResult``-like.

    ``starts``: one (x, y[, alpha]) per robot (None: the world's default start, the single
    robot's; ``robots`` more than given: the world's own starts, then spread over the ground
    reachable from the first, ``team.starts``). Returns a ``TeamResult`` (paths, estimated paths,
    merged map, metrics with ``coverage_m2``, ``true_coverage_m2``, ``time_s``, ``places``, ...).
    """
    from pathlib import Path

    from bubble_explore.config import ExploreConfig
    from bubble_explore.explorer import check_start
    from bubble_explore.explorer import resolve_world as ex_resolve
    from bubble_explore.team.api import TeamResult
    from bubble_explore.team.mapping import merge_maps
    from bubble_explore.team.robot import RobotParams
    from bubble_explore.team.simulation import simulate
    from bubble_explore.topomap import descriptor_distance

    config = config or ExploreConfig()
    w = ex_resolve(world, config, seed)
    arr = np.asarray(starts if starts is not None else [], dtype=float)
    starts = [] if arr.size == 0 else [list(s) for s in np.atleast_2d(arr)]
    robots = len(starts) if robots is None else int(robots)
    if robots < 1:
        raise ValueError(f"robots: expected >= 1, got {robots}")
    if not starts:
        starts = [list(w.default_start())]  # the single robot's start
    starts[0] = list(check_start(w, starts[0]))  # the others are spread from it
    if len(starts) < robots:  # the world's own starts, then spread over the reachable ground
        from bubble_explore.team.starts import spread_starts

        pool = [s for s in (getattr(w, "starts", []) or [])[len(starts) :] if w.is_free(s[0], s[1])]
        starts += [list(p) for p in pool[: robots - len(starts)]]
        if len(starts) < robots:
            more = spread_starts(w, robots - len(starts) + 1, starts[0], config)[1:]
            starts += [list(p) for p in more]
    starts = [check_start(w, s) for s in starts[:robots]]
    w.free_area = free_area(w) if not hasattr(w, "free_area") else w.free_area
    # The team's coverage disks: by default one move's length around every place heard of.
    disks = coverage_radius is not None  # given (open ground of a known reach): they prune
    if coverage_radius is None:
        coverage_radius = float(config.explorer.step_m)
    if not coverage_radius > 0:
        raise ValueError(f"coverage_radius: expected > 0 m, got {coverage_radius}")
    scan_time = float(config.robot.scan_time_s if scan_time is None else scan_time)
    params = RobotParams(scan_time=scan_time, coverage_radius=float(coverage_radius))
    # robot 0 has the single robot's seed: a team of one is the single run, move for move
    seeds = [int(seed) + 7919 * i for i in range(robots)]

    # our team rules (the coverage strategy on the ground itself, a teammate to wait for):
    # back onto a place before a blocked way on (``Backtrack.recentre``); the thesis' strategy
    # and a team of one keep the single robot's explorer as it is
    team_rules = strategy == "coverage" and not disks and robots > 1

    def factory(i, s, _sd):
        bot = ExplorerRobot(i, w, s, config, seeds[i], scan_time=scan_time)
        bot.divide = not disks  # with the coverage disks the strategy divides the work
        bot.ex.backtrack.recentring = team_rules
        return bot

    if strategy == "coverage" and not disks:
        # The explorers hear each other's seen rings (ExplorerRobot.hear_rings) and prune what
        # the team has seen by the ground itself; the strategy's disks around heard positions
        # would also drop doors beside a teammate's corridor, so they rank only (claims,
        # regions), unless the caller gave their radius (open ground, e.g. the p2at_met set).
        from bubble_explore.team.strategies import CoverageStrategy

        strategy = CoverageStrategy(min_novelty=0.0)
    run = simulate(w, starts, strategy, params, faults, seed=seed, robot_factory=factory)
    bots = [rec.robot for rec in run.records]
    metrics = team_metrics(run)
    metrics.update(
        coverage_m2=metrics["area_m2"],
        time_s=metrics["mission_time_s"],
        places=int(sum(len(b.ex.map) for b in bots)),
        path_length_m=float(sum(b.distance for b in bots)),
        scan_time_s=scan_time,
        scans=int(sum(len(rec.scan_times) for rec in run.records)),
    )
    res = TeamResult(
        paths=[np.array(b.path_true) for b in bots],
        paths_est=[np.array(b.path_est) for b in bots],
        graph=merge_maps(
            bots,
            tau_p=config.tau_p(),
            descriptor_tol=config.map.descriptor_threshold,
            distance=descriptor_distance,
        ),
        metrics=metrics,
        run=run,
    )
    if out is not None:
        import json

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
        for b in bots:
            b.ex.map.save(out / f"robot_{b.id}")
    return res
