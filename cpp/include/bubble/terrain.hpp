#pragma once
// Local terrain mapping from bubble surfaces (thesis chapter 2): the local slope map s_x(f1) =
// [theta, lambda1] per pan direction (2.3) and the local terrain map delta X = [delta c, delta z]
// per bubble point (2.4).
//
// Geometry. The sensor sits at height h above the plane the robot stands on. A cell (f1, f2) with
// range rho is a point at horizontal distance d = rho cos f2 and height z = h + rho sin f2 above
// that plane (after levelling by the robot's pitch and roll). Per pan, the terrain is modelled by
// two planes (Figure 2.1): the ground z = 0 for d < lambda1, then the sloped line
// z = tan(theta) (d - lambda1). theta > 0 is a ramp (rho < h / |sin f2| beyond f2*, eq 2.2),
// theta < 0 an incline (rho > h / |sin f2|). Instead of the thesis' per-ray triangles (2.3-2.21)
// the model is fitted to each pan's (d, z) profile: an exhaustive breakpoint search (points before
// the break on the ground, after it on one straight line, lambda1 where that line meets the
// ground), then re-weighted by the range-noise variance of each point's height residual, which is
// the maximum-likelihood line under range noise. On noise-free data the fit is exact.
#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

#include "bubble/bubble.hpp"

namespace bubble {

enum class SlopeKind : std::int8_t { kUnknown = 0, kFlat = 1, kRamp = 2, kIncline = 3 };

// Robot attitude when the bubble was taken (from an IMU), radians. The bubble is levelled by
// p_level = Ry(pitch) Rx(roll) p_sensor (REP-103: pitch > 0 tilts the nose down).
struct Attitude {
    double pitch = 0.0;
    double roll = 0.0;
};

struct SlopeOptions {
    // Only rays looking down more than this are used (f2 < max_tilt, the thesis' f_H), rad.
    double max_tilt = 0.0;
    // Points farther than this (horizontal, m) are ignored.
    double max_distance = std::numeric_limits<double>::infinity();
    // Standard deviation of the range noise (m); sets the flat-vs-sloped test. Values below
    // 1 mm are raised to 1 mm.
    double range_noise = 0.01;
    // A sloped fit must explain at least this many noise variances more than the flat model.
    double min_gain = 25.0;
    // |theta| below this is reported flat, rad.
    double min_slope = 0.5 * M_PI / 180.0;
    // Fewest valid points in a pan (fewer: unknown) and on the sloped line.
    int min_points = 3;
    // Re-weighting passes of the breakpoint search (0: unweighted least squares).
    int reweight_passes = 2;
    // Per-tilt slopes (2.11) only for points at least this far beyond lambda1, m.
    double tilt_slope_min_run = 0.05;
    // Threads sharing the pans (1: the calling thread only; results do not depend on it).
    int n_threads = 1;
};

// Ranges of shape (n_tilt, n_pan); a Surface or a mapped array (no copy).
using RangesRef = Eigen::Ref<const Surface>;

struct SlopeMap {
    std::vector<SlopeKind> kind;  // per pan
    Eigen::VectorXd theta;        // signed slope, rad (> 0 ramp, < 0 incline, 0 flat, NaN unknown)
    Eigen::VectorXd lambda1;      // distance to the slope start, m (+inf flat, NaN unknown)
    Eigen::VectorXd f2_star;      // critical tilt -atan(h / lambda1), rad (NaN flat or unknown)
    Eigen::VectorXd rms;          // rms height residual of the two-plane fit, m
    Eigen::VectorXi n_points;     // valid points used per pan
    Surface tilt_theta;           // per-tilt slope (2.11) at each cell beyond lambda1, else NaN
};

// Slope map of a bubble whose sensor is `sensor_height` above the ground (> 0, else
// std::invalid_argument). NaN and +inf cells are skipped; a pan with fewer than
// options.min_points usable downward cells is kUnknown with NaN numbers.
SlopeMap slope_map(const Bubble& bubble, double sensor_height, const SlopeOptions& options = {},
                   const Attitude& attitude = {});
SlopeMap slope_map(const RangesRef& ranges, const BubbleGrid& grid, double sensor_height,
                   const SlopeOptions& options = {}, const Attitude& attitude = {});

// The local terrain map (2.22-2.26), each (n_tilt, n_pan). dc_x, dc_y: base displacement to the
// bubble point in the levelled robot frame (REP-103, x forward); dc = |delta c| = levelled
// rho cos f2 (= lambda1 + lambda2 of 2.23/2.25); dz: relative elevation from the slope map,
// 0 before lambda1 and tan(theta) (dc - lambda1) beyond; dz_measured: the point's own height
// h + rho sin f2. Cells without a finite range, and pans of unknown kind (dz), are NaN.
struct ElevationMap {
    Surface dc_x, dc_y, dc, dz, dz_measured;
};

ElevationMap elevation_map(const Bubble& bubble, const SlopeMap& slopes, double sensor_height,
                           const Attitude& attitude = {}, int n_threads = 1);
ElevationMap elevation_map(const RangesRef& ranges, const BubbleGrid& grid, const SlopeMap& slopes,
                           double sensor_height, const Attitude& attitude = {}, int n_threads = 1);

// Ranges a level sensor at height h would measure in the two-plane world of (theta, lambda1) per
// pan (the compact form, 2 N1 numbers); +inf where a ray misses (incline steeper than the ray,
// or a ray at or above the horizon over flat ground). NaN theta gives NaN.
Surface two_plane_ranges(const BubbleGrid& grid, const Eigen::VectorXd& theta,
                         const Eigen::VectorXd& lambda1, double sensor_height);

}  // namespace bubble
