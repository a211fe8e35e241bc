"""CPET3DM layout: round trip, errors naming file and line, nearest-scan mode, generators."""

import math

import numpy as np
import pytest
from bubble_explore import BubbleGrid, datasets, sim
from bubble_explore.datasets import generate


def random_pose(rng):
    a, b, c = rng.uniform(-np.pi, np.pi, 3) * (1, 0.1, 0.1)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    t = np.eye(4)
    t[:3, :3] = rz @ ry @ rx
    t[:3, 3] = rng.uniform(-50, 50, 3)
    return t


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    scans = [(rng.uniform(-20, 20, (n, 3)), random_pose(rng)) for n in (5, 100, 1)]
    folder = datasets.write_cpet3dm(tmp_path, "myset", scans)
    assert (folder / "myset_001" / "myset_001.xyz").exists()
    assert (folder / "myset_001" / "myset_001.gt").exists()
    ds = datasets.Cpet3dmDataset(folder)
    assert len(ds) == 3 and ds.name == "myset"
    for (pts, pose), scan in zip(scans, ds):
        np.testing.assert_allclose(scan.points, pts, atol=1e-6)
        np.testing.assert_allclose(scan.world_from_sensor, pose, atol=1e-10)
    np.testing.assert_allclose(ds.positions, [p[:3, 3] for _, p in scans], atol=1e-10)


@pytest.fixture
def one_scan(tmp_path):
    rng = np.random.default_rng(1)
    folder = datasets.write_cpet3dm(tmp_path, "s", [(rng.normal(size=(4, 3)), np.eye(4))])
    return folder, folder / "s_000" / "s_000.xyz", folder / "s_000" / "s_000.gt"


def test_corrupt_xyz_names_file_and_line(one_scan):
    folder, xyz, _ = one_scan
    lines = xyz.read_text().splitlines()
    lines[2] = "1.0 2.0"
    xyz.write_text("\n".join(lines) + "\n")
    with pytest.raises(datasets.DatasetError, match=r"s_000\.xyz:3: expected 3 numbers"):
        _ = datasets.Cpet3dmDataset(folder)[0].points
    lines[2] = "1.0 nope 3.0"
    xyz.write_text("\n".join(lines) + "\n")
    with pytest.raises(datasets.DatasetError, match=r"s_000\.xyz:3:"):
        datasets.read_xyz(xyz)


def test_corrupt_or_missing_gt(one_scan):
    folder, xyz, gt = one_scan
    gt.write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n")
    with pytest.raises(datasets.DatasetError, match=r"s_000\.gt: expected 4 rows"):
        datasets.Cpet3dmDataset(folder)
    gt.write_text("1 0 0 0\n0 1 0 0\n0 0 1 x\n0 0 0 1\n")
    with pytest.raises(datasets.DatasetError, match=r"s_000\.gt:3:"):
        datasets.Cpet3dmDataset(folder)
    gt.write_text("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(datasets.DatasetError, match="not a rotation"):
        datasets.Cpet3dmDataset(folder)
    gt.unlink()
    with pytest.raises(datasets.DatasetError, match=r"s_000\.gt: file is missing"):
        datasets.Cpet3dmDataset(folder)


def test_missing_xyz_and_folder(one_scan, tmp_path):
    folder, xyz, _ = one_scan
    xyz.unlink()
    with pytest.raises(datasets.DatasetError, match=r"s_000\.xyz: file is missing"):
        datasets.Cpet3dmDataset(folder)
    with pytest.raises(datasets.DatasetError, match="missing"):
        datasets.Cpet3dmDataset(tmp_path / "nothing")


def test_generated_set_serves_the_nearest_scan(tmp_path):
    """On a flat world the served bubble at a recording place equals the laser's own."""
    world = sim.flat(60.0)
    folder = generate.generate_p2at_met(tmp_path, world=world, shape=(2, 3), noise_std=0.0)
    ds = datasets.Cpet3dmDataset(folder)
    assert len(ds) == 6
    grid = BubbleGrid.from_degrees(0.3, -16.0, -5.0, 0.5)
    sensor = datasets.NearestScanSensor(ds, grid, max_range=30.0)
    scan = ds[4]
    x, y, yaw = scan.pose2
    b = sensor.scan(None, (x + 0.3, y - 0.2, yaw))
    assert sensor.last_index == 4
    assert sensor.last_offset == pytest.approx(math.hypot(0.3, 0.2))
    assert b.pose == pytest.approx((x + 0.3, y - 0.2, yaw))
    laser = sim.Laser3D(grid, max_range=30.0)
    truth = laser.true_ranges(world, (x, y, yaw))
    got = np.asarray(b.ranges)
    hit = np.isfinite(truth)
    np.testing.assert_allclose(got[hit], truth[hit], rtol=1e-5)
    # The same scan seen by a robot turned by 90 degrees: pans shift by 300 cells.
    b90 = sensor.scan(None, (x, y, yaw + np.pi / 2))
    np.testing.assert_allclose(
        np.asarray(b90.ranges)[hit.any(axis=1)][:, :10],
        np.roll(got, -300, axis=1)[hit.any(axis=1)][:, :10],
        rtol=1e-4,
    )


def test_generators_follow_the_thesis_sets(tmp_path):
    world = sim.dome(seed=0)
    poses = generate.a100_dome_poses(world, n=50, seed=0)
    assert poses.shape == (50, 3)
    assert np.all(np.hypot(poses[:, 0], poses[:, 1]) <= 17.0)
    d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
    assert d[~np.eye(50, dtype=bool)].min() > 2.0
    pw = sim.planetary(seed=0)
    grid_poses = generate.p2at_met_poses(pw)
    assert grid_poses.shape == (102, 3)
    assert all(pw.is_free(p[0], p[1], radius=0.5) for p in grid_poses)
    folder = generate.generate_a100_dome(tmp_path, world=world, n=2)
    ds = datasets.Cpet3dmDataset(folder)
    assert ds.name == "a100_dome" and len(ds) == 2
    pts = ds[0].points
    assert pts.shape[0] > 0.9 * 1000 * 55
    # Points in the sensor frame lie within the tilt window -30..-3 degrees.
    tilt = np.degrees(np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1])))
    assert tilt.min() > -30.01 and tilt.max() < -2.99


def test_generation_is_seeded(tmp_path):
    w = sim.flat(40.0)
    a = generate.generate_a100_dome(tmp_path / "a", world=w, n=2, seed=3)
    b = generate.generate_a100_dome(tmp_path / "b", world=w, n=2, seed=3)
    for f in ("a100_dome_001/a100_dome_001.xyz", "a100_dome_001/a100_dome_001.gt"):
        assert (a / f).read_bytes() == (b / f).read_bytes()
