// Bindings for openings.hpp (wrapped by bubble_explore/explorer.py: obstacle_mask, free_ranges).
#include <pybind11/numpy.h>

#include <stdexcept>

#include "bindings.hpp"
#include "bubble/openings.hpp"

namespace bubble::py {

void bind_openings(pybind11::module_& m) {
    namespace pyb = pybind11;
    using Arr = pyb::array_t<double, pyb::array::c_style | pyb::array::forcecast>;
    m.def(
        "_obstacle_mask",
        [](Arr ranges, Arr tilt, Arr cos_tilt, Arr sin_tilt, double sensor_height, double max_step,
           double slope) {
            if (ranges.ndim() != 2) throw std::invalid_argument("ranges: expected (n_tilt, n_pan)");
            const auto nt = static_cast<std::size_t>(ranges.shape(0));
            const auto np_ = static_cast<std::size_t>(ranges.shape(1));
            if (static_cast<std::size_t>(tilt.size()) != nt ||
                static_cast<std::size_t>(cos_tilt.size()) != nt ||
                static_cast<std::size_t>(sin_tilt.size()) != nt)
                throw std::invalid_argument("tilt, cos_tilt, sin_tilt: expected one per row");
            pyb::array_t<bool> mask({ranges.shape(0), ranges.shape(1)});
            pyb::array_t<double> profile(ranges.shape(1));
            {
                pyb::gil_scoped_release release;
                ObstacleMask(ranges.data(), nt, np_, tilt.data(), cos_tilt.data(), sin_tilt.data(),
                             sensor_height, max_step, slope,
                             reinterpret_cast<std::uint8_t*>(mask.mutable_data()),
                             profile.mutable_data());
            }
            return pyb::make_tuple(mask, profile);
        },
        pyb::arg("ranges"), pyb::arg("tilt"), pyb::arg("cos_tilt"), pyb::arg("sin_tilt"),
        pyb::arg("sensor_height"), pyb::arg("max_step"), pyb::arg("slope"));
    m.def(
        "_free_ranges",
        [](Arr pans, Arr d, Arr pg, double half_width) {
            if (d.size() != pg.size()) throw std::invalid_argument("d, pg: expected equal sizes");
            std::vector<double> out;
            {
                pyb::gil_scoped_release release;
                out = FreeRanges(pans.data(), static_cast<std::size_t>(pans.size()), d.data(),
                                 pg.data(), static_cast<std::size_t>(d.size()), half_width);
            }
            return pyb::array_t<double>(static_cast<pyb::ssize_t>(out.size()), out.data());
        },
        pyb::arg("pans"), pyb::arg("d"), pyb::arg("pg"), pyb::arg("half_width"));
}

}  // namespace bubble::py
