#pragma once
// Declarations of the per-concept binding functions assembled in module.cpp.
#include <pybind11/pybind11.h>

namespace bubble::py {
void bind_bubble(pybind11::module_& m);
}  // namespace bubble::py
