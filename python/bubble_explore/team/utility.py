"""Multi-robot utility of a candidate direction (thesis eq. 4.1) and the spatial index behind it.

Eq. 4.1 for robot i and candidate segment A with potential new place q:

    phi_i(A) = (nu(A) * rho(b*) + sum_j delta_j(q, now)^2) * prod_{j != i, t' < t} delta_j(q, t')^2

The product over every previous position of every other robot under- or overflows a double after a
few hundred factors, so it is computed as a sum of logarithms with distances floored at ``floor``:

    log phi = log(nu rho + sum_j d_j^2) + 2 * sum_{j, t'} log max(delta_j(q, t'), floor)

The logarithm is monotone, so ranking by log phi is ranking by phi wherever phi is representable.

The sum of logs over n previous positions is O(n) when done directly. ``PositionIndex`` keeps the
positions in a grid hash and, per cell, the multipole coefficients of the 2D logarithmic potential
(log|z| is harmonic off the source): for a cell with centre z_c holding points z_k (d_k = z_k - z_c,
a_m = sum_k d_k^m),

    sum_k log|z - z_k| = n log|w| - Re sum_{m=1}^{p} a_m / (m w^m) + E,   w = z - z_c,
    |E| <= n alpha^(p+1) / ((p+1) (1 - alpha)),   alpha = r_c / |w| (r_c: the cell's largest |d_k|).

A cell is used through its expansion only when alpha <= ``theta`` and |w| - r_c >= floor (so no
point in it is clamped); other cells are summed exactly from their points. The query returns the
sum and the bound on |E|, so a caller can tell when two candidates are within approximation error.
The cost of a query is O(cells * p + points in near cells), independent of how many positions lie
far away; cells are updated in O(p) per added position (cached per cell).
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


class PositionIndex:
    """Previous positions in a grid hash with per-cell multipole expansions of sum log distance.

    Parameters
    ----------
    cell : float
        Grid cell size in metres.
    order : int
        Number of multipole terms p kept per cell.
    theta : float
        Largest r_c / |w| at which a cell is summed through its expansion (0 < theta < 1).
    floor : float
        Distances below this are clamped to it (metres).
    """

    def __init__(self, cell: float = 10.0, order: int = 10, theta: float = 0.5, floor: float = 0.5):
        if not cell > 0:
            raise ValueError(f"cell must be > 0, got {cell}")
        if int(order) < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        if not 0 < theta < 1:
            raise ValueError(f"theta must be in (0, 1), got {theta}")
        if not floor > 0:
            raise ValueError(f"floor must be > 0, got {floor}")
        self.cell = float(cell)
        self.order = int(order)
        self.theta = float(theta)
        self.floor = float(floor)
        self._slot: dict[tuple[int, int], int] = {}
        self._keys: list[tuple[int, int]] = []
        self._pts: list[list[tuple[float, float]]] = []
        self._pts_cache: list[np.ndarray | None] = []
        cap = 16
        self._center = np.zeros(cap, dtype=complex)
        self._count = np.zeros(cap)
        self._radius = np.zeros(cap)
        self._coef = np.zeros((cap, self.order), dtype=complex)
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def __repr__(self) -> str:
        return f"PositionIndex(n={self._n}, cells={len(self._keys)}, cell={self.cell})"

    def _grow(self):
        cap = 2 * len(self._count)
        self._center = np.resize(self._center, cap)
        self._count = np.concatenate([self._count, np.zeros(cap - len(self._count))])
        self._radius = np.concatenate([self._radius, np.zeros(cap - len(self._radius))])
        coef = np.zeros((cap, self.order), dtype=complex)
        coef[: len(self._coef)] = self._coef
        self._coef = coef

    def add(self, points) -> None:
        """Add one position (2,) or several (n, 2), in metres."""
        for x, y in _as_points(points, "points"):
            key = (math.floor(x / self.cell), math.floor(y / self.cell))
            s = self._slot.get(key)
            if s is None:
                s = len(self._keys)
                if s == len(self._count):
                    self._grow()
                self._slot[key] = s
                self._keys.append(key)
                self._pts.append([])
                self._pts_cache.append(None)
                self._center[s] = complex((key[0] + 0.5) * self.cell, (key[1] + 0.5) * self.cell)
            d = complex(x, y) - self._center[s]
            self._count[s] += 1
            self._radius[s] = max(self._radius[s], abs(d))
            if self.order:
                self._coef[s] += d ** np.arange(1, self.order + 1)
            self._pts[s].append((x, y))
            self._pts_cache[s] = None
            self._n += 1

    def points(self) -> np.ndarray:
        """All positions, (n, 2), grouped by cell."""
        if not self._pts:
            return np.zeros((0, 2))
        return np.concatenate([self._cell_points(s) for s in range(len(self._keys))])

    def _cell_points(self, s: int) -> np.ndarray:
        arr = self._pts_cache[s]
        if arr is None:
            arr = np.asarray(self._pts[s], dtype=float)
            self._pts_cache[s] = arr
        return arr

    def log_distance_sum(self, queries) -> tuple[np.ndarray, np.ndarray]:
        """sum_k log max(|q - p_k|, floor) for each query q, and a bound on its absolute error.

        Returns ``(values, bounds)``, both shape (m,). Exact (bound 0) when no cell qualifies for
        its expansion.
        """
        q = _as_points(queries, "queries")
        m = len(q)
        vals = np.zeros(m)
        bounds = np.zeros(m)
        nc = len(self._keys)
        if nc == 0:
            return vals, bounds
        center = self._center[:nc]
        count = self._count[:nc]
        radius = self._radius[:nc]
        coef = self._coef[:nc]
        inv_m = 1.0 / np.arange(1, self.order + 1)
        for i in range(m):
            z = complex(q[i, 0], q[i, 1])
            w = z - center
            aw = np.abs(w)
            far = (radius <= self.theta * aw) & (aw - radius >= self.floor)
            if np.any(far):
                wf = w[far]
                val = float(np.sum(count[far] * np.log(aw[far])))
                if self.order:
                    # sum_m a_m / (m w^m), Horner-free: powers of 1/w for every far cell at once.
                    inv_w = 1.0 / wf
                    pw = inv_w[:, None] ** np.arange(1, self.order + 1)
                    val -= float(np.sum((coef[far] * pw * inv_m).real))
                alpha = radius[far] / aw[far]
                bounds[i] = float(
                    np.sum(
                        count[far] * alpha ** (self.order + 1) / ((self.order + 1) * (1 - alpha))
                    )
                )
                vals[i] = val
            near = np.flatnonzero(~far)
            if len(near):
                pts = (
                    self._cell_points(int(near[0]))
                    if len(near) == 1
                    else np.concatenate([self._cell_points(int(s)) for s in near])
                )
                d = np.hypot(pts[:, 0] - q[i, 0], pts[:, 1] - q[i, 1])
                vals[i] += float(np.sum(np.log(np.maximum(d, self.floor))))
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
        """For each query, whether some stored position lies within ``radius`` (grid hash)."""
        q = _as_points(queries, "queries")
        out = np.zeros(len(q), dtype=bool)
        if self._n == 0:
            return out
        reach = int(math.ceil(radius / self.cell))
        r2 = radius * radius
        for i, (x, y) in enumerate(q):
            cx, cy = math.floor(x / self.cell), math.floor(y / self.cell)
            for dx in range(-reach, reach + 1):
                for dy in range(-reach, reach + 1):
                    s = self._slot.get((cx + dx, cy + dy))
                    if s is None:
                        continue
                    pts = self._cell_points(s)
                    if np.any((pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2 <= r2):
                        out[i] = True
                        break
                if out[i]:
                    break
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
