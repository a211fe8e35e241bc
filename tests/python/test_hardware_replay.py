"""bubble-explore replay: a bag of an explorer's bubbles and decisions (written with Debian's
rosbag, read back with PyPI's rosbags) replays to the same decisions; a tampered one does not."""

import json
import subprocess
import sys

import numpy as np
import pytest

MOVES = 3


def record_run(bag_path, tamper=False):
    import rosbag
    from bubble_explore import sim
    from bubble_explore.config import ExploreConfig
    from bubble_explore.explorer import Explorer, SimBackend, default_directions, run
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    cfg = ExploreConfig()
    cfg.sensor.mode = "hokuyo"
    cfg.robot.sensor_height_m = 0.4
    cfg.robot.slip = cfg.robot.encoder_noise = 0.0
    cfg.explorer.step_m = 3.0
    cfg.explorer.pose_correction = "none"
    cfg.explorer.max_moves = MOVES
    backend = SimBackend(sim.office(), (1.0, 0.0, 0.0), cfg, 0, hokuyo=True)
    ex = Explorer(cfg, (1.0, 0.0, 0.0), directions=default_directions(cfg))
    bubbles, decisions = [], []
    sense, drive = backend.sense, backend.drive

    def rec_sense():
        obs = sense()
        # The node publishes float32 images; the explorer sees the laser's float32 values.
        obs.ranges = obs.ranges.astype(np.float32).astype(np.float64)
        obs.bubble = None
        bubbles.append(obs.ranges)
        return obs

    def rec_drive(dalpha, distance):
        act = ex.pending
        m = drive(dalpha, distance)
        decisions.append(
            {
                "move": ex.moves + 1,
                "kind": act.kind,
                "from": act.from_node,
                "heading": act.heading + (0.3 if tamper and len(decisions) == 1 else 0.0),
                "distance": act.distance,
                "dalpha": dalpha,
                "ok": bool(m.ok),
                "odometry": [float(v) for v in m.odometry],
                "reason": m.reason,
            }
        )
        return m

    backend.sense, backend.drive = rec_sense, rec_drive
    run(ex, backend)
    with rosbag.Bag(str(bag_path), "w") as bag:
        conf = {"explore": cfg.model_dump(mode="json"), "start_pose": [1.0, 0.0, 0.0]}
        bag.write("/robot_0/explorer/config", String(data=json.dumps(conf)))
        for k, r in enumerate(bubbles):
            img = Image(height=r.shape[0], width=r.shape[1], encoding="32FC1", is_bigendian=0)
            img.step = 4 * r.shape[1]
            img.data = r.astype("<f4").tobytes()
            bag.write("/robot_0/explorer/bubble", img)
            if k < len(decisions):
                bag.write("/robot_0/explorer/decision", String(data=json.dumps(decisions[k])))
    return ex


