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
    from bubble_explore.hardware.replay import replay_bag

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
    from bubble_explore.hardware.replay import replay_bag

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
