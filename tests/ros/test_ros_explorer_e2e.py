"""Test 2: the explorer explores the office world through the ROS stack (sim.launch: emulators,
jaguar_base, hokuyo, explorer) and its topological graph matches the pure-Python run of the same
world and seed in structure. The mission is capped at a few moves to keep the test short; the
full mission is ``roslaunch bubble_explore_driver sim.launch``. The run is recorded with rosbag
and replayed offline (``bubble-explore replay``) to the same decisions."""

import json

from ros_helpers import Topic, free_port, pure_python_run, same_structure, wait_for

MOVES = 3
START = (1.0, 0.0, 0.0)


def test_office_through_ros_matches_pure_python(roscore, rosnode, procs, tmp_path):
    from bubble_explore.hardware.replay import replay_bag
    from bubble_explore.topomap import TopoMap
    from std_msgs.msg import String

    state = Topic(rosnode, "/robot_0/explorer/state", String)
    map_dir = tmp_path / "map"
    bag = tmp_path / "run.bag"
    sim = procs.start(
        "sim",
        "roslaunch",
        "bubble_explore_driver",
        "sim.launch",
        f"jaguar_port:={free_port()}",
        f"hokuyo_port:={free_port()}",
        "max_linear:=2.0",
        "max_angular:=4.0",
        f"max_moves:={MOVES}",
        f"map_dir:={map_dir}",
        "record:=true",
        f"bag:={bag}",
    )

    def finished():
        return state.msg is not None and json.loads(state.msg.data)["state"] in (
            "done",
            "max_moves",
            "failed",
        )

    assert wait_for(finished, 90.0), procs.log("sim")[-3000:]
    info = json.loads(state.msg.data)
    assert info["state"] == "max_moves" and info["moves"] == MOVES, info
    tmap, _ = TopoMap.load(map_dir)
    ref = pure_python_run("office", START, MOVES)
    same_structure(tmap, ref.graph)
    state.close()

    # The rosbag recording replays offline to the same decisions (bubble-explore replay).
    procs.stop(sim, timeout=15.0)
    res = replay_bag(bag)
    assert res.ok and res.decisions == MOVES, res.to_dict()
    assert res.nodes == tmap.graph.number_of_nodes()
