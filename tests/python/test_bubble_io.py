"""Bubble storage: npz (no pickle) and PCD through PCL."""

import numpy as np
import pytest
from bubble_explore import Bubble, BubbleGrid


@pytest.fixture
def bubble():
    g = BubbleGrid(90, -0.7, 0.2, 10)
    rng = np.random.default_rng(0)
    r = rng.uniform(0.5, 15, g.shape)
    r[0, :5] = np.nan
    r[4, 10:20] = np.inf
    return Bubble.from_ranges(
        r,
        g,
        pose=(1.25, -3.5, 0.75),
        channels={"intensity": rng.uniform(size=g.shape), "label": rng.integers(0, 5, g.shape)},
    )


def assert_same(a, b, pose_atol=0.0):
    assert a.grid == b.grid
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert sorted(a.channels) == sorted(b.channels)
    for name in a.channels:
        np.testing.assert_array_equal(a.channel(name), b.channel(name))
    np.testing.assert_allclose(a.pose, b.pose, atol=pose_atol, rtol=0)


def test_npz_round_trip_is_exact(bubble, tmp_path):
    path = tmp_path / "b.npz"
    bubble.save(path)
    assert_same(Bubble.load(path), bubble)
    # plain arrays only: the file opens without pickle
    with np.load(path, allow_pickle=False) as data:
        assert data["ranges"].dtype == np.float64
        assert list(data["channel_names"]) == ["intensity", "label"]


def test_npz_round_trip_keeps_rotation(bubble, tmp_path):
    rot = bubble.rotated(7 * bubble.grid.pan_step)
    rot.save(tmp_path / "r.npz")
    back = Bubble.load(tmp_path / "r.npz")
    assert_same(back, rot)
    np.testing.assert_array_equal(
        back.channel("intensity"), np.roll(bubble.channel("intensity"), -7, 1)
    )


def test_load_rejects_foreign_files(tmp_path):
    with pytest.raises(ValueError, match="path"):
        Bubble.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="bubble"):
        Bubble.load(tmp_path / "other.npz")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="path"):
        Bubble.load(tmp_path / "obj.npy")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="path"):
        Bubble.load(tmp_path / "junk.npz")


def test_pcd_round_trip_is_exact(bubble, tmp_path):
    path = tmp_path / "b.pcd"
    bubble.save_pcd(path)
    head = path.read_bytes()[:400].decode("latin-1")
    assert "FIELDS x y z range intensity label" in head and "DATA binary" in head
    # the pose travels in VIEWPOINT, which PCL writes with 6 significant digits
    assert_same(Bubble.load_pcd(path, bubble.grid), bubble, pose_atol=1e-5)


def test_pcd_xyz_matches_back_projection(bubble, tmp_path):
    path = tmp_path / "b.pcd"
    bubble.save_pcd(path)
    pts, cells = bubble.to_points(return_cells=True)
    # binning the stored x y z alone (as any other tool's cloud) recovers the finite cells
    width = bubble.grid.n_pan * bubble.grid.n_tilt
    header_end = path.read_bytes().index(b"DATA binary\n") + len(b"DATA binary\n")
    rec = np.frombuffer(
        path.read_bytes()[header_end:],
        dtype=np.dtype(
            [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("range", "<f8"), ("i", "<f8"), ("l", "<f8")]
        ),
        count=width,
    ).reshape(bubble.grid.shape)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], -1)[cells[:, 0], cells[:, 1]]
    np.testing.assert_allclose(xyz, pts, atol=1e-5)
    assert np.all(np.isnan(rec["x"][~np.isfinite(bubble.ranges)]))


def test_pcd_rejects_mismatch_and_bad_names(bubble, tmp_path):
    path = tmp_path / "b.pcd"
    bubble.save_pcd(path)
    with pytest.raises(ValueError, match="grid"):
        Bubble.load_pcd(path, BubbleGrid(91, -0.7, 0.2, 10))
    with pytest.raises(ValueError, match="path"):
        Bubble.load_pcd(tmp_path / "missing.pcd", bubble.grid)
    with pytest.raises(TypeError, match="grid"):
        Bubble.load_pcd(path, None)
    with pytest.raises(ValueError, match="channel"):
        bubble.with_channel("two words", np.zeros(bubble.grid.shape)).save_pcd(tmp_path / "x.pcd")


def test_pcd_round_trip_of_a_single_parallel(tmp_path):
    g = BubbleGrid(240, 0.0, 0.0, 1)  # a 2D scan: the PCD is one row high
    r = np.random.default_rng(3).uniform(0.2, 5.6, g.shape)
    r[0, 7] = np.inf
    r[0, 9] = np.nan
    b = Bubble.from_ranges(r, g)
    b.save_pcd(tmp_path / "scan.pcd")
    assert_same(Bubble.load_pcd(tmp_path / "scan.pcd", g), b)
