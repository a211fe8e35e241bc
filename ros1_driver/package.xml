<?xml version="1.0"?>
<package format="2">
  <name>bubble_explore_driver</name>
  <version>0.1.0</version>
  <description>
    ROS 1 driver for bubble-explore: the Dr Robot Jaguar V2 base (UDP), the Hokuyo URG-04LX laser
    (SCIP 2.0 over TCP), and the bubble space explorer. The protocol code and the exploration logic
    live in the Python package bubble_explore; the nodes here only convert messages and wire topics.
  </description>
  <maintainer email="bubble-explore@example.org">bubble-explore</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>rosbag</exec_depend>
</package>
