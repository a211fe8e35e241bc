# The bubble-explore core. Works on its own: `cmake -S cpp -B build/cpp`.
cmake_minimum_required(VERSION 3.18)
project(bubble_core LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

get_filename_component(BUBBLE_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
list(APPEND CMAKE_MODULE_PATH "${BUBBLE_ROOT}/third_party")
include(BubbleDependencies)

# One .cpp per concept of the thesis; every file under src/ belongs to the core.
file(GLOB BUBBLE_CORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(bubble_core STATIC ${BUBBLE_CORE_SOURCES})
target_include_directories(bubble_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_compile_options(bubble_core PRIVATE -Wall -Wextra)
target_link_libraries(bubble_core PUBLIC Eigen3::Eigen bubble::pcl bubble::opencv bubble::embree)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory("${BUBBLE_ROOT}/tests/cpp" "${CMAKE_CURRENT_BINARY_DIR}/tests")
endif()
