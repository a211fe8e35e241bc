"""Sensors: analytic ranges on flat floors and walls, tilt from terrain, noise statistics,
seeded repeatability, the Hokuyo's error codes and two-scan omnidirectional bubble."""

import numpy as np
import pytest
from bubble_explore import Bubble, BubbleGrid, sim
from bubble_explore.sim import sensors


@pytest.fixture(scope="module")
def grid():
    return BubbleGrid.from_degrees(1.0, -30.0, -3.0, 0.5)


def test_flat_floor_gives_h_over_sin_tilt(grid):
    h = 0.8
    laser = sim.Laser3D(grid, max_range=50.0, mast_height=h)
    r = laser.true_ranges(sim.flat(200.0), (3.0, -2.0, 0.7))
    expected = h / np.sin(np.abs(grid.tilts))[:, None]
    np.testing.assert_allclose(r, np.broadcast_to(expected, r.shape), rtol=1e-6)


def test_wall_gives_d_over_cos_tilt():
    g = BubbleGrid(360, -0.3, 0.3, 13)
    w = sim.flat(100.0)
    d = 4.0
    w.add_obstacles([sim.worlds.make_wall(w.ground, (d + 0.1, -30), (d + 0.1, 30), 0.2, 200.0)])
    laser = sim.Laser3D(g, max_range=30.0, mast_height=10.0)  # the floor is out of reach
    r = laser.true_ranges(w, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(r[:, 0], d / np.cos(g.tilts), rtol=1e-6)
    # Pan 20 degrees: d / (cos f1 cos f2).
    k = 20
    np.testing.assert_allclose(r[:, k], d / (np.cos(g.pans[k]) * np.cos(g.tilts)), rtol=1e-6)
    # Looking backwards and up: nothing within max range.
    assert np.all(np.isposinf(r[g.tilts > 0, 180]))


def test_scan_returns_bubble_with_pose(grid):
    laser = sim.Laser3D(grid, max_range=30.0)
    b = laser.scan(sim.flat(), (1.0, 2.0, 0.5))
    assert isinstance(b, Bubble)
    assert b.grid == grid
    assert tuple(b.pose) == pytest.approx((1.0, 2.0, 0.5))


def test_terrain_tilts_the_scan(grid):
    """On a ramp the base pitches up: the floor ahead appears where the base plane is."""
    theta = np.radians(11.44)
    w = sim.ramp(theta, -15.0)  # the robot stands on the slope
    h = 0.8
    laser = sim.Laser3D(grid, max_range=50.0, mast_height=h)
    r = laser.true_ranges(w, (0.0, 0.0, 0.0))
    # Within the plane the sensor is h above it along its normal: exact h / sin(|f2|) again.
    expected = h / np.sin(np.abs(grid.tilts))[:, None]
    np.testing.assert_allclose(r, np.broadcast_to(expected, r.shape), rtol=1e-5)
    # A level sensor at the same place would see the uphill side nearer.
    t = laser.world_from_sensor(w, (0.0, 0.0, 0.0))
    assert t[2, 0] == pytest.approx(np.sin(theta))


def test_noise_statistics_match_parameters(grid):
    std, drop = 0.02, 0.1
    laser = sim.Laser3D(grid, max_range=50.0, noise_std=std, dropout=drop, seed=4)
    w = sim.flat(200.0)
    truth = laser.true_ranges(w, (0, 0, 0))
    r = laser.scan_ranges(w, (0, 0, 0))
    lost = np.isnan(r)
    assert abs(lost.mean() - drop) < 0.01
    err = (r - truth)[~lost]
    assert abs(err.mean()) < 0.001
    assert abs(err.std() / std - 1.0) < 0.03


def test_seeded_scans_repeat_bit_for_bit(grid):
    w = sim.dome(seed=3)
    a = sim.Laser3D(grid, noise_std=0.01, dropout=0.05, seed=9)
    b = sim.Laser3D(grid, noise_std=0.01, dropout=0.05, seed=9)
    c = sim.Laser3D(grid, noise_std=0.01, dropout=0.05, seed=10)
    for pose in [(0, 0, 0), (3.0, -1.0, 1.0)]:
        ra, rb, rc = a.scan_ranges(w, pose), b.scan_ranges(w, pose), c.scan_ranges(w, pose)
        assert np.array_equal(ra, rb, equal_nan=True)
        assert not np.array_equal(ra, rc, equal_nan=True)


def test_laser_bad_arguments(grid):
    with pytest.raises(TypeError, match="grid"):
        sim.Laser3D("not a grid")
    with pytest.raises(ValueError, match="dropout"):
        sim.Laser3D(grid, dropout=1.5)
    with pytest.raises(ValueError, match="max_range"):
        sim.Laser3D(grid, max_range=0.0)
    with pytest.raises(ValueError, match="pose"):
        sim.Laser3D(grid).scan(sim.flat(), (0, 0))
    with pytest.raises(TypeError, match="world"):
        sim.Laser3D(grid).scan("flat", (0, 0, 0))


def test_hokuyo_geometry_and_error_codes():
    hok = sim.Hokuyo(mount_height=0.3, noise=False)
    assert hok.n_steps == 682
    assert hok.angles[0] == pytest.approx(-2.0862, abs=1e-4)
    assert hok.angles[-1] == pytest.approx(2.0923, abs=1e-4)
    w = sim.flat(100.0)
    d = 2.0
    w.add_obstacles([sim.worlds.make_wall(w.ground, (d + 0.1, -50), (d + 0.1, 50), 0.2, 3.0)])
    mm = hok.measure_mm(w, (0, 0, 0))
    ahead = np.abs(hok.angles) < np.arccos(d / 5.5)
    expected = np.rint(d / np.cos(hok.angles[ahead]) * 1000)
    np.testing.assert_allclose(mm[ahead], expected, atol=1)
    far = np.abs(hok.angles) > np.arccos(d / 5.7)
    assert np.all(mm[far] == sensors.URG_NO_ECHO)
    r = sim.Hokuyo.to_metres(mm)
    assert np.all(np.isposinf(r[far]))


def test_hokuyo_noise_bounds_and_sigma():
    hok = sim.Hokuyo(seed=1)
    near, far = 0.6, 4.0
    errs = {}
    for d in (near, far):
        w2 = sim.flat(100.0)
        w2.add_obstacles([sim.worlds.make_wall(w2.ground, (d + 0.1, -50), (d + 0.1, 50), 0.2, 3)])
        truth = hok.true_ranges(w2, (0, 0, 0))
        e = []
        for _ in range(30):
            r = hok.scan(w2, (0, 0, 0))
            ok = np.isfinite(r) & np.isfinite(truth)
            err = r[ok] - truth[ok]
            e.append(err / hok.sigma(truth[ok]))
            bound = np.where(truth[ok] < 1.0, 0.030, 0.03 * truth[ok]) + 0.0006
            assert np.all(np.abs(err) <= bound)
        errs[d] = np.concatenate(e)
    for d, e in errs.items():
        assert abs(e.std() - 1.0) < 0.08, d


def test_hokuyo_dropout_and_seed():
    w = sim.office(seed=0)
    a = sim.Hokuyo(dropout=0.2, seed=3)
    b = sim.Hokuyo(dropout=0.2, seed=3)
    ma, mb = a.measure_mm(w, w.starts[0]), b.measure_mm(w, w.starts[0])
    assert np.array_equal(ma, mb)
    assert 0.1 < np.mean(ma == sensors.URG_ERROR) < 0.3


def test_hokuyo_omnidirectional_bubble():
    hok = sim.Hokuyo(noise=False)
    w = sim.flat(100.0)
    # A square room 2 m each side of the robot: every pan sees a wall at d / max(|cos|, |sin|).
    for p, q in [
        ((-2.1, -2.1), (2.1, -2.1)),
        ((2.1, -2.1), (2.1, 2.1)),
        ((2.1, 2.1), (-2.1, 2.1)),
        ((-2.1, 2.1), (-2.1, -2.1)),
    ]:
        w.add_obstacles([sim.worlds.make_wall(w.ground, p, q, 0.2, 3.0)])
    alpha = 0.3
    b = hok.omnidirectional_bubble(w, (0.0, 0.0, alpha))
    assert b.grid.shape == (1, 1024)
    assert b.grid.tilt_min == 0.0
    r = np.asarray(b.ranges)[0]
    world_pan = b.grid.pans + alpha
    expected = 2.0 / np.maximum(np.abs(np.cos(world_pan)), np.abs(np.sin(world_pan)))
    np.testing.assert_allclose(r, expected, atol=2e-3)
