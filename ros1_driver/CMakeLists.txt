# Only for building inside a catkin workspace; with ROS_PACKAGE_PATH pointing at this folder
# rosrun/roslaunch need no build at all (the nodes are scripts over the bubble_explore package).
cmake_minimum_required(VERSION 3.10)
project(bubble_explore_driver)
find_package(catkin REQUIRED)
catkin_package()
catkin_install_python(PROGRAMS scripts/jaguar_base scripts/hokuyo scripts/explorer scripts/emulator
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch config rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
