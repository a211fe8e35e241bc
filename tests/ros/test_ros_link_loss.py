"""Test 4: a 3 s link loss (both devices silent) in the middle of a mission: jaguar_base detects
it, stops and reconnects, the hokuyo node reconnects, and the mission completes."""

import json
import time

from ros_helpers import Topic, start_sim, wait_for

MOVES = 3


def test_mission_survives_a_3s_link_loss(roscore, rosnode, procs, tmp_path):
    from std_msgs.msg import Bool, Float64, String

    state = Topic(rosnode, "/robot_0/explorer/state", String)
    link = Topic(rosnode, "/robot_0/jaguar_base/link_up", Bool)
    cut = rosnode.Publisher("/emulator/disconnect", Float64, queue_size=1, latch=False)
    start_sim(
        procs,
        f"max_moves:={MOVES}",
        f"map_dir:={tmp_path / 'map'}",
    )

    def info():
        return json.loads(state.msg.data) if state.msg is not None else {}

    assert wait_for(lambda: info().get("moves", 0) >= 1, 60.0), procs.log("sim")[-3000:]
    assert wait_for(lambda: cut.get_num_connections() > 0, 5.0)
    time.sleep(1.0)  # mid-move
    cut.publish(Float64(data=3.0))
    assert wait_for(lambda: link.msg is not None and not link.msg.data, 5.0), "loss not detected"
    assert wait_for(lambda: link.msg.data, 10.0), "link not recovered"
    assert wait_for(lambda: info().get("state") in ("done", "max_moves", "failed"), 90.0)
    assert info()["state"] == "max_moves" and info()["moves"] == MOVES, info()
    log = procs.log("sim")
    assert "jaguar link lost" in log and "hokuyo link lost" in log
    assert log.count("hokuyo connected") >= 2
    assert "process has died" not in log
    state.close()
    link.close()