def test_replay_reproduces_every_decision(tmp_path):
    from bubble_explore.explorer.backends.recorded import replay_bag

    ex = record_run(tmp_path / "run.bag")
    res = replay_bag(tmp_path / "run.bag")
    assert res.ok and res.decisions == MOVES and res.matched == MOVES
    assert res.nodes == ex.map.graph.number_of_nodes()
    assert res.edges == ex.map.graph.number_of_edges()
    out = subprocess.run(
        [sys.executable, "-m", "bubble_explore.cli", "replay", str(tmp_path / "run.bag")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["matched"] == MOVES


def test_replay_detects_a_tampered_decision(tmp_path):
    from bubble_explore.explorer.backends.recorded import replay_bag

    record_run(tmp_path / "bad.bag", tamper=True)
    res = replay_bag(tmp_path / "bad.bag")
    assert not res.ok and res.matched == MOVES - 1
    assert res.mismatches[0]["move"] == 2


def test_replay_errors_name_the_problem(tmp_path):
    from bubble_explore.hardware.replay import read_bag

    with pytest.raises(ValueError, match="bag"):
        read_bag(tmp_path / "missing.bag")
    record_run(tmp_path / "run.bag")
    with pytest.raises(ValueError, match="namespace"):
        read_bag(tmp_path / "run.bag", namespace="robot_9")


def _truth_rows():
    """Ground truth at 50 Hz: at rest at the start, a half turn, at rest, a move of 3 m, at rest,
    a half turn, at rest (stamp, x, y, yaw, v, w)."""
    rows, t = [], 0.0

    def rest(pose, n=10):
        nonlocal t
        for _ in range(n):
            rows.append((t, *pose, 0.0, 0.0))
            t += 0.02

    def moving(pose, v, w, n=10):
        nonlocal t
        for _ in range(n):
            rows.append((t, *pose, v, w))
            t += 0.02

    rest((1.0, 0.0, 0.0))
    moving((1.0, 0.0, 1.5), 0.0, 8.0)
    rest((1.0, 0.0, np.pi - 0.003))
    moving((2.0, 0.0, 0.0), 3.0, 0.0)
    rest((4.0, 0.01, 0.002))  # the move ends here: its decision is stamped now
    stamp = t - 0.1
    moving((4.0, 0.01, 1.5), 0.0, 8.0)
    rest((4.0, 0.01, -np.pi + 0.004))
    return rows, stamp


def test_scan_poses_pairs_each_bubble_with_its_rests():
    from bubble_explore.hardware.replay import Recording, rest_intervals, scan_poses

    rows, stamp = _truth_rows()
    assert len(rest_intervals(rows)) == 4
    rec = Recording("/robot_0", truth=rows, config={"start_pose": [1.0, 0.0, 0.0]})
    rec.decisions = [{"move": 1, "stamp": stamp}]
    (a1, a2), (b1, b2) = scan_poses(rec)
    np.testing.assert_allclose(a1, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(a2, (1.0, 0.0, np.pi - 0.003))
    np.testing.assert_allclose(b1, (4.0, 0.01, 0.002))
    np.testing.assert_allclose(b2, (4.0, 0.01, -np.pi + 0.004))
    # The recording began after the first scan: the start pose stands in for it.
    rec.truth = rows[10:]
    (a1, a2), _ = scan_poses(rec)
    np.testing.assert_allclose(a1, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(a2, (1.0, 0.0, np.pi - 0.003))


def test_scan_poses_errors_name_the_problem():
    from bubble_explore.hardware.replay import Recording, scan_poses

    rows, stamp = _truth_rows()
    rec = Recording("/robot_0", config={"start_pose": [1.0, 0.0, 0.0]})
    rec.decisions = [{"move": 1, "stamp": stamp}]
    with pytest.raises(ValueError, match="ground_truth"):
        scan_poses(rec)
    rec.truth = rows
    rec.decisions = [{"move": 1}]
    with pytest.raises(ValueError, match="decision 1: no stamp"):
        scan_poses(rec)
    rec.decisions = [{"move": 1, "stamp": stamp - 0.2}]  # the base was moving then
    with pytest.raises(ValueError, match="not at rest"):
        scan_poses(rec)
    rec.decisions = [{"move": 1, "stamp": stamp}]
    rec.truth = rows[:-10]  # no rest after the half turn
    with pytest.raises(ValueError, match="no rest after"):
        scan_poses(rec)


def test_ros_scan_is_the_laser_scan_the_explorer_receives():
    from bubble_explore.hardware.hokuyo import HokuyoParams
    from bubble_explore.hardware.replay import ros_scan

    mm = np.array([1, 6, 19, 20, 1234, 5600, 5601])
    s = ros_scan(mm)
    # error codes: no echo (1) is open space, others unknown; 20 mm and up are metres (float32)
    assert s.ranges[0] == np.inf and np.isnan(s.ranges[1]) and np.isnan(s.ranges[2])
    assert s.ranges[4] == float(np.float32(1234) / np.float32(1000.0))
    assert s.ranges[5] < np.inf and s.ranges[6] == np.inf
    p = HokuyoParams()
    assert s.angle_min == float(np.float32(p.step_angle(p.amin)))
    assert s.increment == float(np.float32(2 * np.pi / p.ares))


def test_scan_poses_from_the_sensed_records():
    from bubble_explore.hardware.replay import Recording, scan_poses

    rows, stamp = _truth_rows()
    t_end = rows[-1][0]
    rec = Recording("/robot_0", truth=rows, config={"start_pose": [1.0, 0.0, 0.0]})
    rec.decisions = [{"move": 1, "stamp": stamp}]
    # each bubble's record follows its second scan, the base still at rest there
    rec.sensed = [{"bubble": 0, "stamp": 0.5}, {"bubble": 1, "stamp": t_end - 0.05}]
    (a1, a2), (b1, b2) = scan_poses(rec)
    np.testing.assert_allclose(a1, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(a2, (1.0, 0.0, np.pi - 0.003))
    np.testing.assert_allclose(b1, (4.0, 0.01, 0.002))
    np.testing.assert_allclose(b2, (4.0, 0.01, -np.pi + 0.004))
    rec.truth = rows[15:]  # began during the first half turn: the start pose is the first scan's
    (a1, a2), _ = scan_poses(rec)
    np.testing.assert_allclose(a1, (1.0, 0.0, 0.0))
    rec.truth = rows[35:]  # began after the first bubble: not in the recording
    with pytest.raises(ValueError, match="bubble 0: the base was not at rest"):
        scan_poses(rec)
    rec.truth = rows
    rec.sensed = rec.sensed[1:]  # the first bubble's record lost: no pairing shifted by one
    with pytest.raises(ValueError, match="record of bubble 0 is missing"):
        scan_poses(rec)
