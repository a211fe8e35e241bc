// Bindings for directions.hpp (wrapped by bubble_explore/directions.py).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "bubble/directions.hpp"

namespace bubble::py {

namespace {

// One row per direction, columns in the order of bubble_explore.directions.Direction (status
// as 0 accepted, 1 narrow, 2 inaccessible): a matrix crosses the boundary far faster than dicts.
Eigen::MatrixXd ToMatrix(const std::vector<Direction>& v) {
    Eigen::MatrixXd out(static_cast<Eigen::Index>(v.size()), 14);
    for (size_t i = 0; i < v.size(); ++i) {
        const Direction& d = v[i];
        out.row(static_cast<Eigen::Index>(i)) << d.pan, d.tilt, d.pan_index, d.tilt_index,
            d.extension_cells, d.extension, d.range, d.utility, d.width, d.component, d.piece,
            d.pieces, static_cast<int>(d.status), d.extension_row;
    }
    return out;
}

}  // namespace

void bind_directions(pybind11::module_& m) {
    namespace py = pybind11;
    py::class_<DirectionParams>(m, "_DirectionParams")
        .def(py::init<>())
        .def_readwrite("f_h", &DirectionParams::f_h)
        .def_readwrite("robot_width", &DirectionParams::robot_width)
        .def_readwrite("tau2", &DirectionParams::tau2)
        .def_readwrite("nu_star", &DirectionParams::nu_star)
        .def_readwrite("open_range", &DirectionParams::open_range)
        .def_property(
            "block_rule", [](const DirectionParams& p) { return static_cast<int>(p.block_rule); },
            [](DirectionParams& p, int v) {
                if (v != 0 && v != 1) throw std::invalid_argument("block_rule must be 0 or 1");
                p.block_rule = static_cast<BlockRule>(v);
            })
        .def_readwrite("sensor_height", &DirectionParams::sensor_height)
        .def_readwrite("step_height", &DirectionParams::step_height)
        .def_readwrite("connectivity", &DirectionParams::connectivity);

    m.def(
        "_find_directions",
        [](const BubbleGrid& grid, const Eigen::Ref<const Surface>& ranges,
           const DirectionParams& params,
           std::optional<py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>>
               traversable) {
            std::vector<std::uint8_t> trav;
            if (traversable) {
                if (traversable->ndim() != 1)
                    throw std::invalid_argument("traversable must be a 1-D array of flags");
                trav.assign(traversable->data(), traversable->data() + traversable->size());
            }
            auto* res = new DirectionsResult();
            py::capsule owner(res, [](void* p) { delete static_cast<DirectionsResult*>(p); });
            {
                py::gil_scoped_release release;
                *res = FindDirections(grid, ranges, params, traversable ? &trav : nullptr);
            }
            // The arrays view the result's buffers (no copies); the capsule frees it.
            const py::ssize_t nt = res->binary.rows(), np = res->binary.cols();
            auto view = [&](auto& m) {
                using T = std::remove_reference_t<decltype(*m.data())>;
                return py::array_t<T>({nt, np}, m.data(), owner);
            };
            py::dict out;
            out["tau1"] = py::array_t<double>({static_cast<py::ssize_t>(res->tau1.size())},
                                              res->tau1.data(), owner);
            out["explored"] = view(res->explored);
            out["blocked"] = view(res->blocked);
            out["binary"] = view(res->binary);
            out["labels"] = view(res->labels);
            out["num_components"] = res->num_components;
            out["horizon_row"] = res->horizon_row;
            out["open_range"] = res->open_range;
            out["sensor_height"] = res->sensor_height;
            out["directions"] = ToMatrix(res->directions);
            out["narrow"] = ToMatrix(res->narrow);
            out["inaccessible"] = ToMatrix(res->inaccessible);
            return out;
        },
        py::arg("grid"), py::arg("ranges"), py::arg("params"), py::arg("traversable") = py::none());
}

}  // namespace bubble::py
