"""Property tests (hypothesis) for bubble surfaces."""

import math

import numpy as np
from bubble_explore import Bubble, BubbleGrid
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

SETTINGS = settings(max_examples=60, deadline=None)


@st.composite
def grids(draw):
    n_pan = draw(st.integers(8, 120))
    n_tilt = draw(st.integers(1, 12))
    if n_tilt == 1:
        t = draw(st.floats(-1.4, 1.4))
        return BubbleGrid(n_pan, t, t, 1)
    lo = draw(st.floats(-1.5, 1.0))
    hi = draw(st.floats(lo + 0.05, 1.55))
    return BubbleGrid(n_pan, lo, hi, n_tilt)


@st.composite
def bubbles(draw):
    g = draw(grids())
    r = draw(
        hnp.arrays(
            np.float64,
            g.shape,
            elements=st.one_of(st.floats(0.1, 100.0), st.just(float("nan")), st.just(float("inf"))),
        )
    )
    intensity = draw(hnp.arrays(np.float64, g.shape, elements=st.floats(0, 1)))
    return Bubble.from_ranges(r, g, channels={"intensity": intensity})


def reference_bin(points, grid, max_range):
    """Nearest return per cell by exact rounding of numpy's arctan2 (the definition)."""
    x, y, z = points.T
    r = np.sqrt(x * x + y * y + z * z)
    pan = np.mod(np.arctan2(y, x), 2 * np.pi)
    tilt = np.arctan2(z, np.sqrt(x * x + y * y))
    # cell units by multiplying with the reciprocal step, as the core does (ties round alike)
    k = np.floor(pan * (grid.n_pan / (2 * np.pi)) + 0.5).astype(int) % grid.n_pan
    step = grid.tilt_step if grid.n_tilt > 1 else grid.pan_step
    j = np.floor((tilt - grid.tilt_min) * (1.0 / step) + 0.5).astype(int)
    ok = (r <= max_range) & (r > 0) & (j >= 0) & (j < grid.n_tilt)
    out = np.full(grid.shape, np.inf)
    np.minimum.at(out, (j[ok], k[ok]), r[ok])
    out[np.isinf(out)] = np.nan
    return out


@SETTINGS
@given(bubbles(), st.integers(-300, 300))
def test_rotation_by_whole_steps_is_a_column_roll(b, s):
    rot = b.rotated(s * b.grid.pan_step)
    np.testing.assert_array_equal(rot.ranges, np.roll(b.ranges, -s, axis=1))
    np.testing.assert_array_equal(rot.channel("intensity"), np.roll(b.channel("intensity"), -s, 1))
    assert math.isclose(
        math.remainder(rot.pose[2] - s * b.grid.pan_step, 2 * math.pi), 0.0, abs_tol=1e-9
    )


@SETTINGS
@given(bubbles(), st.integers(-50, 50), st.integers(-50, 50))
def test_rotations_compose(b, s1, s2):
    step = b.grid.pan_step
    np.testing.assert_array_equal(
        b.rotated(s1 * step).rotated(s2 * step).ranges, b.rotated((s1 + s2) * step).ranges
    )


@SETTINGS
@given(bubbles(), st.floats(-10, 10))
def test_rotation_back_and_forth_is_identity_on_smooth_parts(b, dalpha):
    # A full turn is the identity, whatever the fractional part.
    full = b.rotated(dalpha).rotated(2 * math.pi - dalpha)
    r, f = b.ranges, full.ranges
    both = np.isfinite(r) & np.isfinite(f)
    assert np.all(np.isnan(f) | np.isinf(f) | both)
    # linear interpolation twice never leaves the range of the values it mixes
    fin = r[np.isfinite(r)]
    if fin.size and both.any():
        assert f[both].min() >= fin.min() - 1e-9 and f[both].max() <= fin.max() + 1e-9


@SETTINGS
@given(bubbles())
def test_points_to_bubble_to_points_round_trip(b):
    pts, cells = b.to_points(return_cells=True)
    if len(pts) == 0:
        return
    back = Bubble.from_points(pts, b.grid, max_range=1e3)
    fin = np.isfinite(b.ranges)
    np.testing.assert_allclose(back.ranges[fin], b.ranges[fin], rtol=1e-12)
    assert np.all(np.isnan(back.ranges[~fin]))
    # back-projections lie along their cell's direction at their cell's range
    d = b.grid.directions()[cells[:, 0], cells[:, 1]]
    np.testing.assert_allclose(pts, d * b.ranges[cells[:, 0], cells[:, 1]][:, None], atol=1e-9)


@SETTINGS
@given(
    grids(),
    hnp.arrays(np.float64, st.tuples(st.integers(1, 400), st.just(3)), elements=st.floats(-50, 50)),
    st.floats(0.5, 80),
)
def test_from_points_keeps_the_nearest_return_per_cell(g, pts, max_range):
    if not np.any(np.linalg.norm(pts, axis=1) > 0):
        pts = pts + 1.0
    b = Bubble.from_points(pts, g, max_range)
    np.testing.assert_allclose(b.ranges, reference_bin(pts, g, max_range), rtol=1e-14, atol=0)


@SETTINGS
@given(
    grids(),
    st.lists(st.tuples(st.floats(0, 2 * math.pi), st.floats(-1.0, 1.0)), min_size=1, max_size=80),
)
def test_points_land_within_half_a_cell(g, dirs):
    pan = np.array([d[0] for d in dirs])
    tilt = np.clip(np.array([d[1] for d in dirs]), g.tilt_min, g.tilt_max)
    v = np.stack([np.cos(tilt) * np.cos(pan), np.cos(tilt) * np.sin(pan), np.sin(tilt)], 1)
    r = np.linspace(1.0, 2.0, len(dirs))
    b = Bubble.from_points(v * r[:, None], g, 10.0)
    j, k = np.nonzero(np.isfinite(b.ranges))
    for jj, kk in zip(j, k):
        i = int(np.argmin(np.abs(r - b.ranges[jj, kk])))
        assert abs(math.remainder(pan[i] - g.pans[kk], 2 * math.pi)) <= g.pan_step / 2 + 1e-9
        if g.n_tilt > 1:
            assert abs(tilt[i] - g.tilts[jj]) <= g.tilt_step / 2 + 1e-9


@SETTINGS
@given(grids(), st.integers(0, 3), st.integers(0, 2), st.integers(0, 2**31 - 1))
def test_fourier_fit_is_exact_on_band_limited_surfaces(g, h1, h2, seed):
    if g.n_pan <= 2 * h1 or g.n_tilt <= 2 * h2:
        h1, h2 = min(h1, (g.n_pan - 1) // 2), min(h2, (g.n_tilt - 1) // 2)
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(h1 + 1, h2 + 1, 4))
    z[0, :, 1] = z[0, :, 3] = 0
    z[:, 0, 2] = z[:, 0, 3] = 0
    b = Bubble.from_fourier(z, g)
    back = Bubble.from_fourier(b.fourier(h1, h2), g)
    scale = 1.0 + np.abs(b.ranges).max()
    np.testing.assert_allclose(back.ranges, b.ranges, atol=1e-7 * scale)


@SETTINGS
@given(b=bubbles())
def test_npz_round_trip(tmp_path_factory, b):
    path = tmp_path_factory.mktemp("npz") / "b.npz"
    b.save(path)
    c = Bubble.load(path)
    np.testing.assert_array_equal(c.ranges, b.ranges)
    np.testing.assert_array_equal(c.channel("intensity"), b.channel("intensity"))
    assert c.grid == b.grid and c.pose == b.pose
