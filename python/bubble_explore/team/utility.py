"""Multi-robot utility of a candidate direction (thesis eq. 4.1) and the spatial index behind it.

Eq. 4.1 for robot i and candidate segment A with potential new place q:

    phi_i(A) = (nu(A) * rho(b*) + sum_j delta_j(q, now)^2) * prod_{j != i, t' < t} delta_j(q, t')^2

The product over every previous position of every other robot under- or overflows a double after a
few hundred factors, so it is computed as a sum of logarithms with distances floored at ``floor``:

    log phi = log(nu rho + sum_j d_j^2) + 2 * sum_{j, t'} log max(delta_j(q, t'), floor)

The logarithm is monotone, so ranking by log phi is ranking by phi wherever phi is representable.

The sum of logs over n previous positions is O(n) when done directly. ``PositionIndex`` keeps
the positions in a hierarchy of grids and, per cell, the multipole moments of the 2D logarithmic
potential (log|z| is harmonic off the source): for a cell with centre z_c holding points z_k
(d_k = z_k - z_c, a_m = sum_k d_k^m),

    sum_k log|z - z_k| = n log|w| - Re sum_{m=1}^{p} a_m / (m w^m) + E,   w = z - z_c,
    |E| <= n alpha^(p+1) / ((p+1) (1 - alpha)),   alpha = r_c / |w| (r_c: the cell's largest |d_k|).

A cell is used through its expansion only when alpha <= ``theta`` and |w| - r_c >= floor (so no
point in it is clamped), a cell wholly within ``floor`` adds count * log(floor) exactly, and other
cells are opened at the next finer level; only points in the finest cells next to the query are
summed one by one. The query returns the sum and the bound on |E| (the sum of the per-cell bounds),
so a caller can tell when two candidates are within approximation error. A position is added in
O(levels * p) (moments cached per cell); a query costs O(levels * opened cells * p), not O(n).
"""

from __future__ import annotations

import math

import numpy as np


