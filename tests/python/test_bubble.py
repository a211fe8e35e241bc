"""Bubble surfaces: construction, back-projection, rotation, bad input."""

import math

import numpy as np
import pytest
from bubble_explore import Bubble, BubbleGrid, _core


def cpet_grid():
    # The thesis' CPET3DM setup: pan 0.36 deg, tilt -30..-3 deg at 0.5 deg.
    return BubbleGrid.from_degrees(0.36, -30.0, -3.0, 0.5)


def box_ranges(grid, a=6.0, b=4.0, h=0.8):
    """Exact ranges of a box room |x|<=a, |y|<=b with the floor at z=-h, seen from the origin."""
    d = grid.directions()
    with np.errstate(divide="ignore"):
        tx = a / np.abs(d[..., 0])
        ty = b / np.abs(d[..., 1])
        tz = np.where(d[..., 2] < 0, h / np.maximum(-d[..., 2], 1e-300), np.inf)
    return np.minimum(np.minimum(tx, ty), tz)


def test_grid_matches_the_cpet3dm_setup():
    g = cpet_grid()
    assert g.shape == (55, 1000)
    assert g.pans[250] == pytest.approx(math.pi / 2)
    assert g.tilts[0] == pytest.approx(math.radians(-30))
    assert g.tilts[-1] == pytest.approx(math.radians(-3))
    d = g.directions()
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert g == BubbleGrid(1000, math.radians(-30), math.radians(-3), 55)


@pytest.mark.parametrize(
    "args, exc, word",
    [
        ((7, -0.5, 0.0, 3), ValueError, "n_pan"),
        ((8, -0.5, 0.0, 0), ValueError, "n_tilt"),
        ((8, 0.0, -0.5, 3), ValueError, "tilt_min"),
        ((8, -2.0, 0.0, 3), ValueError, "tilt_min"),
        ((8.0, -0.5, 0.0, 3), TypeError, "n_pan"),
        ((8, "a", 0.0, 3), TypeError, "tilt_min"),
        ((8, -0.5, 0.0, True), TypeError, "n_tilt"),
    ],
)
def test_grid_rejects_bad_arguments(args, exc, word):
    with pytest.raises(exc, match=word):
        BubbleGrid(*args)


def test_from_ranges_round_trips_through_points():
    g = cpet_grid()
    r = box_ranges(g)
    b = Bubble.from_ranges(r, g, pose=(1.0, 2.0, 0.5))
    assert b.ranges.shape == g.shape and b.grid == g and b.pose == (1.0, 2.0, 0.5)
    pts = b.to_points()
    assert pts.shape == (r.size, 3)
    c = Bubble.from_points(pts, g, max_range=50.0)
    np.testing.assert_allclose(c.ranges, r, rtol=0, atol=1e-12)


def test_points_to_bubble_to_points_within_half_a_cell():
    g = cpet_grid()
    rng = np.random.default_rng(3)
    n = 20000
    pan = rng.uniform(0, 2 * np.pi, n)
    tilt = rng.uniform(g.tilt_min, g.tilt_max, n)
    d = np.stack([np.cos(tilt) * np.cos(pan), np.cos(tilt) * np.sin(pan), np.sin(tilt)], 1)
    r = rng.uniform(1.0, 9.0, n)
    pts = d * r[:, None]
    b = Bubble.from_points(pts, g, max_range=10.0)
    back, cells = b.to_points(return_cells=True)
    # Each cell's range is one input point's range, and that point lies within half a cell.
    for (j, k), q in zip(cells[:500], back[:500]):
        i = np.argmin(np.abs(r - b.ranges[j, k]))
        assert abs(r[i] - b.ranges[j, k]) < 1e-12
        dp = math.remainder(pan[i] - g.pans[k], 2 * math.pi)
        assert abs(dp) <= g.pan_step / 2 + 1e-12
        assert abs(tilt[i] - g.tilts[j]) <= g.tilt_step / 2 + 1e-12
        # and the back-projected point is within half a cell (angle x range) of it
        assert np.linalg.norm(q - pts[i]) <= r[i] * math.hypot(g.pan_step, g.tilt_step) / 2 + 1e-9
    # each cell keeps the nearest return
    j_all = np.rint((tilt - g.tilt_min) / g.tilt_step).astype(int)
    k_all = np.rint(np.mod(pan, 2 * np.pi) / g.pan_step).astype(int) % g.n_pan
    ref = np.full(g.shape, np.inf)
    np.minimum.at(ref, (j_all, k_all), r)
    ref[np.isinf(ref)] = np.nan
    np.testing.assert_allclose(b.ranges, ref, rtol=0, atol=1e-12)  # same NaN cells too


