// Bindings for raycast.hpp (wrapped by bubble_explore/sim/mesh.py).
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <utility>

#include "bindings.hpp"
#include "bubble/raycast.hpp"

namespace bubble::py {

void bind_raycast(pybind11::module_& m) {
    namespace pyb = pybind11;
    pyb::class_<RayCaster>(m, "_RayCaster")
        .def(pyb::init<const Points&, const Triangles&>(), pyb::arg("vertices"),
             pyb::arg("triangles"))
        // {"ranges": (N,), "ids": (N,) triangle hit, -1 for none}
        .def(
            "cast",
            [](const RayCaster& self, const Points& origins, const Points& directions,
               double max_range, int n_threads) {
                Eigen::VectorXi ids;
                Eigen::VectorXd ranges;
                {
                    pyb::gil_scoped_release release;
                    ranges = self.cast(origins, directions, max_range, &ids, n_threads);
                }
                return named(
                    {{"ranges", pyb::cast(std::move(ranges))}, {"ids", pyb::cast(std::move(ids))}});
            },
            pyb::arg("origins"), pyb::arg("directions"), pyb::arg("max_range"),
            pyb::arg("n_threads") = 1)
        .def(
            "cast_bubble",
            [](const RayCaster& self, const BubbleGrid& grid, const Eigen::Matrix4d& pose,
               double max_range, int n_threads) {
                pyb::gil_scoped_release release;
                return self.cast_bubble(grid, pose, max_range, n_threads);
            },
            pyb::arg("grid"), pyb::arg("world_from_sensor"), pyb::arg("max_range"),
            pyb::arg("n_threads") = 1)
        .def(
            "visible",
            [](const RayCaster& self, const Points& origins, const Points& targets,
               double tolerance, int n_threads) {
                pyb::gil_scoped_release release;
                return self.visible(origins, targets, tolerance, n_threads);
            },
            pyb::arg("origins"), pyb::arg("targets"), pyb::arg("tolerance"),
            pyb::arg("n_threads") = 1)
        .def_property_readonly("n_vertices", &RayCaster::n_vertices)
        .def_property_readonly("n_triangles", &RayCaster::n_triangles);
}

}  // namespace bubble::py
