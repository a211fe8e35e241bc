// Bindings for directions.hpp (wrapped by bubble_explore/directions.py).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "bubble/directions.hpp"

namespace bubble::py {

namespace {

pybind11::dict ToDict(const Direction& d) {
    pybind11::dict out;
    out["pan"] = d.pan;
    out["tilt"] = d.tilt;
    out["pan_index"] = d.pan_index;
    out["tilt_index"] = d.tilt_index;
    out["extension_cells"] = d.extension_cells;
    out["extension"] = d.extension;
    out["range"] = d.range;
    out["utility"] = d.utility;
    out["width"] = d.width;
    out["component"] = d.component;
    out["piece"] = d.piece;
    out["pieces"] = d.pieces;
    out["status"] = static_cast<int>(d.status);
    return out;
}

pybind11::list ToList(const std::vector<Direction>& v) {
    pybind11::list out;
    for (const auto& d : v) out.append(ToDict(d));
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
            DirectionsResult res;
            {
                py::gil_scoped_release release;
                res = FindDirections(grid, Surface(ranges), params, traversable ? &trav : nullptr);
            }
            py::dict out;
            out["tau1"] = res.tau1;
            out["explored"] = res.explored;
            out["blocked"] = res.blocked;
            out["binary"] = res.binary;
            out["labels"] = res.labels;
            out["num_components"] = res.num_components;
            out["horizon_row"] = res.horizon_row;
            out["open_range"] = res.open_range;
            out["sensor_height"] = res.sensor_height;
            out["directions"] = ToList(res.directions);
            out["narrow"] = ToList(res.narrow);
            out["inaccessible"] = ToList(res.inaccessible);
            return out;
        },
        py::arg("grid"), py::arg("ranges"), py::arg("params"), py::arg("traversable") = py::none());
}

}  // namespace bubble::py