def test_open_rays_mark_infinity_and_nan_elsewhere():
    g = BubbleGrid(8, -0.2, 0.2, 3)
    pts = np.array([[5.0, 0, 0], [0, 30.0, 0]])  # the second is beyond max_range
    b = Bubble.from_points(pts, g, 10.0, open_rays=np.array([[0, 1.0, 0], [1.0, 0, 0]]))
    assert b.ranges[1, 0] == 5.0
    assert np.isposinf(b.ranges[1, 2])
    assert np.isnan(b.ranges).sum() == 22
    # the mask form: masked points are the directions of rays with no return
    m = Bubble.from_points(pts, g, 10.0, open_rays=np.array([False, True]))
    np.testing.assert_array_equal(m.ranges, b.ranges)


def test_rotation_by_whole_steps_is_a_column_roll_and_composes():
    g = BubbleGrid(36, -0.4, 0.4, 5)
    rng = np.random.default_rng(0)
    r = rng.uniform(1, 5, g.shape)
    r[0, 3] = np.nan
    r[2, 7] = np.inf
    b = Bubble.from_ranges(r, g, channels={"intensity": rng.uniform(size=g.shape)})
    for s in (-40, -1, 0, 2, 36, 71):
        rot = b.rotated(s * g.pan_step)
        np.testing.assert_array_equal(rot.ranges, np.roll(r, -s, axis=1))
        np.testing.assert_array_equal(
            rot.channel("intensity"), np.roll(b.channel("intensity"), -s, axis=1)
        )
    np.testing.assert_array_equal(
        b.rotated(3 * g.pan_step).rotated(4 * g.pan_step).ranges, b.rotated(7 * g.pan_step).ranges
    )
    assert b.rotated(0.25).pose[2] == pytest.approx(0.25)


def test_fractional_rotation_interpolates_a_smooth_surface():
    g = BubbleGrid(720, -0.3, 0.3, 4)
    r = 4.0 + np.cos(g.pans)[None, :] + np.zeros(g.shape)
    b = Bubble.from_ranges(r, g)
    rot = b.rotated(0.1234)
    expect = 4.0 + np.cos(g.pans + 0.1234)[None, :]
    assert np.max(np.abs(rot.ranges - expect)) < (g.pan_step**2) / 8 + 1e-12
    np.testing.assert_allclose(b.rotated(0.1).rotated(0.0234).ranges, rot.ranges, atol=1e-4)


def test_empty_and_direct_construction():
    g = BubbleGrid(8, -0.2, 0.2, 3)
    assert np.all(np.isnan(Bubble.empty(g).ranges))
    with pytest.raises(TypeError, match="from_points"):
        Bubble(g)


def test_ranges_are_read_only():
    g = BubbleGrid(8, -0.2, 0.2, 3)
    b = Bubble.from_ranges(np.ones(g.shape), g)
    with pytest.raises(ValueError):
        b.ranges[0, 0] = 2.0


@pytest.mark.parametrize(
    "points, exc, word",
    [
        (np.zeros((0, 3)), ValueError, "points"),
        (np.ones((4, 2)), ValueError, "points"),
        (np.ones(3), ValueError, "points"),
        (np.array([[1.0, 0, 0], [np.nan, 0, 0]]), ValueError, "points"),
        (np.array([[1.0, 0, 0], [np.inf, 0, 0]]), ValueError, "points"),
        (np.ones((4, 3), dtype=complex), TypeError, "points"),
        (np.array([["a", "b", "c"]]), TypeError, "points"),
    ],
)
def test_from_points_rejects_bad_points(points, exc, word):
    g = BubbleGrid(8, -0.2, 0.2, 3)
    with pytest.raises(exc, match=word):
        Bubble.from_points(points, g, 10.0)


def test_non_finite_points_deep_in_a_large_cloud_are_named():
    g = BubbleGrid(8, -0.2, 0.2, 3)
    pts = np.ones((5000, 3))
    pts[2345, 1] = np.nan
    with pytest.raises(ValueError, match="row 2345"):
        Bubble.from_points(pts, g, 10.0)
    pts[2345, 1] = 1.0
    pts[4999, 2] = np.inf
    with pytest.raises(ValueError, match="row 4999"):
        Bubble.from_points(pts, g, 10.0)
    # a strided (non-contiguous) view reaches the core as is, takes the scalar path and agrees
    wide = np.ones((5000, 6))
    wide[:, :3] = np.random.default_rng(0).normal(size=(5000, 3))
    view = wide[:, :3]
    strided = _core._Bubble.from_points(view, g._g, 10.0, None, {})
    np.testing.assert_array_equal(
        np.asarray(strided.ranges), Bubble.from_points(np.ascontiguousarray(view), g, 10.0).ranges
    )


