#include "bubble/raycast.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace bubble {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void throw_device_error(RTCDevice device, const char* what) {
    const RTCError code = rtcGetDeviceError(device);
    if (code != RTC_ERROR_NONE) {
        std::ostringstream err;
        err << "RayCaster: Embree failed in " << what << " (error " << static_cast<int>(code)
            << ")";
        throw std::runtime_error(err.str());
    }
}

// Runs body(begin, end) on n_threads contiguous chunks of [0, n).
template <typename Body>
void parallel_for(std::int64_t n, int n_threads, Body body) {
    if (n_threads <= 0)
        n_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    const std::int64_t min_chunk = 2048;
    n_threads = static_cast<int>(
        std::min<std::int64_t>(n_threads, std::max<std::int64_t>(1, n / min_chunk)));
    if (n_threads <= 1) {
        body(std::int64_t{0}, n);
        return;
    }
    std::vector<std::thread> workers;
    const std::int64_t chunk = (n + n_threads - 1) / n_threads;
    for (int t = 0; t < n_threads; ++t) {
        const std::int64_t begin = t * chunk, end = std::min(n, begin + chunk);
        if (begin >= end) break;
        workers.emplace_back([=] { body(begin, end); });
    }
    for (auto& w : workers) w.join();
}

void check_rays(const Points& origins, const Points& directions, const char* second) {
    if (origins.rows() != 1 && origins.rows() != directions.rows()) {
        std::ostringstream err;
        err << "RayCaster: origins must have 1 row or as many rows as " << second << " ("
            << directions.rows() << "), got " << origins.rows();
        throw std::invalid_argument(err.str());
    }
    if (!origins.allFinite()) throw std::invalid_argument("RayCaster: origins must be finite");
}

}  // namespace

struct RayCaster::Impl {
    RTCDevice device = nullptr;
    RTCScene scene = nullptr;
    std::int64_t n_vertices = 0;
    std::int64_t n_triangles = 0;

    ~Impl() {
        if (scene) rtcReleaseScene(scene);
        if (device) rtcReleaseDevice(device);
    }

    // Traces one ray; returns its range (kInf when nothing within max_range) and the primitive.
    double trace(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double max_range,
                 int* prim) const {
        const double norm = direction.norm();
        *prim = -1;
        if (!(norm > 0.0) || !std::isfinite(norm)) return kNaN;
        const Eigen::Vector3d d = direction / norm;
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        RTCRayHit rh;
        rh.ray.org_x = static_cast<float>(origin.x());
        rh.ray.org_y = static_cast<float>(origin.y());
        rh.ray.org_z = static_cast<float>(origin.z());
        rh.ray.dir_x = static_cast<float>(d.x());
        rh.ray.dir_y = static_cast<float>(d.y());
        rh.ray.dir_z = static_cast<float>(d.z());
        rh.ray.tnear = 0.0f;
        rh.ray.tfar = std::isfinite(max_range) ? static_cast<float>(max_range)
                                               : std::numeric_limits<float>::infinity();
        rh.ray.time = 0.0f;
        rh.ray.mask = 0xFFFFFFFFu;
        rh.ray.id = 0;
        rh.ray.flags = 0;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(scene, &context, &rh);
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return kInf;
        *prim = static_cast<int>(rh.hit.primID);
        return static_cast<double>(rh.ray.tfar);
    }
};

RayCaster::RayCaster(const Points& vertices, const Triangles& triangles)
    : impl_(std::make_unique<Impl>()) {
    if (vertices.rows() == 0) throw std::invalid_argument("RayCaster: vertices must not be empty");
    if (triangles.rows() == 0) {
        throw std::invalid_argument("RayCaster: triangles must not be empty");
    }
    if (!vertices.allFinite()) throw std::invalid_argument("RayCaster: vertices must be finite");
    if (triangles.minCoeff() < 0 || triangles.maxCoeff() >= vertices.rows()) {
        std::ostringstream err;
        err << "RayCaster: triangles must index vertices in [0, " << vertices.rows()
            << "), got indices in [" << triangles.minCoeff() << ", " << triangles.maxCoeff() << "]";
        throw std::invalid_argument(err.str());
    }
    impl_->n_vertices = vertices.rows();
    impl_->n_triangles = triangles.rows();
    impl_->device = rtcNewDevice(nullptr);
    if (!impl_->device) throw std::runtime_error("RayCaster: Embree could not create a device");
    impl_->scene = rtcNewScene(impl_->device);
    // Robust traversal: rays through shared edges and vertices do not slip between triangles.
    rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                          RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                          static_cast<size_t>(vertices.rows())));
    auto* idx = static_cast<unsigned*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                3 * sizeof(unsigned), static_cast<size_t>(triangles.rows())));
    if (!v || !idx) {
        rtcReleaseGeometry(geom);
        throw_device_error(impl_->device, "rtcSetNewGeometryBuffer");
        throw std::runtime_error("RayCaster: Embree could not allocate the mesh buffers");
    }
    for (Eigen::Index i = 0; i < vertices.rows(); ++i) {
        for (int c = 0; c < 3; ++c) v[3 * i + c] = static_cast<float>(vertices(i, c));
    }
    for (Eigen::Index i = 0; i < triangles.rows(); ++i) {
        for (int c = 0; c < 3; ++c) idx[3 * i + c] = static_cast<unsigned>(triangles(i, c));
    }
    rtcCommitGeometry(geom);
    rtcAttachGeometry(impl_->scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(impl_->scene);
    throw_device_error(impl_->device, "rtcCommitScene");
}

