#pragma once
// The simulator's ray caster: one triangle mesh world, Embree 3 underneath. Ranges are in metres
// along unit directions; +inf = no hit within max_range. Every call is deterministic: each ray is
// traced on its own, so the answer does not depend on the thread count or the ray order.
#include <Eigen/Core>
#include <cstdint>
#include <memory>

#include "bubble/bubble.hpp"

namespace bubble {

// (M, 3) vertex indices, one triangle per row.
using Triangles = Eigen::Matrix<std::int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

class RayCaster {
  public:
    // vertices (N, 3) metres, triangles (M, 3) indices into vertices. Throws
    // std::invalid_argument naming the argument if a vertex is not finite, an index is out of
    // range, or either array is empty.
    RayCaster(const Points& vertices, const Triangles& triangles);
    ~RayCaster();
    RayCaster(const RayCaster&) = delete;
    RayCaster& operator=(const RayCaster&) = delete;
    RayCaster(RayCaster&&) noexcept;
    RayCaster& operator=(RayCaster&&) noexcept;

    // One range per ray. origins is (N, 3) or (1, 3) (shared by every ray); directions (N, 3)
    // need not be unit (they are normalised; the range is along the unit direction). A zero or
    // non-finite direction gives NaN. n_threads <= 0 uses every hardware thread.
    Eigen::VectorXd cast(const Points& origins, const Points& directions, double max_range,
                         int n_threads = 1) const;

    // Same as cast, also returning the index of the triangle hit (-1 for no hit).
    Eigen::VectorXd cast(const Points& origins, const Points& directions, double max_range,
                         Eigen::VectorXi* triangle_ids, int n_threads = 1) const;

    // A whole bubble in one call: the ray of cell (j, k) leaves the sensor origin along
    // R * grid.direction(j, k), with world_from_sensor = [R | t]. Returns (n_tilt, n_pan) ranges.
    Surface cast_bubble(const BubbleGrid& grid, const Eigen::Matrix4d& world_from_sensor,
                        double max_range, int n_threads = 1) const;

    // true where the straight segment from origins[i] (or the shared origin) to targets[i] is
    // free of triangles, ignoring the last `tolerance` metres before the target (so a target
    // lying on a surface counts as visible).
    Eigen::Matrix<bool, Eigen::Dynamic, 1> visible(const Points& origins, const Points& targets,
                                                   double tolerance, int n_threads = 1) const;

    std::int64_t n_vertices() const;
    std::int64_t n_triangles() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace bubble