def test_bad_arguments_name_themselves():
    g = BubbleGrid(8, -0.2, 0.2, 3)
    pts = np.array([[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="max_range"):
        Bubble.from_points(pts, g, 0.0)
    with pytest.raises(TypeError, match="grid"):
        Bubble.from_points(pts, (8, -0.2, 0.2, 3), 10.0)
    with pytest.raises(ValueError, match="open_rays"):
        Bubble.from_points(pts, g, 10.0, open_rays=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="features"):
        Bubble.from_points(pts, g, 10.0, features={"intensity": np.ones(2)})
    with pytest.raises(ValueError, match="ranges"):
        Bubble.from_ranges(np.ones((3, 9)), g)
    with pytest.raises(ValueError, match="ranges"):
        Bubble.from_ranges(-np.ones(g.shape), g)
    with pytest.raises(TypeError, match="ranges"):
        Bubble.from_ranges(np.ones(g.shape, dtype=bool), g)
    with pytest.raises(ValueError, match="pose"):
        Bubble.from_ranges(np.ones(g.shape), g, pose=(0, 0))
    with pytest.raises(ValueError, match="channels"):
        Bubble.from_ranges(np.ones(g.shape), g, channels={"i": np.ones((3, 7))})
    with pytest.raises(ValueError, match="dalpha"):
        Bubble.from_ranges(np.ones(g.shape), g).rotated(float("nan"))


def test_resampled_is_exact_on_shared_directions_and_bilinear_between():
    g = BubbleGrid(36, -0.6, 0.4, 11)
    tilt_linear = 2.0 + 0.5 * g.tilts[:, None] + np.zeros(g.shape)
    rng = np.random.default_rng(1)
    b = Bubble.from_ranges(
        tilt_linear, g, pose=(1, 2, 3), channels={"i": rng.uniform(size=g.shape)}
    )
    same = b.resampled(g)
    np.testing.assert_array_equal(same.ranges, b.ranges)
    np.testing.assert_array_equal(same.channel("i"), b.channel("i"))
    assert same.pose == b.pose
    # twice the pans and tilts: old cells reappear exactly; a surface linear in tilt is exact
    fine = BubbleGrid(72, -0.6, 0.4, 21)
    f = b.resampled(fine)
    np.testing.assert_allclose(f.ranges[::2, ::2], b.ranges, atol=1e-12)
    np.testing.assert_allclose(f.ranges, 2.0 + 0.5 * fine.tilts[:, None] + 0 * f.ranges, atol=1e-12)
    # the midpoint in pan (across the seam too) is the mean of its neighbours
    np.testing.assert_allclose(
        f.channel("i")[::2, 1::2], 0.5 * (b.channel("i") + np.roll(b.channel("i"), -1, axis=1))
    )
    # tilts beyond the bubble's band are unknown
    wide = b.resampled(BubbleGrid(36, -1.0, 0.4, 15))
    assert np.all(np.isnan(wide.ranges[wide.grid.tilts < -0.6 - 1e-9]))
    with pytest.raises(TypeError, match="grid"):
        b.resampled(None)


@pytest.mark.parametrize("n_pan, n_tilt, n", [(1_000_000, 1, 20_003), (1000, 56, 13), (360, 91, 9)])
def test_from_points_matches_exact_rounding_on_every_kernel(n_pan, n_tilt, n):
    # Fine grids take the double-precision kernel, small clouds the scalar tail: all must agree
    # with rounding numpy's arctan2 to the grid.
    g = BubbleGrid(n_pan, -0.5, 0.5, n_tilt) if n_tilt > 1 else BubbleGrid(n_pan, 0.0, 0.0, 1)
    rng = np.random.default_rng(n)
    pan = rng.uniform(0, 2 * np.pi, n)
    tilt = rng.uniform(-0.5, 0.5, n) if n_tilt > 1 else rng.normal(0, 1e-7, n)
    d = np.stack([np.cos(tilt) * np.cos(pan), np.cos(tilt) * np.sin(pan), np.sin(tilt)], 1)
    pts = d * rng.uniform(1, 5, (n, 1))
    x, y, z = pts.T
    r = np.sqrt(x * x + y * y + z * z)
    k = np.floor(np.mod(np.arctan2(y, x), 2 * np.pi) * (n_pan / (2 * np.pi)) + 0.5).astype(int)
    step = g.tilt_step if n_tilt > 1 else g.pan_step
    t = np.arctan2(z, np.sqrt(x * x + y * y))
    j = np.floor((t - g.tilt_min) * (1.0 / step) + 0.5).astype(int)
    ok = (j >= 0) & (j < n_tilt)
    ref = np.full(g.shape, np.inf)
    np.minimum.at(ref, (j[ok], k[ok] % n_pan), r[ok])
    ref[np.isinf(ref)] = np.nan
    np.testing.assert_allclose(Bubble.from_points(pts, g, 10.0).ranges, ref, rtol=1e-15, atol=0)
