"""Test 5: kill the explorer node (SIGKILL) mid-mission and start it again: it resumes from its
saved map (the places it had stay, the move count carries on), and no other node is lost."""

import json
import os
import signal

from ros_helpers import DRIVER, Topic, start_sim, wait_for

MOVES = 4


def explorer_cmd(map_dir):
    return (
        "rosrun",
        "bubble_explore_driver",
        "explorer",
        "__ns:=/robot_0",
        "__name:=explorer",
        f"_config:={DRIVER / 'config' / 'explore.yaml'}",
        f"_map_dir:={map_dir}",
        "_robot_name:=robot_0",
        "_start_pose:=[1.0, 0.0, 0.0]",
        "_max_linear:=2.0",
        "_max_angular:=4.0",
        f"_max_moves:={MOVES}",
    )


def test_kill_and_restart_resumes(roscore, rosnode, procs, tmp_path):
    import rosgraph
    from bubble_explore.topomap import TopoMap
    from std_msgs.msg import String

    state = Topic(rosnode, "/robot_0/explorer/state", String)
    map_dir = tmp_path / "map"
    sim = start_sim(
        procs,
        "explore:=false",
    )

    def info():
        return json.loads(state.msg.data) if state.msg is not None else {}

    first = procs.start("explorer_1", *explorer_cmd(map_dir))
    assert wait_for(lambda: info().get("moves", 0) >= 2, 60.0), procs.log("explorer_1")[-3000:]
    os.killpg(first.pid, signal.SIGKILL)
    first.wait(5)
    saved, saved_extra = TopoMap.load(map_dir)
    moves_saved = saved_extra["explorer"]["moves"]
    n_saved = saved.graph.number_of_nodes()
    places = {n: saved.place(n).c.copy() for n in saved.graph.nodes}
    assert n_saved >= 2

    state.msg = None
    decisions = Topic(rosnode, "/robot_0/explorer/decision", String)
    procs.start("explorer_2", *explorer_cmd(map_dir))
    assert wait_for(lambda: info().get("state") in ("done", "max_moves", "failed"), 90.0)
    assert info()["state"] == "max_moves" and info()["moves"] == MOVES, info()
    final, extra = TopoMap.load(map_dir)
    assert final.graph.number_of_nodes() >= n_saved
    for n, c in places.items():  # the places from before the kill are kept
        assert (final.place(n).c == c).all()
    assert extra["explorer"]["moves"] == MOVES
    # Resumed, not restarted: the second run drove only the moves that were left.
    assert len(decisions.all) == MOVES - moves_saved
    assert [json.loads(d.data)["move"] for d in decisions.all][0] == moves_saved + 1
    decisions.close()
    # No node lost: the launch file's nodes are all still registered and running.
    pubs, subs, _ = rosgraph.Master("/pytest_check").getSystemState()
    nodes = {n for _, ns in pubs + subs for n in ns}
    assert {"/emulator", "/robot_0/jaguar_base", "/robot_0/hokuyo", "/robot_0/explorer"} <= nodes
    assert sim.poll() is None
    state.close()
