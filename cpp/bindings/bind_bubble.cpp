// Bindings for bubble.hpp: BubbleGrid and Bubble (wrapped by bubble_explore/bubble.py).
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "bubble/bubble.hpp"

namespace py = pybind11;

namespace bubble::py {

void bind_bubble(pybind11::module_& m) {
    pybind11::class_<BubbleGrid>(m, "_BubbleGrid")
        .def(pybind11::init<int, double, double, int>(), pybind11::arg("n_pan"),
             pybind11::arg("tilt_min"), pybind11::arg("tilt_max"), pybind11::arg("n_tilt"))
        .def_property_readonly("n_pan", &BubbleGrid::n_pan)
        .def_property_readonly("n_tilt", &BubbleGrid::n_tilt)
        .def_property_readonly("tilt_min", &BubbleGrid::tilt_min)
        .def_property_readonly("tilt_max", &BubbleGrid::tilt_max)
        .def_property_readonly("pan_step", &BubbleGrid::pan_step)
        .def_property_readonly("tilt_step", &BubbleGrid::tilt_step)
        .def_property_readonly("pans", &BubbleGrid::pans)
        .def_property_readonly("tilts", &BubbleGrid::tilts)
        .def("__eq__", &BubbleGrid::operator==);
}

}  // namespace bubble::py