def _as_points(points, name: str) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2) or (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


class _Level:
    """One grid of the hierarchy: per cell its centre, count, radius and multipole moments."""

    def __init__(self, cell: float, order: int):
        self.cell = cell
        self.order = order
        self.slot: dict[tuple[int, int], int] = {}
        self.keys: list[tuple[int, int]] = []
        self.children: list[list[int]] = []  # slots of the next finer level inside each cell
        self._child_cache: list[np.ndarray | None] = []
        cap = 16
        self.center = np.zeros(cap, dtype=complex)
        self.count = np.zeros(cap)
        self.radius = np.zeros(cap)
        self.coef = np.zeros((cap, order), dtype=complex)

    def _grow(self):
        cap = 2 * len(self.count)
        self.center = np.concatenate([self.center, np.zeros(cap - len(self.center), complex)])
        self.count = np.concatenate([self.count, np.zeros(cap - len(self.count))])
        self.radius = np.concatenate([self.radius, np.zeros(cap - len(self.radius))])
        coef = np.zeros((cap, self.order), dtype=complex)
        coef[: len(self.coef)] = self.coef
        self.coef = coef

    def add(self, key, z: complex) -> tuple[int, bool]:
        s = self.slot.get(key)
        new = s is None
        if new:
            s = len(self.keys)
            if s == len(self.count):
                self._grow()
            self.slot[key] = s
            self.keys.append(key)
            self.children.append([])
            self._child_cache.append(None)
            self.center[s] = complex((key[0] + 0.5) * self.cell, (key[1] + 0.5) * self.cell)
        d = z - self.center[s]
        self.count[s] += 1
        self.radius[s] = max(self.radius[s], abs(d))
        if self.order:
            self.coef[s] += d ** np.arange(1, self.order + 1)
        return s, new

    def add_child(self, s: int, child: int):
        self.children[s].append(child)
        self._child_cache[s] = None

    def child_array(self, s: int) -> np.ndarray:
        arr = self._child_cache[s]
        if arr is None:
            arr = np.asarray(self.children[s], dtype=np.int64)
            self._child_cache[s] = arr
        return arr


class PositionIndex:
    """Previous positions in a hierarchy of grids with per-cell multipole expansions.

    Parameters
    ----------
    cell : float
        Size of the coarsest cells (metres); each finer level divides it by ``branch`` down to
        ``min_cell``.
    order : int
        Number of multipole terms p kept per cell.
    theta : float
        Largest r_c / |w| at which a cell is summed through its expansion (0 < theta < 1).
    floor : float
        Distances below this are clamped to it (metres).

    A query walks from the coarsest level down: a cell far enough (alpha <= theta, no point within
    ``floor``) is summed through its expansion, a cell wholly within ``floor`` of the query adds
    count * log(floor) exactly, and only the remaining cells are opened at the next level; points
    are summed one by one only in the remaining finest cells (within about min_cell / theta of the
    query). The cost is O(levels * opened cells * p + points there), not O(n).
    """

    def __init__(
        self,
        cell: float = 16.0,
        order: int = 10,
        theta: float = 0.5,
        floor: float = 0.5,
        branch: int = 4,
        min_cell: float = 2.0,
    ):
        if not cell > 0:
            raise ValueError(f"cell must be > 0, got {cell}")
        if int(order) < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        if not 0 < theta < 1:
            raise ValueError(f"theta must be in (0, 1), got {theta}")
        if not floor > 0:
            raise ValueError(f"floor must be > 0, got {floor}")
        if int(branch) < 2 or not min_cell > 0:
            raise ValueError(f"branch must be >= 2 and min_cell > 0, got {branch}, {min_cell}")
        self.cell = float(cell)
        self.order = int(order)
        self.theta = float(theta)
        self.floor = float(floor)
        self.branch = int(branch)
        sizes = [self.cell]
        while sizes[-1] / self.branch >= min_cell:
            sizes.append(sizes[-1] / self.branch)
        self.levels = [_Level(c, self.order) for c in sizes]
        self._pts: list[list[tuple[float, float]]] = []  # per finest cell
        self._pts_cache: list[np.ndarray | None] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def cells(self) -> int:
        """Number of occupied cells at the coarsest level."""
        return len(self.levels[0].keys)

    def __repr__(self) -> str:
        return f"PositionIndex(n={self._n}, cells={self.cells}, levels={len(self.levels)})"

    def add(self, points) -> None:
        """Add one position (2,) or several (n, 2), in metres."""
        for x, y in _as_points(points, "points"):
            z = complex(x, y)
            parent = None
            for lev in self.levels:
                key = (math.floor(x / lev.cell), math.floor(y / lev.cell))
                s, new = lev.add(key, z)
                if new and parent is not None:
                    parent[0].add_child(parent[1], s)
                parent = (lev, s)
            if len(self._pts) <= parent[1]:
                self._pts.append([])
                self._pts_cache.append(None)
            self._pts[parent[1]].append((x, y))
            self._pts_cache[parent[1]] = None
            self._n += 1

    def _cell_points(self, s: int) -> np.ndarray:
        arr = self._pts_cache[s]
        if arr is None:
            arr = np.asarray(self._pts[s], dtype=float)
            self._pts_cache[s] = arr
        return arr

    def points(self) -> np.ndarray:
        """All positions, (n, 2), grouped by finest cell."""
        if not self._pts:
            return np.zeros((0, 2))
        return np.concatenate([self._cell_points(s) for s in range(len(self._pts))])

    def log_distance_sum(self, queries) -> tuple[np.ndarray, np.ndarray]:
        """sum_k log max(|q - p_k|, floor) for each query q, and a bound on its absolute error.

        Returns ``(values, bounds)``, both shape (m,); bound 0 where everything was exact.
        """
        q = _as_points(queries, "queries")
        m = len(q)
        vals = np.zeros(m)
        bounds = np.zeros(m)
        if self._n == 0:
            return vals, bounds
        p1 = self.order + 1
        powers = np.arange(1, self.order + 1)
        inv_m = 1.0 / powers
        log_floor = math.log(self.floor)
        qz = q[:, 0] + 1j * q[:, 1]
        n0 = len(self.levels[0].keys)
        # (query, cell) pairs still to resolve, all queries at once.
        qi = np.repeat(np.arange(m), n0)
        cand = np.tile(np.arange(n0), m)
        for depth, lev in enumerate(self.levels):
            w = qz[qi] - lev.center[cand]
            aw = np.abs(w)
            r = lev.radius[cand]
            cnt = lev.count[cand]
            far = (r <= self.theta * aw) & (aw - r >= self.floor)
            inside = aw + r <= self.floor
            if np.any(far):
                wf, af, rf, cf = w[far], aw[far], r[far], cnt[far]
                term = cf * np.log(af)
                if self.order:
                    pw = (1.0 / wf)[:, None] ** powers
                    term = term - (lev.coef[cand[far]] * pw * inv_m).real.sum(axis=1)
                alpha = rf / af
                np.add.at(vals, qi[far], term)
                np.add.at(bounds, qi[far], cf * alpha**p1 / (p1 * (1.0 - alpha)))
            if np.any(inside):
                np.add.at(vals, qi[inside], cnt[inside] * log_floor)
            rest = ~(far | inside)
            rq, rc = qi[rest], cand[rest]
            if len(rc) == 0:
                break
            if depth == len(self.levels) - 1:
                chunks = [self._cell_points(int(c)) for c in rc]
                pts = np.concatenate(chunks)
                owner = np.repeat(rq, [len(c) for c in chunks])
                d = np.hypot(pts[:, 0] - q[owner, 0], pts[:, 1] - q[owner, 1])
                np.add.at(vals, owner, np.log(np.maximum(d, self.floor)))
                break
            kids = [lev.child_array(int(c)) for c in rc]
            qi = np.repeat(rq, [len(k) for k in kids])
            cand = np.concatenate(kids)
        return vals, bounds

    def log_distance_sum_exact(self, queries) -> np.ndarray:
        """The direct O(n) sum_k log max(|q - p_k|, floor), for checking and benchmarking."""
        q = _as_points(queries, "queries")
        p = self.points()
        if len(p) == 0:
            return np.zeros(len(q))
        d = np.hypot(q[:, None, 0] - p[None, :, 0], q[:, None, 1] - p[None, :, 1])
        return np.sum(np.log(np.maximum(d, self.floor)), axis=1)

    def any_within(self, queries, radius: float) -> np.ndarray:
        """For each query, whether some stored position lies within ``radius``."""
        q = _as_points(queries, "queries")
        out = np.zeros(len(q), dtype=bool)
        if self._n == 0:
            return out
        lev = self.levels[-1]
        reach = int(math.ceil(radius / lev.cell))
        r2 = radius * radius
        for i, (x, y) in enumerate(q):
            cx, cy = math.floor(x / lev.cell), math.floor(y / lev.cell)
            for dx in range(-reach, reach + 1):
                for dy in range(-reach, reach + 1):
                    s = lev.slot.get((cx + dx, cy + dy))
                    if s is None:
                        continue
                    pts = self._cell_points(s)
                    if np.any((pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2 <= r2):
                        out[i] = True
                        break
                if out[i]:
                    break
        return out


class CoverageRaster:
    """Ground covered by disks around positions, on a growable boolean grid (``res`` metres).

    A cell counts as covered when its centre lies within the radius of a position; a query point
    is answered by its cell, so answers are exact up to res / sqrt(2) at disk edges. Adding a
    position costs O((radius / res)^2), a query O(1) per point, whatever the number of positions.
    """

    def __init__(self, radius: float, res: float = 1.0):
        if not radius > 0 or not res > 0:
            raise ValueError(f"radius and res must be > 0, got {radius}, {res}")
        self.radius = float(radius)
        self.res = float(res)
        self.origin = None  # world coordinates of cell (0, 0)'s corner
        self.grid = np.zeros((0, 0), dtype=bool)
        k = int(math.ceil(self.radius / self.res))
        ii, jj = np.mgrid[-k : k + 1, -k : k + 1]
        self._k = k
        self._di, self._dj = ii.ravel(), jj.ravel()

    def _ensure(self, lo, hi):
        pad = self.radius + 32 * self.res
        if self.origin is None:
            self.origin = np.floor((lo - pad) / self.res) * self.res
            shape = np.ceil((hi + pad - self.origin) / self.res).astype(int)
            self.grid = np.zeros((shape[0], shape[1]), dtype=bool)
            return
        top = self.origin + np.array(self.grid.shape) * self.res
        if np.all(lo - self.radius >= self.origin) and np.all(hi + self.radius < top):
            return
        new_lo = np.minimum(self.origin, np.floor((lo - pad) / self.res) * self.res)
        new_hi = np.maximum(top, hi + pad)
        shape = np.ceil((new_hi - new_lo) / self.res).astype(int)
        grid = np.zeros((shape[0], shape[1]), dtype=bool)
        off = np.round((self.origin - new_lo) / self.res).astype(int)
        grid[off[0] : off[0] + self.grid.shape[0], off[1] : off[1] + self.grid.shape[1]] = self.grid
        self.origin, self.grid = new_lo, grid

    def add(self, points) -> None:
        p = _as_points(points, "points")
        if len(p) == 0:
            return
        self._ensure(p.min(axis=0), p.max(axis=0))
        for x, y in p:
            ci = int((x - self.origin[0]) // self.res)
            cj = int((y - self.origin[1]) // self.res)
            ii, jj = ci + self._di, cj + self._dj
            cx = self.origin[0] + (ii + 0.5) * self.res
            cy = self.origin[1] + (jj + 0.5) * self.res
            ok = (cx - x) ** 2 + (cy - y) ** 2 <= self.radius**2
            self.grid[ii[ok], jj[ok]] = True

    def covered(self, points) -> np.ndarray:
        p = _as_points(points, "points")
        if self.origin is None:
            return np.zeros(len(p), dtype=bool)
        ij = np.floor((p - self.origin) / self.res).astype(int)
        ok = (ij >= 0).all(axis=1) & (ij < np.array(self.grid.shape)).all(axis=1)
        out = np.zeros(len(p), dtype=bool)
        out[ok] = self.grid[ij[ok, 0], ij[ok, 1]]
        return out


def thesis_log_utility(
    base, targets, current, previous: PositionIndex | None, floor: float = 0.5, exact=False
):
    """log phi of eq. 4.1 for candidates with base utility nu*rho and potential places ``targets``.

    ``current``: (r, 2) latest known positions of the other robots; ``previous``: the index of their
    earlier positions. Returns ``(log_phi, bound)`` where bound limits the error of the index.
    """
    base = np.asarray(base, dtype=float).reshape(-1)
    targets = _as_points(targets, "targets")
    if len(base) != len(targets):
        raise ValueError(f"base ({len(base)}) and targets ({len(targets)}) must have equal length")
    if np.any(base < 0):
        raise ValueError("base utilities must be >= 0")
    cur = (
        np.zeros((0, 2)) if current is None or len(current) == 0 else _as_points(current, "current")
    )
    d2 = ((targets[:, None, :] - cur[None, :, :]) ** 2).sum(axis=2)
    # The sum term; distances to current positions floored like the product's.
    s = base + np.maximum(d2, floor * floor).sum(axis=1) if len(cur) else base.copy()
    with np.errstate(divide="ignore"):
        log_phi = np.log(s)
    bound = np.zeros(len(base))
    if previous is not None and len(previous):
        if exact:
            lp = previous.log_distance_sum_exact(targets)
        else:
            lp, bound = previous.log_distance_sum(targets)
            bound = 2.0 * bound
        log_phi = log_phi + 2.0 * lp
    return log_phi, bound


def thesis_direct_utility(base, targets, current, previous, floor: float = 0.5) -> np.ndarray:
    """Eq. 4.1 evaluated literally (products of squared distances); overflows for long missions."""
    base = np.asarray(base, dtype=float).reshape(-1)
    targets = _as_points(targets, "targets")
    cur = (
        np.zeros((0, 2)) if current is None or len(current) == 0 else _as_points(current, "current")
    )
    prev = (
        np.zeros((0, 2))
        if previous is None or len(previous) == 0
        else _as_points(previous, "previous")
    )
    out = np.empty(len(base))
    for k in range(len(base)):
        s = float(base[k])
        for c in cur:
            s += max(float(np.sum((targets[k] - c) ** 2)), floor * floor)
        prod = 1.0
        for p in prev:
            prod *= max(float(np.hypot(*(targets[k] - p))), floor) ** 2
        out[k] = s * prod
    return out
