# The one Python module, bubble_explore._core: thin conversions around the core.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(FATAL_ERROR "bubble-explore's bindings need pybind11: `pip install pybind11` in the "
                      "virtual environment (make setup does this).")
endif()

file(GLOB BUBBLE_BINDING_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
pybind11_add_module(_core ${BUBBLE_BINDING_SOURCES})
target_link_libraries(_core PRIVATE bubble_core)

if(SKBUILD)
  install(TARGETS _core LIBRARY DESTINATION bubble_explore)
else()
  # Development build (make setup): place the module beside the Python sources, which the
  # virtual environment sees through a .pth file.
  add_custom_command(TARGET _core POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E copy_if_different $<TARGET_FILE:_core>
            "${PROJECT_SOURCE_DIR}/python/bubble_explore/$<TARGET_FILE_NAME:_core>")
endif()
