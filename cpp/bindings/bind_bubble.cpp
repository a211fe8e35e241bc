// Bindings for bubble.hpp: BubbleGrid and Bubble (wrapped by bubble_explore/bubble.py).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <optional>

#include "bindings.hpp"
#include "bubble/bubble.hpp"

namespace py = pybind11;

namespace bubble::py {

namespace {

using Coeffs = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>;

// Bubble::deform's fixation, bound as _Deformation (the core takes it unpacked): the direction
// (pan, tilt, rad), the observed value and the bump's angular width epsilon (Appendix A).
struct Deformation {
    double pan;
    double tilt;
    double value;
    double epsilon;
};

}  // namespace

void bind_bubble(pybind11::module_& m) {
    namespace pyb = pybind11;
    pyb::class_<BubbleGrid>(m, "_BubbleGrid")
        .def(pyb::init<int, double, double, int>(), pyb::arg("n_pan"), pyb::arg("tilt_min"),
             pyb::arg("tilt_max"), pyb::arg("n_tilt"))
        .def_property_readonly("n_pan", &BubbleGrid::n_pan)
        .def_property_readonly("n_tilt", &BubbleGrid::n_tilt)
        .def_property_readonly("tilt_min", &BubbleGrid::tilt_min)
        .def_property_readonly("tilt_max", &BubbleGrid::tilt_max)
        .def_property_readonly("pan_step", &BubbleGrid::pan_step)
        .def_property_readonly("tilt_step", &BubbleGrid::tilt_step)
        .def_property_readonly("pans", &BubbleGrid::pans)
        .def_property_readonly("tilts", &BubbleGrid::tilts)
        .def("__eq__", &BubbleGrid::operator==);

    // A planar pose (x, y m, alpha rad): the bubble's base pose, a motion between two bubbles.
    pyb::class_<Pose2>(m, "_Pose2")
        .def(pyb::init([](double x, double y, double alpha) {
                 return Pose2{x, y, alpha};
             }),
             pyb::arg("x") = 0.0, pyb::arg("y") = 0.0, pyb::arg("alpha") = 0.0)
        .def_readonly("x", &Pose2::x)
        .def_readonly("y", &Pose2::y)
        .def_readonly("alpha", &Pose2::alpha);

    pyb::class_<Deformation>(m, "_Deformation")
        .def(pyb::init([](double pan, double tilt, double value, double epsilon) {
                 return Deformation{pan, tilt, value, epsilon};
             }),
             pyb::kw_only(), pyb::arg("pan"), pyb::arg("tilt"), pyb::arg("value"),
             pyb::arg("epsilon"))
        .def_readwrite("pan", &Deformation::pan)
        .def_readwrite("tilt", &Deformation::tilt)
        .def_readwrite("value", &Deformation::value)
        .def_readwrite("epsilon", &Deformation::epsilon);
    pyb::class_<Bubble>(m, "_Bubble")
        .def(pyb::init<const BubbleGrid&, const Surface&, Pose2>(), pyb::arg("grid"),
             pyb::arg("ranges"), pyb::arg("pose") = Pose2{})
        .def_static("sphere", &Bubble::sphere, pyb::arg("grid"), pyb::arg("rho0"))
        .def_static(
            "from_points",
            [](const Eigen::Ref<const Points>& points, const BubbleGrid& grid, double max_range,
               const std::optional<Points>& open_rays,
               const std::map<std::string, Eigen::VectorXd>& features) {
                pyb::gil_scoped_release release;
                return Bubble::from_points(points, grid, max_range,
                                           open_rays ? &*open_rays : nullptr, features);
            },
            pyb::arg("points"), pyb::arg("grid"), pyb::arg("max_range"),
            pyb::arg("open_rays") = std::nullopt,
            pyb::arg("features") = std::map<std::string, Eigen::VectorXd>{})
        .def_static(
            "from_fourier",
            [](const Coeffs& z, int h1, int h2, const BubbleGrid& grid) {
                if (z.rows() != (h1 + 1) * (h2 + 1))
                    throw std::invalid_argument("coeffs must have (h1 + 1) * (h2 + 1) rows");
                FourierCoefficients c{h1, h2, z};
                return Bubble::from_fourier(c, grid);
            },
            pyb::arg("z"), pyb::arg("h1"), pyb::arg("h2"), pyb::arg("grid"))
        .def_property_readonly("grid", &Bubble::grid)
        .def_property_readonly(
            "ranges", [](const Bubble& b) -> const Surface& { return b.ranges(); },
            pyb::return_value_policy::reference_internal)
        .def_property(
            "pose", [](const Bubble& b) { return b.pose(); }, &Bubble::set_pose)
        .def_property_readonly("channels", &Bubble::channels)
        .def("set_channel", &Bubble::set_channel, pyb::arg("name"), pyb::arg("values"))
        // {"points": (M, 3), "cells": (M,) row-major cell index of each point}.
        .def("to_points",
             [](const Bubble& b) {
                 std::vector<int> cells;
                 pyb::object points = pyb::cast(b.to_points(&cells));
                 return named({{"points", points},
                               {"cells", pyb::array_t<int>(static_cast<pyb::ssize_t>(cells.size()),
                                                           cells.data())}});
             })
        .def("rotated", &Bubble::rotated, pyb::arg("dalpha"))
        .def("resampled", &Bubble::resampled, pyb::arg("grid"))
        .def(
            "fourier",
            [](const Bubble& b, int h1, int h2) {
                FourierCoefficients c;
                {
                    pyb::gil_scoped_release release;
                    c = b.fourier(h1, h2);
                }
                return c.z;
            },
            pyb::arg("h1"), pyb::arg("h2"))
        .def(
            "deform",
            [](Bubble& b, const Deformation& d) { b.deform(d.pan, d.tilt, d.value, d.epsilon); },
            pyb::arg("deformation"));
}

}  // namespace bubble::py
