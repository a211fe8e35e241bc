"""Figures (matplotlib). Every function draws into ``ax`` (made when None) and returns it.

Bubble conventions: pan on the horizontal axis in degrees (counter-clockwise from forward), tilt on
the vertical axis in degrees, ascending upwards. Unknown cells (NaN) are grey; open cells (+inf,
no return within max range) are white.
"""

from __future__ import annotations

import numpy as np

__all__ = ["close", "new_figure", "plot_bubble", "plot_bubble_points", "plot_bubble_surface"]

_UNKNOWN = (0.6, 0.6, 0.6, 1.0)
_OPEN = (1.0, 1.0, 1.0, 1.0)


def _plt():
    import matplotlib.pyplot as plt  # lazily: importing bubble_explore never needs matplotlib

    return plt


def new_figure(*args, **kwargs):
    """``matplotlib.pyplot.figure`` (imported lazily)."""
    return _plt().figure(*args, **kwargs)


def close(fig) -> None:
    """Release a figure made by :func:`new_figure`."""
    _plt().close(fig)


def plot_bubble(bubble, ax=None, channel: str | None = None, cmap: str = "viridis", title=None):
    """The bubble surface as an image: ranges (or ``channel``) over pan x tilt.

    Grey = unknown (NaN), white = open (+inf). Adds a colour bar. Returns ``ax``.
    """
    plt = _plt()
    if ax is None:
        _, ax = plt.subplots(figsize=(10, 3))
    values = bubble.ranges if channel is None else bubble.channel(channel)
    grid = bubble.grid
    pans = np.degrees(grid.pans)
    tilts = np.degrees(grid.tilts)
    half_p = np.degrees(grid.pan_step) / 2
    half_t = np.degrees(grid.tilt_step) / 2 if grid.n_tilt > 1 else half_p
    extent = (pans[0] - half_p, pans[-1] + half_p, tilts[0] - half_t, tilts[-1] + half_t)
    cm = plt.get_cmap(cmap).with_extremes(bad=_UNKNOWN)
    finite = np.isfinite(values)
    shown = np.where(finite, values, np.nan)
    im = ax.imshow(
        shown, origin="lower", aspect="auto", extent=extent, cmap=cm, interpolation="nearest"
    )
    if np.isposinf(values).any():
        overlay = np.zeros(values.shape + (4,))
        overlay[np.isposinf(values)] = _OPEN
        ax.imshow(overlay, origin="lower", aspect="auto", extent=extent, interpolation="nearest")
    ax.figure.colorbar(im, ax=ax, label="range (m)" if channel is None else channel, pad=0.01)
    ax.set_xlabel("pan f1 (deg, CCW from forward)")
    ax.set_ylabel("tilt f2 (deg)")
    if title is not None:
        ax.set_title(title)
    return ax


def plot_bubble_points(bubble, ax=None, max_points: int = 20000, seed: int = 0, title=None):
    """The bubble's finite cells back-projected to 3D points (sensor frame), coloured by height."""
    plt = _plt()
    if ax is None:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
    pts = bubble.to_points()
    if len(pts) > max_points:
        pts = pts[np.random.default_rng(seed).choice(len(pts), max_points, replace=False)]
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=pts[:, 2], s=0.5, cmap="terrain")
    ax.scatter([0], [0], [0], c="red", s=30, marker="^")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if len(pts):
        span = np.ptp(pts, axis=0).max() / 2
        mid = (pts.max(axis=0) + pts.min(axis=0)) / 2
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
    if title is not None:
        ax.set_title(title)
    return ax


def plot_bubble_surface(bubble, ax=None, stride: int = 4, title=None):
    """The bubble as the deformed sphere of Appendix A: rho(f) along each direction f."""
    plt = _plt()
    if ax is None:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
    d = bubble.grid.directions()
    r = np.where(np.isfinite(bubble.ranges), bubble.ranges, np.nan)
    xyz = d * r[..., None]
    cols = np.r_[np.arange(0, bubble.grid.n_pan, stride), 0]  # close the seam at pan 0
    xyz = xyz[:, cols]
    ax.plot_surface(
        xyz[..., 0], xyz[..., 1], xyz[..., 2], cmap="viridis", linewidth=0, antialiased=False
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if title is not None:
        ax.set_title(title)
    return ax
