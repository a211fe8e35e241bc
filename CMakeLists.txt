cmake_minimum_required(VERSION 3.18)
project(bubble_explore VERSION 0.1.0 LANGUAGES CXX)

option(BUILD_TESTING "Build the GoogleTest suite (tests/cpp)" ON)
option(BUILD_PYTHON_BINDINGS "Build the pybind11 module bubble_explore._core" ON)

if(BUILD_TESTING)
  enable_testing()
endif()

# The core: a static library with no Python and no ROS in it.
add_subdirectory(cpp)

if(BUILD_PYTHON_BINDINGS)
  add_subdirectory(cpp/bindings)
endif()