RayCaster::~RayCaster() = default;
RayCaster::RayCaster(RayCaster&&) noexcept = default;
RayCaster& RayCaster::operator=(RayCaster&&) noexcept = default;

std::int64_t RayCaster::n_vertices() const { return impl_->n_vertices; }
std::int64_t RayCaster::n_triangles() const { return impl_->n_triangles; }

Eigen::VectorXd RayCaster::cast(const Points& origins, const Points& directions, double max_range,
                                int n_threads) const {
    return cast(origins, directions, max_range, nullptr, n_threads);
}

Eigen::VectorXd RayCaster::cast(const Points& origins, const Points& directions, double max_range,
                                Eigen::VectorXi* triangle_ids, int n_threads) const {
    if (!(max_range > 0.0)) {
        std::ostringstream err;
        err << "RayCaster: max_range must be > 0, got " << max_range;
        throw std::invalid_argument(err.str());
    }
    check_rays(origins, directions, "directions");
    const std::int64_t n = directions.rows();
    Eigen::VectorXd ranges(n);
    if (triangle_ids) triangle_ids->resize(n);
    const bool shared = origins.rows() == 1;
    parallel_for(n, n_threads, [&](std::int64_t begin, std::int64_t end) {
        for (std::int64_t i = begin; i < end; ++i) {
            int prim = -1;
            const Eigen::Vector3d o = origins.row(shared ? 0 : i).transpose();
            ranges[i] = impl_->trace(o, directions.row(i).transpose(), max_range, &prim);
            if (triangle_ids) (*triangle_ids)[i] = prim;
        }
    });
    return ranges;
}

Surface RayCaster::cast_bubble(const BubbleGrid& grid, const Eigen::Matrix4d& world_from_sensor,
                               double max_range, int n_threads) const {
    if (!world_from_sensor.allFinite()) {
        throw std::invalid_argument("RayCaster: world_from_sensor must be finite");
    }
    const Eigen::Matrix3d rotation = world_from_sensor.topLeftCorner<3, 3>();
    const int n_tilt = grid.n_tilt(), n_pan = grid.n_pan();
    Points directions(static_cast<Eigen::Index>(n_tilt) * n_pan, 3);
    for (int j = 0; j < n_tilt; ++j) {
        for (int k = 0; k < n_pan; ++k) {
            directions.row(static_cast<Eigen::Index>(j) * n_pan + k) =
                (rotation * grid.direction(j, k)).transpose();
        }
    }
    Points origin(1, 3);
    origin.row(0) = world_from_sensor.topRightCorner<3, 1>().transpose();
    const Eigen::VectorXd ranges = cast(origin, directions, max_range, n_threads);
    Surface out(n_tilt, n_pan);
    for (int j = 0; j < n_tilt; ++j) {
        for (int k = 0; k < n_pan; ++k)
            out(j, k) = ranges[static_cast<Eigen::Index>(j) * n_pan + k];
    }
    return out;
}

Eigen::Matrix<bool, Eigen::Dynamic, 1> RayCaster::visible(const Points& origins,
                                                          const Points& targets, double tolerance,
                                                          int n_threads) const {
    if (!(tolerance >= 0.0)) {
        std::ostringstream err;
        err << "RayCaster: tolerance must be >= 0, got " << tolerance;
        throw std::invalid_argument(err.str());
    }
    check_rays(origins, targets, "targets");
    if (!targets.allFinite()) throw std::invalid_argument("RayCaster: targets must be finite");
    const std::int64_t n = targets.rows();
    Eigen::Matrix<bool, Eigen::Dynamic, 1> out(n);
    const bool shared = origins.rows() == 1;
    parallel_for(n, n_threads, [&](std::int64_t begin, std::int64_t end) {
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        for (std::int64_t i = begin; i < end; ++i) {
            const Eigen::Vector3d o = origins.row(shared ? 0 : i).transpose();
            const Eigen::Vector3d seg = targets.row(i).transpose() - o;
            const double length = seg.norm();
            if (length <= tolerance) {
                out[i] = true;
                continue;
            }
            const Eigen::Vector3d d = seg / length;
            RTCRay ray;
            ray.org_x = static_cast<float>(o.x());
            ray.org_y = static_cast<float>(o.y());
            ray.org_z = static_cast<float>(o.z());
            ray.dir_x = static_cast<float>(d.x());
            ray.dir_y = static_cast<float>(d.y());
            ray.dir_z = static_cast<float>(d.z());
            ray.tnear = 0.0f;
            ray.tfar = static_cast<float>(length - tolerance);
            ray.time = 0.0f;
            ray.mask = 0xFFFFFFFFu;
            ray.id = 0;
            ray.flags = 0;
            rtcOccluded1(impl_->scene, &context, &ray);
            // Embree sets tfar to -inf when the segment is blocked.
            out[i] = ray.tfar >= 0.0f;
        }
    });
    return out;
}

}  // namespace bubble
