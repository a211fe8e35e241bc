"""Metrics against analytic geometry and simulator truth."""

import math

import numpy as np
import pytest
from bubble_explore import BubbleGrid, metrics, sim
from shapely.geometry import Point


def ngon_area(r, n):
    return 0.5 * n * r * r * math.sin(2 * math.pi / n)


def lens(r, d):
    """Area of the intersection of two discs of radius r, d apart."""
    return 2 * r * r * math.acos(d / (2 * r)) - 0.5 * d * math.sqrt(4 * r * r - d * d)


@pytest.fixture(scope="module")
def grid():
    return BubbleGrid.from_degrees(1.0, -16.0, -5.0, 0.5)


def test_path_length_and_places():
    pts = [(0, 0), (3, 4), (3, 0)]
    assert metrics.path_length(pts) == pytest.approx(9.0)
    assert metrics.path_length([(0, 0, 1.0), (0, 2, 3.0)]) == pytest.approx(2.0)
    assert metrics.path_length([(1, 1)]) == 0.0
    assert metrics.n_places(pts) == 3
    import networkx as nx

    assert metrics.n_places(nx.path_graph(5)) == 5


def test_thesis_covered_area_on_a_flat_floor(grid):
    h = 0.8
    laser = sim.Laser3D(grid, max_range=30.0, mast_height=h)
    w = sim.flat(100.0)
    b1 = laser.scan(w, (0.0, 0.0, 0.0))
    # The highest tilt row is -5 deg: radius h / tan(5 deg).
    assert metrics.highest_usable_tilt(b1.ranges) == grid.n_tilt - 1
    r = h / math.tan(math.radians(5.0))
    assert metrics.covered_area_thesis([b1]) == pytest.approx(ngon_area(r, 360), rel=1e-4)
    d = 6.0
    b2 = laser.scan(w, (d, 0.0, 1.0))
    expected = 2 * math.pi * r * r - lens(r, d)
    assert metrics.covered_area_thesis([b1, b2]) == pytest.approx(expected, rel=2e-3)


def test_unusable_rows_fall_back_to_lower_tilts(grid):
    laser = sim.Laser3D(grid, max_range=30.0, mast_height=0.8)
    b = laser.scan(sim.flat(100.0), (0.0, 0.0, 0.0))
    r = np.array(b.ranges)
    r[-3:] = np.nan  # the top three parallels are missing, as in parts of p2at_met
    from bubble_explore import Bubble

    b = Bubble.from_ranges(r, grid)
    assert metrics.highest_usable_tilt(r) == grid.n_tilt - 4
    rad = 0.8 / math.tan(-grid.tilts[-4])
    assert metrics.covered_area_thesis([b]) == pytest.approx(ngon_area(rad, 360), rel=1e-4)
    # Open cells count only when a max range closes them.
    r[:] = np.inf
    assert metrics.covered_area_thesis([Bubble.from_ranges(r, grid)]) == 0.0
    a = metrics.covered_area_thesis([Bubble.from_ranges(r, grid)], max_range=10.0)
    assert a == pytest.approx(ngon_area(10.0 * math.cos(grid.tilts[-1]), 360), rel=1e-6)


def test_true_coverage_on_flat_ground():
    w = sim.flat(40.0)
    h, rng = 1.0, 10.0
    frac = metrics.true_coverage(w, [(0, 0, 0)], sensor_height=h, max_range=rng, resolution=0.25)
    expected = math.pi * (rng**2 - h**2) / 40.0**2
    assert frac == pytest.approx(expected, rel=0.01)
    two = metrics.true_coverage(w, [(-10, 0, 0), (10, 0, 0)], h, rng, 0.25)
    assert two == pytest.approx(2 * expected, rel=0.01)


def test_true_coverage_behind_walls_is_less():
    w = sim.office(seed=0)
    corridor = metrics.true_coverage(w, [(1.0, 0.0, 0.0)], max_range=30.0)
    inside = metrics.true_coverage(w, [(1.0, 0.0, 0.0), (2.5, 4.0, 0.0)], max_range=30.0)
    assert 0 < corridor < inside < 0.5


def test_overlap():
    a, b = Point(0, 0).buffer(5.0), Point(100, 0).buffer(5.0)
    assert metrics.overlap([a, b]) == pytest.approx(0.0)
    assert metrics.overlap([a, a]) == pytest.approx(1.0)
    c = Point(6, 0).buffer(5.0)
    expected = 2 * a.area / (2 * a.area - a.intersection(c).area) - 1
    assert metrics.overlap([a, c]) == pytest.approx(expected)
    m1 = np.zeros((4, 4), bool)
    m1[:2] = True
    m2 = np.zeros((4, 4), bool)
    m2[1:3] = True
    assert metrics.overlap([m1, m2]) == pytest.approx(16 / 12 - 1)
    with pytest.raises(ValueError, match="coverages"):
        metrics.overlap([])
    with pytest.raises(TypeError, match="coverages"):
        metrics.overlap([a, m1])


def test_mission_time_matches_the_robot():
    w = sim.flat(40.0)
    robot = sim.Robot(w, pose=(0.0, 0.0, 0.0))
    places = [(0.0, 0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 0.0)]
    for x, y, *_ in places[1:]:
        robot.move_to(x, y)
    poses = [(0.0, 0.0, 0.0)] + [p[:2] + (0.0,) for p in places[1:]]
    t = metrics.mission_time(poses)
    # Left 90 deg at (4, 0); at (4, 3) a further 126.87 deg to face (0, 0).
    expected = 4.0 + (math.pi / 2) / 0.4 + 3.0 + (math.pi / 2 + math.atan2(3, 4)) / 0.4 + 5.0
    assert t == pytest.approx(expected)
    assert robot.time == pytest.approx(expected)
