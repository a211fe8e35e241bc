#pragma once
// Declarations of the per-concept binding functions assembled in module.cpp.
#include <pybind11/pybind11.h>

#include <initializer_list>
#include <utility>

namespace bubble::py {
void bind_bubble(pybind11::module_& m);      // bind_bubble.cpp
void bind_terrain(pybind11::module_& m);     // bind_terrain.cpp
void bind_directions(pybind11::module_& m);  // bind_directions.cpp
void bind_alignment(pybind11::module_& m);   // bind_alignment.cpp
void bind_raycast(pybind11::module_& m);     // bind_raycast.cpp
void bind_openings(pybind11::module_& m);    // bind_openings.cpp
void bind_simd(pybind11::module_& m);        // bind_simd.cpp
void bind_bubble_pcd(pybind11::module_& m);  // bind_bubble_pcd.cpp (BUBBLE_WITH_PCL)
void bind_pcl_peer(pybind11::module_& m);    // bind_pcl_peer.cpp (BUBBLE_WITH_PCL)

// Results of several arrays are dicts of named arrays (cpp/README.md, "Bindings").
inline pybind11::dict named(std::initializer_list<std::pair<const char*, pybind11::object>> items) {
    pybind11::dict out;
    for (const auto& [name, value] : items) out[name] = value;
    return out;
}
}  // namespace bubble::py
