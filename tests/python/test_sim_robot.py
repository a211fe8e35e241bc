"""Robot: Jaguar limits, exact motion without noise, terrain following, stops that say why,
slip and encoder noise statistics, seeded repeatability."""

import math

import numpy as np
import pytest
from bubble_explore import sim


def test_noise_free_motion_is_exact_and_timed():
    r = sim.Robot(sim.flat(40.0), pose=(0.0, 0.0, 0.0))
    res = r.rotate(math.pi / 2)
    assert res.completed and res.time == pytest.approx((math.pi / 2) / 0.4)
    res = r.translate(3.0)
    assert res.completed and res.reason is None and res.time == pytest.approx(3.0)
    np.testing.assert_allclose(r.true_pose, [0.0, 3.0, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(r.odometry, r.true_pose, atol=1e-12)
    assert r.time == pytest.approx(3.0 + (math.pi / 2) / 0.4)
    assert r.distance == pytest.approx(3.0)
    r.move_to(4.0, 3.0)
    np.testing.assert_allclose(r.true_pose[:2], [4.0, 3.0], atol=1e-9)


def test_limits_are_the_jaguars():
    with pytest.raises(ValueError, match="speed"):
        sim.Robot(sim.flat(), speed=1.5)
    with pytest.raises(ValueError, match="turn_rate"):
        sim.Robot(sim.flat(), turn_rate=0.57)
    with pytest.raises(ValueError, match="slip"):
        sim.Robot(sim.flat(), slip=-0.1)
    with pytest.raises(ValueError, match="collides"):
        w = sim.flat()
        w.add_obstacles([sim.worlds.make_box(w.ground, (0, 0), (1, 1, 1))])
        sim.Robot(w, pose=(0, 0, 0))


def test_collision_stops_and_says_so():
    w = sim.flat(40.0)
    w.add_obstacles([sim.worlds.make_wall(w.ground, (5.0, -5.0), (5.0, 5.0), 0.2, 1.0)])
    r = sim.Robot(w, pose=(0.0, 0.0, 0.0), radius=0.35)
    res = r.translate(10.0)
    assert not res.completed and res.reason == "collision"
    assert 5.0 - 0.1 - 0.35 - 0.06 < r.true_pose[0] < 5.0 - 0.1 - 0.35
    assert res.time == pytest.approx(res.executed / 1.0)


def test_slope_too_steep_stops():
    theta = math.radians(35.0)
    w = sim.ramp(theta, 2.0)
    r = sim.Robot(w, pose=(0.0, 0.0, 0.0), max_slope=math.radians(30.0))
    res = r.translate(5.0)
    assert res.reason == "too steep"
    assert r.true_pose[0] <= 2.0


def test_terrain_following_on_a_ramp():
    theta = math.radians(11.44)
    w = sim.ramp(theta, 1.0)
    r = sim.Robot(w, pose=(0.0, 0.0, 0.0))
    res = r.translate(6.0)
    assert res.completed
    # 1 m flat, then 5 m of track up the slope: horizontal 5 cos(theta), height 5 sin(theta).
    assert r.true_pose[0] == pytest.approx(1.0 + 5.0 * math.cos(theta), abs=0.01)
    assert r.z == pytest.approx(5.0 * math.sin(theta), abs=0.01)
    pitch, roll = r.pitch_roll
    assert pitch == pytest.approx(-theta, abs=1e-9)  # nose up is negative pitch (REP-103)
    assert roll == pytest.approx(0.0, abs=1e-9)
    # Odometry knows nothing of the slope: it believes 6 m along x.
    assert r.odometry[0] == pytest.approx(6.0)


def test_slip_and_encoder_noise_statistics():
    slip, enc = 0.1, 0.05
    true_err, odom_err = [], []
    for seed in range(200):
        r = sim.Robot(sim.flat(40.0), pose=(0, 0, 0), slip=slip, encoder_noise=enc, seed=seed)
        res = r.rotate(1.0)
        true_err.append(res.executed - 1.0)
        odom_err.append(r.odometry[2] / res.executed - 1.0)
    assert abs(np.std(true_err) / slip - 1) < 0.15
    assert abs(np.std(odom_err) / enc - 1) < 0.15


def test_seeded_runs_repeat_bit_for_bit():
    def run(seed):
        w = sim.planetary(seed=1)
        r = sim.Robot(w, slip=0.1, encoder_noise=0.05, seed=seed)
        for _ in range(4):
            r.translate(4.0)
            r.rotate(0.9)
        return np.concatenate([r.true_pose, r.odometry, [r.time]])

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_sense_scans_from_the_true_pose_and_reports_odometry():
    from bubble_explore import BubbleGrid

    w = sim.flat(40.0)
    w.add_obstacles([sim.worlds.make_wall(w.ground, (6.0, -10.0), (6.0, 10.0), 0.2, 3.0)])
    r = sim.Robot(w, pose=(0.0, 0.0, 0.0), encoder_noise=0.2, seed=2)
    r.translate(2.0)
    laser = sim.Laser3D(BubbleGrid(360, -0.2, 0.2, 5), max_range=20.0, mast_height=0.5)
    b = r.sense(laser)
    assert b.pose == pytest.approx(tuple(r.odometry))
    assert r.odometry[0] != pytest.approx(r.true_pose[0])
    # The wall is 6 - 0.1 - x_true ahead along pan 0, tilt 0.
    assert b.ranges[2, 0] == pytest.approx(5.9 - r.true_pose[0], abs=1e-4)
    assert r.sense(laser, believed=False).pose == pytest.approx(tuple(r.true_pose))
