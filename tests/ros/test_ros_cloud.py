"""The explorer's PointCloud2 input (~source: cloud): a 3D cloud in the sensor frame becomes a
bubble on the config's grid, and the explorer drives toward the one opening in it."""

import json
import math

import numpy as np
from ros_helpers import DRIVER, Topic, start_sim, wait_for


def ring_cloud(radius=4.0, height=0.4, gap_deg=25.0):
    """A round wall with an opening ahead (+x) and the ground inside, in the sensor frame."""
    pts = []
    for a in np.radians(np.arange(0.0, 360.0, 0.25)):
        if abs(math.remainder(a, 2 * math.pi)) < math.radians(gap_deg):
            continue
        for z in np.linspace(-height, 1.5, 40):
            pts.append((radius * math.cos(a), radius * math.sin(a), z))
    for r in np.linspace(0.8, radius - 0.05, 60):
        for a in np.radians(np.arange(0.0, 360.0, 0.5)):
            pts.append((r * math.cos(a), r * math.sin(a), -height))
    return np.array(pts, dtype=np.float32)


def test_explorer_from_pointcloud2(roscore, rosnode, procs, tmp_path):
    from nav_msgs.msg import Odometry
    from sensor_msgs import point_cloud2
    from sensor_msgs.msg import Image, PointCloud2
    from std_msgs.msg import Header, String

    state = Topic(rosnode, "/robot_0/explorer/state", String)
    bubble = Topic(rosnode, "/robot_0/explorer/bubble", Image)
    truth = Topic(rosnode, "/robot_0/ground_truth", Odometry)
    pub = rosnode.Publisher("/robot_0/points", PointCloud2, queue_size=2)
    start_sim(
        procs,
        "explore:=false",
    )
    procs.start(
        "explorer",
        "rosrun",
        "bubble_explore_driver",
        "explorer",
        "__ns:=/robot_0",
        "__name:=explorer",
        "_source:=cloud",
        f"_config:={DRIVER / 'config' / 'explore.yaml'}",
        f"_map_dir:={tmp_path / 'map'}",
        "_start_pose:=[1.0, 0.0, 0.0]",
        "_max_linear:=2.0",
        "_max_angular:=4.0",
        "_max_moves:=1",
        "_sensor_height:=0.4",
    )
    cloud = point_cloud2.create_cloud_xyz32(Header(frame_id="robot_0/laser"), ring_cloud())
    assert wait_for(lambda: pub.get_num_connections() > 0 and truth.msg is not None, 30.0)
    x0 = truth.msg.pose.pose.position.x

    def info():
        return json.loads(state.msg.data) if state.msg is not None else {}

    def publish_until_done():
        pub.publish(cloud)
        return info().get("state") in ("done", "max_moves", "failed")

    assert wait_for(publish_until_done, 60.0, step=0.2), procs.log("explorer")[-3000:]
    assert info()["state"] == "max_moves" and info()["moves"] == 1, info()
    img = bubble.msg
    assert (img.height, img.width, img.encoding) == (31, 720, "32FC1")  # config/explore.yaml grid
    r = np.frombuffer(bytes(img.data), dtype="<f4").reshape(31, 720)
    horizon = r[-1]  # tilt 0: the wall at 4 m, except through the opening
    assert abs(float(np.nanmedian(horizon)) - 4.0) < 0.1
    assert np.isinf(horizon[0]) and np.isinf(horizon[-1])  # pan 0 looks out of the opening
    # It drove out through the opening, straight ahead.
    assert truth.msg.pose.pose.position.x - x0 > 1.0
    for t in (state, bubble, truth):
        t.close()
