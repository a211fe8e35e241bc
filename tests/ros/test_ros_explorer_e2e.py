"""Test 2: the explorer explores the office world through the ROS stack (sim.launch: emulators,
jaguar_base, hokuyo, explorer), the full mission, and its topological graph matches the
pure-Python run of the same world and seed in structure: the same places and edges, visited in
the same order, at the same positions (within 1 cm).

The pure-Python run (``bubble_explore.explorer.backends.recorded.follow``) is the library's
explorer on the simulator, sensing with the simulator's Hokuyo, whose moves end where the ROS
robot's ended: the exploration is sensitive to millimetres (doors cleared by 1 cm, prunes on the
edge of their threshold), so a run with exactly executed moves takes other turns after a few dozen
moves (bench/ros_office.py measures both). Each move's target and the robot's true pose are checked
separately: the closed loop lands within a few millimetres and milliradians of its goal and the
poses the map is built on (odometry corrected by bubble alignment, config/explore.yaml's
pose_correction: align) stay within centimetres of the truth (5 cm plus 0.1 % of the path). The
run is recorded with rosbag and replayed offline (``bubble-explore replay``) to the same
decisions.

The plain pure-Python run (moves executed exactly, ``bubble_explore.explore``; its odometry is
exact, so it runs without pose correction: the ideal run) is compared in coarse structure: it
also ends at the mother node, with about as many places (within 10 %), at least 80 % of the
places of either run lie within tau_p of a place of the other (the same place by eq. 3.15), and
none is farther than 3 tau_p (the office's rooms are 5 m across)."""

import json
import math

import numpy as np
from ros_helpers import Topic, delivering, start_sim, wait_for

# The emulated base is faster than the Jaguar (1 m/s, 0.4 rad/s) to keep the mission short.
FAST = ("max_linear:=4.0", "max_angular:=12.0", "linear_decel:=15.0", "angular_decel:=80.0")


def test_office_mission_through_ros_matches_pure_python(roscore, rosnode, procs, tmp_path):
    from bubble_explore.config import ExploreConfig
    from bubble_explore.explorer.backends.recorded import follow, replay
    from bubble_explore.hardware.replay import read_bag, scan_poses
    from bubble_explore.topomap import TopoMap
    from std_msgs.msg import String

    state = Topic(rosnode, "/robot_0/explorer/state", String)
    cmd = rosnode.Publisher("/robot_0/explorer/command", String, queue_size=5)
    map_dir = tmp_path / "map"
    bag = tmp_path / "run.bag"
    sim = start_sim(
        procs,
        f"map_dir:={map_dir}",
        "autostart:=false",
        "record:=true",
        f"bag:={bag}",
        speed=FAST,
    )

    # Start once the bag records the truth and the explorer's records (the first bubble too):
    # once their publishers are connected to the recorder, not only subscribed at the master.
    wanted = [
        f"/robot_0/{t}"
        for t in ("ground_truth", "explorer/sensed", "explorer/decision", "explorer/bubble")
    ]

    def recording():
        return delivering(wanted, to="/record")

    def state_is(*names):
        return state.msg is not None and json.loads(state.msg.data)["state"] in names

    assert wait_for(lambda: recording() and state_is("waiting"), 60.0), procs.log("sim")[-3000:]

    def started():
        cmd.publish(String(data="start"))
        return wait_for(lambda: not state_is("waiting"), 1.0)

    assert wait_for(started, 30.0, step=0.1), procs.log("sim")[-3000:]

    assert wait_for(lambda: state_is("done", "max_moves", "failed"), 420.0, step=0.5), procs.log(
        "sim"
    )[-3000:]
    info = json.loads(state.msg.data)
    assert info["state"] == "done", info
    state.close()
    procs.stop(sim, timeout=15.0)

    rec = read_bag(bag)
    # The offline references correct poses with the recorded configuration, as the node did.
    cfg = ExploreConfig.model_validate(rec.config["explore"])
    assert cfg.explorer.pose_correction == "align"
    assert len(rec.decisions) == info["moves"] > 20, (len(rec.decisions), info)
    tmap, saved = TopoMap.load(map_dir)
    ref = follow(rec, "office")
    assert ref.ok and ref.done, (ref.matched, ref.decisions, ref.mismatches[:1])
    g, h = tmap.graph, ref.explorer.map.graph
    assert g.number_of_nodes() == h.number_of_nodes() == info["nodes"]
    assert {tuple(sorted(e)) for e in g.edges} == {tuple(sorted(e)) for e in h.edges}
    visits = [e["node"] for e in saved["explorer"]["log"]]
    assert visits == [e["node"] for e in ref.explorer.log]
    for n in h.nodes:
        assert np.hypot(*(tmap.place(n).c[:2] - ref.explorer.map.place(n).c[:2])) < 0.01, n

    # The closed loop: every driven move ends on its goal heading, a move that was not stopped
    # at its goal distance (true poses from the emulator).
    truth = [p for p, _ in scan_poses(rec)]
    for d, a, b in zip(rec.decisions, truth[:-1], truth[1:]):
        assert abs(math.remainder(b[2] - a[2] - d["dalpha"], 2 * math.pi)) < 0.02, d
        if d["ok"]:
            along = (b[0] - a[0]) * math.cos(b[2]) + (b[1] - a[1]) * math.sin(b[2])
            assert abs(along - d["distance"]) < 0.05, (d, along)
    # The corrected poses (what the map is built on) against the truth at every place: chained
    # corrections drift as a random walk, within 5 cm plus 0.1 % of the path driven so far
    # (bench/results/drift.md: 0.04 % in the office; odometry alone drifts about 4.6 %).
    est = np.array([e["pose"][:2] for e in saved["explorer"]["log"]])
    true = np.array(truth)[: len(est), :2]
    driven = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(true, axis=0).T))])
    err = np.hypot(*(est - true).T)
    assert np.all(err < 0.05 + 1e-3 * driven), np.round(np.c_[err, driven][err.argmax()], 3)

    # The rosbag recording replays offline to the same decisions (bubble-explore replay).
    res = replay(rec)
    assert res.ok and res.decisions == info["moves"], res.to_dict()
    assert res.nodes == g.number_of_nodes()

    # The plain pure-Python run of the same world and seed, moves executed exactly.
    exact = _exact_run()
    ex = exact.runs[0].explorer
    assert ex.done
    e = exact.graph.graph
    n_ros, n_py = g.number_of_nodes(), e.number_of_nodes()
    assert abs(n_ros - n_py) <= max(2, 0.1 * n_py), (n_ros, n_py)
    a = np.array([tmap.place(n).c[:2] for n in g.nodes])
    b = np.array([exact.graph.place(n).c[:2] for n in e.nodes])
    gap = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    tau = ex.config.tau_p()
    for near in (gap.min(axis=1), gap.min(axis=0)):
        assert np.mean(near < tau) >= 0.8 and near.max() < 3 * tau, np.round(near, 2)


def _exact_run():
    from pathlib import Path

    from bubble_explore import sim
    from bubble_explore.api import explore
    from bubble_explore.config import load_config
    from bubble_explore.explorer import SimBackend

    cfg = load_config(Path(__file__).parents[2] / "ros1_driver" / "config" / "explore.yaml")
    cfg.explorer.pose_correction = "none"  # exact moves: odometry is the truth

    def backend(w, s, c, sd):
        b = SimBackend(w, s, c, sd, hokuyo=True)
        b.sensor.noise = False
        return b

    return explore(sim.office(seed=0), starts=[(1.0, 0.0, 0.0)], seed=0, config=cfg,
                   backend_factory=backend)  # fmt: skip
