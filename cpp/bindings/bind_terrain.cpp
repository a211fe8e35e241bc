// Bindings for terrain.hpp (wrapped by bubble_explore/terrain.py). The grid crosses as its four
// numbers so this module does not depend on how BubbleGrid is bound.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <stdexcept>

#include "bindings.hpp"
#include "bubble/terrain.hpp"

namespace bubble::py {

namespace {

namespace pyb = pybind11;
using RangesRef = Eigen::Ref<const Surface>;

SlopeMap slopes_from(const pyb::array_t<std::int8_t>& kind, const Eigen::VectorXd& theta,
                     const Eigen::VectorXd& lambda1) {
    SlopeMap s;
    const auto k = kind.unchecked<1>();
    s.kind.resize(k.shape(0));
    for (pyb::ssize_t i = 0; i < k.shape(0); ++i) {
        if (k(i) < 0 || k(i) > 3) throw std::invalid_argument("kind codes must be 0..3");
        s.kind[i] = static_cast<SlopeKind>(k(i));
    }
    s.theta = theta;
    s.lambda1 = lambda1;
    return s;
}

}  // namespace

void bind_terrain(pybind11::module_& m) {
    m.def(
        "_slope_map",
        [](const RangesRef& ranges, int n_pan, double tilt_min, double tilt_max, int n_tilt,
           double sensor_height, double pitch, double roll, double max_tilt, double max_distance,
           double range_noise, double min_gain, double min_slope, int min_points,
           int reweight_passes, double tilt_slope_min_run, int n_threads) {
            const BubbleGrid grid(n_pan, tilt_min, tilt_max, n_tilt);
            SlopeOptions opt;
            opt.max_tilt = max_tilt;
            opt.max_distance = max_distance;
            opt.range_noise = range_noise;
            opt.min_gain = min_gain;
            opt.min_slope = min_slope;
            opt.min_points = min_points;
            opt.reweight_passes = reweight_passes;
            opt.tilt_slope_min_run = tilt_slope_min_run;
            opt.n_threads = n_threads;
            SlopeMap s;
            {
                pyb::gil_scoped_release release;
                s = slope_map(ranges, grid, sensor_height, opt, Attitude{pitch, roll});
            }
            pyb::array_t<std::int8_t> kind(static_cast<pyb::ssize_t>(s.kind.size()));
            auto kv = kind.mutable_unchecked<1>();
            for (size_t i = 0; i < s.kind.size(); ++i) kv(i) = static_cast<std::int8_t>(s.kind[i]);
            pyb::dict out;
            out["kind"] = kind;
            // Moved out: numpy takes over the buffers without copying.
            out["theta"] = pyb::cast(std::move(s.theta));
            out["lambda1"] = pyb::cast(std::move(s.lambda1));
            out["f2_star"] = pyb::cast(std::move(s.f2_star));
            out["rms"] = pyb::cast(std::move(s.rms));
            out["n_points"] = pyb::cast(std::move(s.n_points));
            out["tilt_theta"] = pyb::cast(std::move(s.tilt_theta));
            return out;
        },
        pyb::arg("ranges"), pyb::arg("n_pan"), pyb::arg("tilt_min"), pyb::arg("tilt_max"),
        pyb::arg("n_tilt"), pyb::arg("sensor_height"), pyb::arg("pitch"), pyb::arg("roll"),
        pyb::arg("max_tilt"), pyb::arg("max_distance"), pyb::arg("range_noise"),
        pyb::arg("min_gain"), pyb::arg("min_slope"), pyb::arg("min_points"),
        pyb::arg("reweight_passes"), pyb::arg("tilt_slope_min_run"), pyb::arg("n_threads") = 1);

    m.def(
        "_elevation_map",
        [](const RangesRef& ranges, int n_pan, double tilt_min, double tilt_max, int n_tilt,
           const pyb::array_t<std::int8_t>& kind, const Eigen::VectorXd& theta,
           const Eigen::VectorXd& lambda1, double sensor_height, double pitch, double roll,
           int n_threads) {
            const BubbleGrid grid(n_pan, tilt_min, tilt_max, n_tilt);
            const SlopeMap s = slopes_from(kind, theta, lambda1);
            ElevationMap e;
            {
                pyb::gil_scoped_release release;
                e = elevation_map(ranges, grid, s, sensor_height, Attitude{pitch, roll}, n_threads);
            }
            pyb::dict out;
            out["dc_x"] = pyb::cast(std::move(e.dc_x));
            out["dc_y"] = pyb::cast(std::move(e.dc_y));
            out["dc"] = pyb::cast(std::move(e.dc));
            out["dz"] = pyb::cast(std::move(e.dz));
            out["dz_measured"] = pyb::cast(std::move(e.dz_measured));
            return out;
        },
        pyb::arg("ranges"), pyb::arg("n_pan"), pyb::arg("tilt_min"), pyb::arg("tilt_max"),
        pyb::arg("n_tilt"), pyb::arg("kind"), pyb::arg("theta"), pyb::arg("lambda1"),
        pyb::arg("sensor_height"), pyb::arg("pitch"), pyb::arg("roll"), pyb::arg("n_threads") = 1);

    m.def(
        "_two_plane_ranges",
        [](int n_pan, double tilt_min, double tilt_max, int n_tilt, const Eigen::VectorXd& theta,
           const Eigen::VectorXd& lambda1, double sensor_height) {
            const BubbleGrid grid(n_pan, tilt_min, tilt_max, n_tilt);
            return two_plane_ranges(grid, theta, lambda1, sensor_height);
        },
        pyb::arg("n_pan"), pyb::arg("tilt_min"), pyb::arg("tilt_max"), pyb::arg("n_tilt"),
        pyb::arg("theta"), pyb::arg("lambda1"), pyb::arg("sensor_height"));
}

}  // namespace bubble::py
