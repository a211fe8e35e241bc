"""Back-tracking (3.2.2) and detours (beyond the thesis) as one class owning their state.

:class:`Backtrack` plans the global step of the depth-first exploration: the node to go back to
(``backtrack`` = ``thesis``, ``skip`` or ``nearest``), the shortest known way there, and, when the
current bubble shows that way blocked or a move bumped, a detour (a free direction toward the
target, else the first leg of a shortest way through the bubble's free space on a 0.1 m grid)
and a retry, ``detour_tries`` times per edge before the edge fails. It reads the explorer's map,
pose and depth-first stack and keeps its own state: the blocked move, the tries per edge and how
often failed driven edges were tried again.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from bubble_explore.explorer.interfaces import Action
from bubble_explore.explorer.openings import free_range, free_ranges, obstacle_profile
from bubble_explore.se2 import wrap_angle

# a free cell's links to its 8-connected neighbours ahead in the cells' order (row-major), in
# the order of those neighbours' indices, and their lengths in cells
_LINKS = ((0, 1), (1, -1), (1, 0), (1, 1))
_LINK_LEN = np.array([math.hypot(du, dv) for du, dv in _LINKS])


def _grid_csr(idx: np.ndarray, free: np.ndarray):
    """The sparse graph of the free cells of a grid (``idx``: each free cell's index in
    row-major order, -1 elsewhere), each linked to the free 8-neighbours after it, weighted by
    their distance in cells; in the canonical CSR form coo_matrix(...).tocsr() gives (columns
    ascending in each row: (u, v+1) < (u+1, v-1) < (u+1, v) < (u+1, v+1)), built without a sort."""
    from scipy.sparse import csr_matrix

    nx_, ny_ = idx.shape
    pad = np.full((nx_ + 2, ny_ + 2), -1, dtype=np.int32)
    pad[1:-1, 1:-1] = idx
    # (m x 4): each free cell's 4 links in turn (each link's free cells picked on its own view)
    nb = np.stack(
        [pad[1 + du : nx_ + 1 + du, 1 + dv : ny_ + 1 + dv][free] for du, dv in _LINKS], -1
    )
    nb = nb.ravel()
    at = np.flatnonzero(nb >= 0)
    m = int(free.sum())
    indptr = np.zeros(m + 1, dtype=np.int32)
    np.cumsum(np.bincount(at >> 2, minlength=m), out=indptr[1:])
    g = csr_matrix((m, m), dtype=np.float64)
    g.data, g.indices, g.indptr = _LINK_LEN[at & 3], nb[at], indptr
    return g


@functools.lru_cache(maxsize=16)
def _disc(cell: float, limit: float) -> tuple:
    """Offsets (du, dv) of the cells whose distance sqrt(du^2 + dv^2) * cell (as
    ndimage.distance_transform_edt(...) * cell forms it) is not above ``limit``."""
    s = 0  # the least squared cell distance whose clearance exceeds the limit
    while not math.sqrt(float(s)) * cell > limit:
        s += 1
    n = math.isqrt(s) + 1
    du, dv = np.mgrid[-n : n + 1, -n : n + 1]
    keep = du * du + dv * dv < s
    return du[keep], dv[keep]


def _near_cells(occ: np.ndarray, cell: float, limit: float) -> np.ndarray:
    """Cells of the grid whose clearance, ``ndimage.distance_transform_edt(~occ) * cell``,
    is not above ``limit``: the same mask, without the full transform."""
    if not occ.any():  # no obstacle cell: the transform's own answer
        from scipy import ndimage

        return ~(ndimage.distance_transform_edt(~occ) * cell > limit)
    du, dv = _disc(float(cell), float(limit))
    ox, oy = np.nonzero(occ)
    x = (ox[:, None] + du[None, :]).ravel()
    y = (oy[:, None] + dv[None, :]).ravel()
    nx_, ny_ = occ.shape
    k = (x >= 0) & (x < nx_) & (y >= 0) & (y < ny_)
    near = np.zeros(occ.shape, dtype=bool)
    near[x[k], y[k]] = True
    return near


class Backtrack:
    """The back-track and detour planner of one :class:`~bubble_explore.explorer.Explorer`.

    State: ``blocked`` (a back-track blocked on its way to ``target``: {"target", "goal",
    "from", "detour"}, or None), ``tries`` ("a-b" edge -> blocked back-tracks so far),
    ``reopened`` (times failed driven edges were tried again: the way home cut off) and
    ``kept`` (the complete strategy's goal on its way, or None)."""

    def __init__(self, explorer):
        self.explorer = explorer
        self.blocked: dict | None = None
        self.kept: int | None = None
        self.tries: dict = {}
        self.reopened = 0
        # back onto the current place first when its way on is blocked (:meth:`recentre`); off
        # for the single robot (its detours' new places find ground of their own: rooms:2 of
        # the tuning set 0.92 -> 0.80 of the reachable ground with it), on for team robots
        self.recentring = False

    # what it reads of the explorer
    @property
    def config(self):
        return self.explorer.config

    @property
    def map(self):
        return self.explorer.map

    @property
    def pose(self):
        return self.explorer.pose

    @property
    def current(self):
        return self.explorer.current

    @property
    def last_obs(self):
        return self.explorer._last_obs

    @property
    def stack(self) -> list:
        return self.explorer.stack

    @stack.setter
    def stack(self, value: list) -> None:
        self.explorer.stack = value

    def decide(self) -> Action | None:
        """The global step (3.2.2): the next back-track move (a retried or detoured one first),
        or None when nothing is left to go back to."""
        ex = self.config.explorer
        i = self.current
        act = self.retry_blocked()
        if act is not None:
            return act
        while True:
            goal = self.goal()
            if goal is None:
                return None
            try:
                path = self.route(i, goal)
            except Exception:
                g = self.map.graph
                near = np.hypot(*(self.map.place(goal).c - self.pose[:2])) <= 2 * ex.step_m
                if near and not (g.has_edge(i, goal) and g.edges[i, goal]["failed"]):
                    # no known way: try the straight line to it (an untraversed edge)
                    self.map.add_edge(i, goal, traversed=False)
                    path = [i, goal]
                else:  # unreachable: give that node up
                    self.kept = None
                    if goal == self.map.mother and i != goal and self.reopen_driven():
                        continue  # home is cut off only by driven edges: try them again
                    if goal in self.stack:
                        self.stack.remove(goal)
                    if goal == self.map.mother and i != goal:
                        return None
                    continue
            nxt = path[1]
            d = self.map.place(nxt).c - self.pose[:2]
            bearing, dist = float(math.atan2(d[1], d[0])), float(np.hypot(*d))
            if ex.detour_tries > 0 and not self.clear_to(bearing, dist):
                back = self.recentre(i, goal)
                if back is not None:
                    return back
                # the bubble shows the straight line blocked: detour before bumping into it
                self.blocked = {"target": int(nxt), "goal": int(goal), "from": int(i),
                                 "detour": True}  # fmt: skip
                act = self.retry_blocked()
                if act is not None:
                    return act
                continue
            return Action("backtrack", i, bearing, dist, target=int(nxt), goal=int(goal))

    def recentre(self, i: int, goal: int) -> Action | None:
        """The move back onto the current node's place when the robot stands off it (a move
        stopped short of it, e.g. on a door's frame, yet within the reach that makes it that
        node) and the straight line on is blocked: the way on is planned from the place (it
        was reached from there), not from a spot beside a wall. Straight when the bubble shows
        the way free, else a detour toward the place (:meth:`detour`, ``detour_tries`` times);
        once on it (or out of tries) not again until the next explore move (the explorer's
        ``_recenter``). None when the robot is on the place or no way toward it is free."""
        c = self.map.place(i).c - self.pose[:2]
        off = float(np.hypot(*c))
        if not self.recentring or off <= 0.5 or self.explorer._recenter == i:
            return None
        b = float(math.atan2(c[1], c[0]))
        key = f"{i}-{i}"
        if self.clear_to(b, off):
            self.explorer._recenter = i
            self.tries.pop(key, None)
            return Action("backtrack", i, b, off, target=int(i), goal=int(goal))
        self.tries[key] = self.tries.get(key, 0) + 1
        heading, length = self.detour(b, off)
        if heading is None or self.tries[key] > self.config.explorer.detour_tries:
            self.explorer._recenter = i
            self.tries.pop(key, None)
            return None
        return Action("backtrack", i, heading, length, target=int(i), goal=int(goal),
                      detour=True)  # fmt: skip

    def goal(self) -> int | None:
        i = self.current
        ex = self.config.explorer
        if self.stack and self.stack[-1] == i:
            self.stack.pop()
        if ex.strategy == "complete":
            j = self.kept_goal()
            if j is not None:
                return j
        if ex.backtrack == "nearest" or ex.strategy == "complete":
            j = self.nearest_open()
            if ex.strategy == "complete":
                self.kept = j
            if j is not None:
                if j in self.stack:
                    self.stack.remove(j)
                self.stack.append(j)
                return j
            self.stack = []
            if i == self.map.mother or not ex.return_home:
                return None
            self.stack = [self.map.mother]
            return self.map.mother
        if ex.backtrack == "skip":
            while self.stack:
                top = self.stack[-1]
                self.explorer._prune(top)
                if self.map.place(top).unexplored():
                    break
                self.stack.pop()
        if self.stack:
            return self.stack[-1]
        if i == self.map.mother or not ex.return_home:
            return None
        self.stack = [self.map.mother]
        return self.map.mother

    def kept_goal(self) -> int | None:
        """The complete strategy keeps the node it back-tracks to until it is reached or has
        no unexplored direction left: asked again at each node on the way, the nearest open
        node may be another one back the way the robot came (the robot would shuttle between
        two nodes to the move limit). None when there is none to keep."""
        k = self.kept
        self.kept = None
        if k is None or k == self.current or k not in self.map.graph:
            return None
        self.explorer._prune(k)
        if not self.map.place(k).unexplored():
            return None
        self.kept = k
        if k in self.stack:
            self.stack.remove(k)
        self.stack.append(k)
        return k

    def nearest_open(self) -> int | None:
        """The node with an unexplored direction nearest to the current one along known,
        not-failed edges (Dijkstra over edge lengths); None when none is reachable."""
        import networkx as nx

        g = self.map.graph
        usable = nx.subgraph_view(g, filter_edge=lambda a, b: not g[a][b]["failed"])
        dist = nx.single_source_dijkstra_path_length(usable, self.current, weight="length")
        for j in sorted(dist, key=lambda n: (dist[n], n)):
            if j == self.current:
                continue
            self.explorer._prune(j)
            if self.map.place(j).unexplored():
                return j
        return None

    def route(self, i: int, j: int) -> list:
        """Shortest known way i -> j over edges not known to fail, an edge never driven (a link
        predicted by pruning, 3.3.4) counting three times its length: back-tracks keep to
        driven ways unless a predicted link saves much. networkx raises when there is none."""
        import networkx as nx

        g = self.map.graph

        def cost(a, b, d):
            if d["failed"]:
                return None
            return d["length"] * (1.0 if d["traversed"] else 3.0)

        return nx.shortest_path(g, i, j, weight=cost)

    def clear_to(self, bearing: float, dist: float) -> bool:
        """Whether the current bubble shows the robot's corridor along ``bearing`` free up to
        ``dist`` (less half of tau_p: the target place itself may stand near an obstacle)."""
        obs = self.last_obs
        if obs is None or not self.config.explorer.cap_by_free_range:
            return True
        fr = free_range(obs, wrap_angle(bearing - self.pose[2]), self.config)
        return fr >= dist - 0.5 * self.map.tau_p

    def bumped_ahead(self, bearing: float, dist: float) -> bool:
        """Whether the current bubble holds a failed move's stop (complete strategy, the
        explorer's ``_apply_bumps``) and shows the straight line along ``bearing`` blocked."""
        obs = self.last_obs
        return bool(obs is not None and obs.__dict__.get("_bumped")) and not self.clear_to(
            bearing, dist
        )

    def retry_blocked(self) -> Action | None:
        """A back-track that was blocked on its way to a node: first a detour (a short move along
        the free direction of this bubble nearest to the target's bearing), then the straight
        move to the target again from where the detour ended. None when nothing is blocked, or
        when no direction is free (the edge is then given up as failed)."""
        b = self.blocked
        i = self.current
        if b is None:
            return None
        tgt = b["target"]
        if tgt not in self.map.graph or tgt == i:
            self.blocked = None
            return None
        d = self.map.place(tgt).c - self.pose[:2]
        bearing, dist = float(math.atan2(d[1], d[0])), float(np.hypot(*d))
        if not b["detour"] and self.clear_to(bearing, dist):
            return Action("backtrack", i, bearing, dist, target=int(tgt), goal=b["goal"])
        key = f"{min(b['from'], tgt)}-{max(b['from'], tgt)}"
        self.tries[key] = self.tries.get(key, 0) + 1
        if self.tries[key] > 2 * self.config.explorer.detour_tries:
            self.give_up_edge(b["from"], tgt)
            return None
        heading, length = self.detour(bearing, dist)
        if heading is None and self.bumped_ahead(bearing, dist):
            # no way round, and the straight move is where a move failed: not tried again
            self.give_up_edge(b["from"], tgt)
            return None
        if heading is None:  # no way round seen: the straight move, it may bump
            b["detour"] = False
            return Action("backtrack", i, bearing, dist, target=int(tgt), goal=b["goal"])
        return Action("backtrack", i, heading, length, target=int(tgt), goal=b["goal"],
                      detour=True)  # fmt: skip

    def detour(self, bearing: float, dist: float):
        """(map heading, length) of a detour toward the blocked target: a free direction within
        45 degrees of its bearing when a leg along it (at most ``detour_m``, the free range less
        the margin) ends clearly nearer to it, else the first straight leg (at most
        ``detour_m``) of the shortest way toward it through the current bubble's free
        space (obstacle returns, see :func:`obstacle_mask`, grown by half the robot's width
        plus ``detour_clearance_m``; a 0.1 m grid round the robot and the target, at most 4 m
        from the robot, nothing stored), to the target or to the reachable cell nearest to
        it. The leg goes to the farthest point of that way in straight sight, so it aims
        through the middle of a door rather than at its frame. (None, None) when no leg of
        ``min_step_m`` is free."""
        from scipy.sparse.csgraph import dijkstra

        ex = self.config.explorer
        obs = self.last_obs
        if obs is None:
            return None, None
        rel = wrap_angle(bearing - self.pose[2])  # target in the robot frame
        tx, ty = dist * math.cos(rel), dist * math.sin(rel)
        # first the cheap way: a free direction within 45 degrees of the target's bearing along
        # which a leg brings the robot clearly nearer to it
        pans = rel + np.radians(np.arange(-45.0, 46.0, 5.0))
        fr = free_ranges(obs, pans, self.config)
        leg = np.clip(fr - ex.margin_m, 0.0, min(ex.detour_m, dist))
        left = np.hypot(tx - leg * np.cos(pans), ty - leg * np.sin(pans))
        left = np.where(leg >= ex.min_step_m, left, np.inf)
        k = int(np.argmin(left))
        if np.isfinite(left[k]) and left[k] <= dist - 0.7 * leg[k]:
            return wrap_angle(self.pose[2] + float(pans[k])), float(leg[k])
        cell = 0.1
        # the window: the robot and the target with 1.5 m round them, at most 4 m from the robot
        lo = [max(-4.0, min(0.0, v) - 1.5) for v in (tx, ty)]
        hi = [min(4.0, max(0.0, v) + 1.5) for v in (tx, ty)]
        nx_, ny_ = (int(round((h - l_) / cell)) + 1 for l_, h in zip(lo, hi))
        i0, j0 = int(round(-lo[0] / cell)), int(round(-lo[1] / cell))
        occ = np.zeros((nx_, ny_), dtype=bool)
        dh = obstacle_profile(obs, self.config)  # along a pan, the nearest return hides the rest
        keep = np.isfinite(dh)
        ix = np.round((dh[keep] * np.cos(obs.pans[keep]) - lo[0]) / cell).astype(int)
        iy = np.round((dh[keep] * np.sin(obs.pans[keep]) - lo[1]) / cell).astype(int)
        keep = (ix >= 0) & (ix < nx_) & (iy >= 0) & (iy < ny_)
        occ[ix[keep], iy[keep]] = True
        half_w = 0.5 * self.config.robot.width_m
        # clearance > half_w + detour_clearance_m, and > half_w + 0.02 for the sight lines: by
        # stamping the discs round the obstacle cells (the cells whose distance to the nearest,
        # sqrt(s) cell as the exact Euclidean distance transform gives it, is not above it)
        free = ~_near_cells(occ, cell, half_w + ex.detour_clearance_m)
        clear_sight = ~_near_cells(occ, cell, half_w + 0.02)
        du, dv = np.arange(nx_)[:, None] - i0, np.arange(ny_)[None, :] - j0
        free |= np.hypot(du, dv) * cell <= 0.3  # the robot's spot: it stands there
        # shortest ways from the robot over the free cells (8-connected)
        idx = np.full((nx_, ny_), -1, dtype=np.int64)
        idx[free] = np.arange(int(free.sum()))
        g = _grid_csr(idx, free)
        start = int(idx[i0, j0])
        dist_c, pred = dijkstra(g, directed=False, indices=start, return_predecessors=True)
        cx, cy = np.nonzero(free)  # the free cells in index order
        reach = np.isfinite(dist_c)
        gx, gy = (tx - lo[0]) / cell, (ty - lo[1]) / cell
        dgoal = np.where(reach, np.hypot(cx - gx, cy - gy), np.inf)
        k = int(np.argmin(dgoal))
        path = []
        while k >= 0 and k != start:
            path.append(k)
            k = int(pred[k])
        sight = free | clear_sight
        # from the far end: the farthest point in straight sight, in reach; the sight lines of
        # all the points in reach sampled at once (np.linspace(0, p, q) per point: i p / (q - 1)
        # with the last sample p itself)
        legs = []
        at = np.array(path, dtype=np.int64)  # the way's cells, their offsets at once
        for px, py in zip(((cx[at] - i0) * cell).tolist(), ((cy[at] - j0) * cell).tolist()):
            d = math.hypot(px, py)
            if ex.min_step_m <= d <= ex.detour_m:
                legs.append((px, py, d, max(2, int(d / (0.5 * cell)))))
        if not legs:
            return None, None
        px, py, d, q = (np.array(v) for v in zip(*legs))
        first = np.concatenate([[0], np.cumsum(q)[:-1]])
        last = first + q - 1
        i = np.arange(int(q.sum())) - np.repeat(first, q)
        lx, ly = i * np.repeat(px / (q - 1), q), i * np.repeat(py / (q - 1), q)
        lx[last], ly[last] = px, py
        sx = np.round(lx / cell).astype(int) + i0
        sy = np.round(ly / cell).astype(int) + j0
        ok = np.flatnonzero(np.logical_and.reduceat(sight[sx, sy], first))
        if ok.size:
            k = int(ok[0])
            return wrap_angle(self.pose[2] + math.atan2(py[k], px[k])), float(d[k])
        return None, None

    def give_up_edge(self, a: int, b: int) -> None:
        """Mark the edge a-b (and the one from the current node, if any) failed: the back-track
        plans around it over other known paths."""
        g = self.map.graph
        for u in {a, self.current}:
            if u != b and g.has_edge(u, b):
                g.edges[u, b]["failed"] = True
        self.blocked = None

    def reopen_driven(self) -> bool:
        """Clear the failed mark of edges the robot has driven (they are passable; a blocked
        back-track over one was a matter of where the robot stood), at most 4 times a run, with
        their detour counts, and re-localize on the current node (its drift may be what made
        the way look blocked); True when any was cleared."""
        if self.reopened >= 4:
            return False
        g = self.map.graph
        edges = [(a, b) for a, b, d in g.edges(data=True) if d["failed"] and d["traversed"]]
        if not edges:
            return False
        self.reopened += 1
        # and trust the map over the drifted estimate: the robot stands at its node (3.2.2)
        self.pose[:2] = self.map.place(self.current).c
        for a, b in edges:
            g.edges[a, b]["failed"] = False
            self.tries.pop(f"{min(a, b)}-{max(a, b)}", None)
        return True

    def after_move(self, act: Action, node: int, ok: bool) -> None:
        """Bookkeeping of a back-track move: arrived, blocked (detour then retry, at most
        ``detour_tries`` times per edge), or blocked for good (edge failed: plan around it)."""
        b = self.blocked
        tgt = act.target
        if node == tgt:
            self.blocked = None
            return
        if act.detour:  # the detour is done (or stopped): next, the straight move again
            if b is not None:
                b["detour"] = False
            return
        if ok:
            return
        frm = b["from"] if b is not None and b["target"] == tgt else act.from_node
        key = f"{min(frm, tgt)}-{max(frm, tgt)}"
        self.tries[key] = self.tries.get(key, 0) + 1
        if self.tries[key] > self.config.explorer.detour_tries:
            self.give_up_edge(frm, tgt)
            return
        self.blocked = {"target": int(tgt), "goal": act.goal, "from": int(frm), "detour": True}
