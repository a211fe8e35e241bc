"""Laser scans for turn-and-scan bubbles, ROS-free: :class:`Scan` (a scan in metres with the
exploration conventions), :func:`omnidirectional_from_scans` (the all-round ranges the thesis
built with its 240 degree laser: a scan, a turn in place by pi, a second scan) and
:func:`half_turn_from_overlap` (that turn measured by the laser itself). The backend that
drives the explorer's moves with them is ``bubble_explore.explorer.backends.turnscan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _jump(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether neighbouring beams ``a``, ``b`` lie on different surfaces (a range jump of more
    than 5 cm plus 3 %, or a non-finite one): no interpolation across them."""
    with np.errstate(invalid="ignore"):
        return ~(np.isfinite(a) & np.isfinite(b) & (np.abs(a - b) <= 0.05 + 0.03 * np.fmin(a, b)))


def _sample(ranges: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``ranges`` at fractional beam indices ``f`` (0 <= f <= n - 1): linear between neighbours
    on one surface, the nearest beam across a jump (no phantom points between two surfaces)."""
    n = ranges.size
    i0 = np.clip(np.floor(f).astype(int), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = f - i0
    a, b = ranges[i0], ranges[i1]
    near = np.where(w < 0.5, a, b)
    with np.errstate(invalid="ignore"):
        lin = a + w * (b - a)
    exact = np.abs(w) < 1e-9
    return np.where(exact, a, np.where(_jump(a, b), near, lin))


def half_turn_from_overlap(
    first: np.ndarray,
    second: np.ndarray,
    angle_min: float,
    increment: float,
    turn: float = math.pi,
    window: float = math.radians(12.0),
    min_beams: int = 40,
) -> float | None:
    """The turn in place between two scans from the sectors both see (a 240 degree laser turned
    by pi sees two 60 degree sectors twice): the rotation within ``window`` of odometry's
    ``turn`` that lays the second scan's ranges best onto the first's (a truncated absolute
    range difference, searched in steps of an eighth of a beam, refined by a parabola through
    the best three). Odometry's turn is off by the tracks' slip, and a bubble built with it has
    its rear part rotated by that error. The sensor is taken to turn about itself (an offset
    of o metres biases the estimate by about o / range). None when the overlap holds fewer
    than ``min_beams`` comparable beams or no distinct minimum (a featureless view)."""
    first = np.asarray(first, dtype=float).reshape(-1)
    second = np.asarray(second, dtype=float).reshape(-1)
    n = first.size
    if second.size != n:
        raise ValueError(f"second must have the shape of first {first.shape}, got {second.shape}")
    if not (increment > 0 and window > 0):
        raise ValueError(f"increment and window must be > 0, got {increment}, {window}")
    bearing = angle_min + increment * np.arange(n)  # the second's beams, in its own frame

    def misfit(taus):
        rel = (bearing[None, :] + taus[:, None] + math.pi) % (2.0 * math.pi) - math.pi
        f = (rel - angle_min) / increment  # where the first scan saw the same bearing
        inside = (f >= 0.0) & (f <= n - 1)
        with np.errstate(invalid="ignore"):
            d = np.abs(_sample(first, np.clip(f, 0.0, n - 1.0)) - second[None, :])
        ok = inside & np.isfinite(d)
        count = ok.sum(axis=1)
        cost = np.where(ok, np.minimum(d, 0.1), 0.0).sum(axis=1) / np.maximum(count, 1)
        return np.where(count < min_beams, np.inf, cost)

    k = int(math.ceil(window / increment))
    coarse = turn + np.arange(-k, k + 1) * increment  # a beam apart, then an eighth of one
    cost = misfit(coarse)
    j = int(np.argmin(cost))
    finite = cost[np.isfinite(cost)]
    # distinct: the best clearly under the typical misfit (ranges noise ~1 %: a few mm)
    if not np.isfinite(cost[j]) or np.median(finite) - cost[j] < 0.005:
        return None
    step = increment / 8.0
    taus = coarse[j] + np.arange(-8, 9) * step
    cost = misfit(taus)
    j = int(np.argmin(cost))
    best = float(taus[j])
    if 0 < j < taus.size - 1 and np.all(np.isfinite(cost[j - 1 : j + 2])):
        c0, c1, c2 = cost[j - 1 : j + 2]
        den = c0 - 2.0 * c1 + c2
        if den > 0:
            best += 0.5 * (c0 - c2) / den * step
    return best


def omnidirectional_from_scans(
    first: np.ndarray,
    second: np.ndarray,
    angle_min: float,
    increment: float,
    turn: float = math.pi,
    n_pan: int = 1024,
) -> np.ndarray:
    """(n_pan,) ranges at pans k 2 pi / n_pan (CCW from the forward axis at the first scan) from
    two scans with the same geometry, the second taken after turning in place by ``turn``.

    A pan comes from the first scan where it lies in its field of view, else from the second,
    sampled at the pan's bearing ``pan - turn`` (between two beams on one surface linearly, the
    nearest across a range jump); pans neither covers are NaN. Ranges keep their conventions
    (+inf open, NaN no measurement). With the URG-04LX (increment 2 pi / 1024) and a turn of
    pi this is ``sim.Hokuyo.omnidirectional_ranges``.
    """
    first = np.asarray(first, dtype=float).reshape(-1)
    second = np.asarray(second, dtype=float).reshape(-1)
    if first.shape != second.shape:
        raise ValueError(f"second must have the shape of first {first.shape}, got {second.shape}")
    if not increment > 0:
        raise ValueError(f"increment must be > 0, got {increment}")
    n = first.size
    pans = np.arange(n_pan) * (2.0 * math.pi / n_pan)
    rel = (pans + math.pi) % (2.0 * math.pi) - math.pi
    i1 = np.rint((rel - angle_min) / increment).astype(int)
    rel2 = (pans - turn + math.pi) % (2.0 * math.pi) - math.pi
    f2 = (rel2 - angle_min) / increment
    f2 = np.where(np.abs(f2 - np.rint(f2)) < 1e-6, np.rint(f2), f2)  # on a beam: that beam
    out = np.full(n_pan, np.nan)
    in1 = (i1 >= 0) & (i1 < n)
    out[in1] = first[i1[in1]]
    in2 = ~in1 & (f2 > -0.5) & (f2 < n - 0.5)
    out[in2] = _sample(second, np.clip(f2[in2], 0.0, n - 1.0))
    return out


@dataclass
class Scan:
    """A laser scan in metres with the exploration conventions (+inf open, NaN error)."""

    ranges: np.ndarray
    angle_min: float
    increment: float
    stamp: float  # host monotonic time it was taken (the sensor's timestamp, see SensorClock)
