"""Bubble figures and the demo's synthetic scene."""

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from bubble_explore import Bubble, BubbleGrid, viz  # noqa: E402
from bubble_explore.cli.demo import _run_demo, room_with_ramp  # noqa: E402


def test_room_with_ramp_is_exact_geometry():
    down = np.array([[0.0, 0.0, -1.0]])
    assert room_with_ramp(down)[0] == np.float64(0.8)  # floor 0.8 m below the sensor
    t = math.radians(10)
    back = np.array([[-math.cos(t), 0.0, -math.sin(t)]])  # towards -x: floor at 0.8 / sin t
    assert math.isclose(room_with_ramp(back)[0], 0.8 / math.sin(t), rel_tol=1e-12)
    level_left = np.array([[0.0, 1.0, 0.0]])  # the +y wall 10 m away
    assert room_with_ramp(level_left)[0] == 10.0
    # forward at -5 deg: the floor would be at x = 0.8 / tan 5 deg = 9.1 m, but the 15 deg ramp
    # rising from x = 3 m meets the ray first at z = -0.8 + tan15 (x - 3)
    t = math.radians(5)
    fwd = np.array([[math.cos(t), 0.0, -math.sin(t)]])
    r = room_with_ramp(fwd)[0]
    x, z = r * math.cos(t), -r * math.sin(t)
    assert x > 3 and math.isclose(z, -0.8 + math.tan(math.radians(15)) * (x - 3), abs_tol=1e-12)


def test_plot_bubble_draws_unknown_and_open_cells():
    g = BubbleGrid(36, -0.5, 0.0, 6)
    r = np.full(g.shape, 3.0)
    r[0, 0] = np.nan
    r[1, 1] = np.inf
    b = Bubble.from_ranges(r, g, channels={"intensity": np.ones(g.shape)})
    ax = viz.plot_bubble(b, title="t")
    assert ax.get_title() == "t" and len(ax.images) == 2  # ranges + open-space overlay
    shown = ax.images[0].get_array()
    assert np.ma.is_masked(shown[0, 0]) and np.ma.is_masked(shown[1, 1])
    assert viz.plot_bubble(b, channel="intensity") is not None
    assert viz.plot_bubble_points(b) is not None
    assert viz.plot_bubble_surface(b) is not None


def test_demo_writes_a_figure_and_the_bubble(tmp_path):
    assert _run_demo(tmp_path, seed=1) == 0
    png = (tmp_path / "bubble_surface.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    b = Bubble.load(tmp_path / "bubble.npz")
    assert b.grid.shape == (56, 1000) and np.isfinite(b.ranges).mean() > 0.95
    c = Bubble.load_pcd(tmp_path / "bubble.pcd", b.grid)
    np.testing.assert_array_equal(c.ranges, b.ranges)
