#include "bubble/terrain.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace bubble {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// Smallest |sin f2 - tan(theta) cos f2| used in a weight: rays grazing the surface.
constexpr double kGrazeFloor = 0.01;

void check_inputs(const RangesRef& ranges, const BubbleGrid& grid, double sensor_height) {
    if (!(sensor_height > 0.0) || !std::isfinite(sensor_height)) {
        std::ostringstream err;
        err << "sensor_height must be a positive finite height in metres, got " << sensor_height;
        throw std::invalid_argument(err.str());
    }
    if (ranges.rows() != grid.n_tilt() || ranges.cols() != grid.n_pan()) {
        std::ostringstream err;
        err << "ranges must have shape (n_tilt, n_pan) = (" << grid.n_tilt() << ", " << grid.n_pan()
            << "), got (" << ranges.rows() << ", " << ranges.cols() << ")";
        throw std::invalid_argument(err.str());
    }
}

// Levelling rotation Ry(pitch) Rx(roll).
Eigen::Matrix3d level_rotation(const Attitude& a) {
    const double cp = std::cos(a.pitch), sp = std::sin(a.pitch);
    const double cr = std::cos(a.roll), sr = std::sin(a.roll);
    Eigen::Matrix3d ry, rx;
    ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
    rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
    return ry * rx;
}

// Levelled unit ray directions, computed on the fly from per-pan and per-tilt tables.
class LevelRays {
  public:
    LevelRays(const BubbleGrid& grid, const Attitude& att)
        : r_(level_rotation(att)),
          identity_(att.pitch == 0.0 && att.roll == 0.0),
          c1_(grid.n_pan()),
          s1_(grid.n_pan()),
          c2_(grid.n_tilt()),
          s2_(grid.n_tilt()) {
        for (int k = 0; k < grid.n_pan(); ++k) {
            c1_[k] = std::cos(grid.pan(k));
            s1_[k] = std::sin(grid.pan(k));
        }
        for (int j = 0; j < grid.n_tilt(); ++j) {
            c2_[j] = std::cos(grid.tilt(j));
            s2_[j] = std::sin(grid.tilt(j));
        }
    }

    // (x, y, z, sqrt(x^2 + y^2)) of cell (j, k).
    void operator()(int j, int k, double* v) const {
        const double c2 = c2_[j], x = c2 * c1_[k], y = c2 * s1_[k], z = s2_[j];
        if (identity_) {
            v[0] = x, v[1] = y, v[2] = z, v[3] = c2;
            return;
        }
        v[0] = r_(0, 0) * x + r_(0, 1) * y + r_(0, 2) * z;
        v[1] = r_(1, 0) * x + r_(1, 1) * y + r_(1, 2) * z;
        v[2] = r_(2, 0) * x + r_(2, 1) * y + r_(2, 2) * z;
        v[3] = std::sqrt(v[0] * v[0] + v[1] * v[1]);
    }

  private:
    Eigen::Matrix3d r_;
    bool identity_;
    std::vector<double> c1_, s1_, c2_, s2_;
};

struct ProfilePoint {
    double d;   // horizontal distance, m
    double z;   // height above the ground plane, m
    double sn;  // sine of the levelled tilt (< 0)
    double cs;  // cosine of the levelled tilt
    int row;    // tilt index
};

struct Split {
    int s = -1;      // number of points on the ground
    double b = 0.0;  // slope tan(theta) of the sloped line
    double lambda = kInf;
    double cost = kInf;  // weighted residual sum of squares
};

// Breakpoint search over a profile sorted by d: points [0, s) on z = 0, points [s, n) on the line
// z = b (d - lambda) (lambda in [d_{s-1}, d_s], the line meets the ground between the two groups).
// w0 / w1: weights of each point's residual on the ground / on the sloped line. Returns the best
// split; s == n is the flat model.
Split search(const std::vector<ProfilePoint>& p, const std::vector<double>& w0,
             const std::vector<double>& w1, int min_points, std::vector<double>& left) {
    const int n = static_cast<int>(p.size());
    // Suffix sums of the right group, filled from the back.
    double W = 0, Wd = 0, Wdd = 0, Wz = 0, Wzz = 0, Wdz = 0;
    left.resize(n + 1);  // left[s] = sum_{i<s} w0 z^2
    left[0] = 0.0;
    for (int i = 0; i < n; ++i) left[i + 1] = left[i] + w0[i] * p[i].z * p[i].z;
    Split best;
    best.s = n;
    best.cost = left[n];
    for (int s = n - 1; s >= 0; --s) {
        const ProfilePoint& q = p[s];
        W += w1[s];
        Wd += w1[s] * q.d;
        Wdd += w1[s] * q.d * q.d;
        Wz += w1[s] * q.z;
        Wzz += w1[s] * q.z * q.z;
        Wdz += w1[s] * q.d * q.z;
        if (n - s < min_points) continue;
        if (left[s] >= best.cost) continue;  // the residual is >= 0: this split cannot win
        const double lo = s > 0 ? p[s - 1].d : 0.0, hi = q.d;
        double b = 0.0, lambda = lo, sse = kInf;
        const double det = W * Wdd - Wd * Wd;
        bool inside = false;
        if (det > 1e-12 * W * Wdd) {
            b = (W * Wdz - Wd * Wz) / det;
            // Line z = a + b d with a = aw / W; it meets the ground at lambda = -aw / (W b).
            // lambda in [lo, hi] is tested without dividing: -aw against lo W b and hi W b.
            const double aw = Wz - b * Wd, wb = W * b, x = -aw;
            const bool below = wb > 0.0 ? x < lo * wb : x > lo * wb;
            const bool above = wb > 0.0 ? x > hi * wb : x < hi * wb;
            if (b != 0.0) {
                inside = !below && !above;
                lambda = above && !below ? hi : lo;
            }
            if (inside) {
                const double a = aw / W;
                sse = Wzz - a * Wz - b * Wdz;
                const double cost = left[s] + std::max(sse, 0.0);
                if (cost < best.cost) best = {s, b, -a / b, cost};
                continue;
            }
        }
        // The line is held to meet the ground at the nearer end of the gap (a hinge).
        const double sxz = Wdz - lambda * Wz;
        const double sxx = Wdd - 2.0 * lambda * Wd + lambda * lambda * W;
        if (!(sxx > 0.0)) continue;
        b = sxz / sxx;
        sse = Wzz - b * sxz;
        const double cost = left[s] + std::max(sse, 0.0);
        if (cost < best.cost) best = {s, b, lambda, cost};
    }
    return best;
}

// Runs body(k0, k1) over [0, n) split into n_threads contiguous chunks.
template <typename Body>
void parallel_chunks(int n, int n_threads, const Body& body) {
    const int t = std::max(1, std::min(n_threads, n));
    if (t == 1) {
        body(0, n);
        return;
    }
    std::vector<std::thread> pool;
    for (int i = 1; i < t; ++i) pool.emplace_back(body, n * i / t, n * (i + 1) / t);
    body(0, n / t);
    for (auto& th : pool) th.join();
}

}  // namespace

SlopeMap slope_map(const Bubble& bubble, double sensor_height, const SlopeOptions& options,
                   const Attitude& attitude) {
    return slope_map(bubble.ranges(), bubble.grid(), sensor_height, options, attitude);
}

SlopeMap slope_map(const RangesRef& ranges, const BubbleGrid& grid, double sensor_height,
                   const SlopeOptions& options, const Attitude& attitude) {
    check_inputs(ranges, grid, sensor_height);
    if (options.min_points < 2) throw std::invalid_argument("options.min_points must be >= 2");
    if (options.n_threads < 1) throw std::invalid_argument("options.n_threads must be >= 1");
    const int nt = grid.n_tilt(), np = grid.n_pan();
    const double h = sensor_height;
    const double sigma = std::max(options.range_noise, 1e-3);
    const double sin_max = std::sin(std::min(options.max_tilt, 0.0));
    const LevelRays rays(grid, attitude);
    // A pan-major copy, so each pan's profile is read from contiguous memory.
    const Surface by_pan = ranges.transpose();

    SlopeMap out;
    out.kind.assign(np, SlopeKind::kUnknown);
    out.theta = Eigen::VectorXd::Constant(np, kNaN);
    out.lambda1 = Eigen::VectorXd::Constant(np, kNaN);
    out.f2_star = Eigen::VectorXd::Constant(np, kNaN);
    out.rms = Eigen::VectorXd::Constant(np, kNaN);
    out.n_points = Eigen::VectorXi::Zero(np);
    out.tilt_theta = Surface::Constant(nt, np, kNaN);

    parallel_chunks(np, options.n_threads, [&](int k0, int k1) {
        std::vector<ProfilePoint> prof;
        std::vector<double> w0, w1, left;
        prof.reserve(nt);
        for (int k = k0; k < k1; ++k) {
            prof.clear();
            for (int j = 0; j < nt; ++j) {
                const double rho = by_pan(k, j);
                if (!std::isfinite(rho) || !(rho > 0.0)) continue;  // NaN: no data, +inf: open
                double v[4];
                rays(j, k, v);
                if (!(v[2] < sin_max)) continue;  // only rays looking down (f2 < f_H)
                const double d = rho * v[3];
                if (d > options.max_distance) continue;
                prof.push_back({d, h + rho * v[2], v[2], v[3], j});
            }
            const int n = static_cast<int>(prof.size());
            out.n_points[k] = n;
            if (n < options.min_points) continue;
            // Rows ascend in tilt, so d is nearly sorted already: a stable insertion sort.
            for (int i = 1; i < n; ++i) {
                const ProfilePoint q = prof[i];
                int m = i;
                for (; m > 0 && prof[m - 1].d > q.d; --m) prof[m] = prof[m - 1];
                prof[m] = q;
            }

            // Each residual is weighted by the inverse of the variance range noise gives it: z on
            // the ground moves by d_rho sin f2, the residual z - b d on the sloped line by
            // d_rho (sin f2 - b cos f2). The first pass takes b = 0 (flat ground), each later one
            // the previous pass' slope. With no passes: plain least squares in height.
            w0.assign(n, 1.0);
            w1.assign(n, 1.0);
            Split best;
            if (options.reweight_passes == 0) best = search(prof, w0, w1, options.min_points, left);
            for (int i = 0; options.reweight_passes > 0 && i < n; ++i) {
                const double g0 = std::max(std::abs(prof[i].sn), kGrazeFloor);
                w0[i] = 1.0 / (g0 * g0);
            }
            for (int pass = 0; pass < options.reweight_passes; ++pass) {
                const double b = pass > 0 && best.s < n ? best.b : 0.0;
                for (int i = 0; i < n; ++i) {
                    const double g1 = std::max(std::abs(prof[i].sn - b * prof[i].cs), kGrazeFloor);
                    w1[i] = 1.0 / (g1 * g1);
                }
                best = search(prof, w0, w1, options.min_points, left);
            }
            double flat_cost = 0.0;
            for (int i = 0; i < n; ++i) flat_cost += w0[i] * prof[i].z * prof[i].z;
            // With the weights the costs are in range units: the gain counts noise variances.
            const double gain = (flat_cost - best.cost) / (sigma * sigma);
            const double theta = std::atan(best.b);
            const bool sloped =
                best.s < n && gain > options.min_gain && std::abs(theta) >= options.min_slope;

            double sse = 0.0;
            if (!sloped) {
                for (const auto& q : prof) sse += q.z * q.z;
                out.kind[k] = SlopeKind::kFlat;
                out.theta[k] = 0.0;
                out.lambda1[k] = kInf;
            } else {
                // Eq 2.2: beyond f2* a ramp returns rho < h / |sin f2| (z > 0), an incline the
                // opposite; the sign of the fitted line's heights is that test.
                out.kind[k] = best.b > 0.0 ? SlopeKind::kRamp : SlopeKind::kIncline;
                out.theta[k] = theta;
                out.lambda1[k] = best.lambda;
                out.f2_star[k] = -std::atan2(h, best.lambda);
                for (const auto& q : prof) {
                    const double run = q.d - best.lambda;
                    const double model = run > 0.0 ? best.b * run : 0.0;
                    sse += (q.z - model) * (q.z - model);
                    // Eq 2.11's per-tilt slope: the point seen from the slope start.
                    if (run >= options.tilt_slope_min_run) {
                        out.tilt_theta(q.row, k) = std::atan(q.z / run);
                    }
                }
            }
            out.rms[k] = std::sqrt(sse / n);
        }
    });
    return out;
}

ElevationMap elevation_map(const Bubble& bubble, const SlopeMap& slopes, double sensor_height,
                           const Attitude& attitude, int n_threads) {
    return elevation_map(bubble.ranges(), bubble.grid(), slopes, sensor_height, attitude,
                         n_threads);
}

ElevationMap elevation_map(const RangesRef& ranges, const BubbleGrid& grid, const SlopeMap& slopes,
                           double sensor_height, const Attitude& attitude, int n_threads) {
    check_inputs(ranges, grid, sensor_height);
    const int nt = grid.n_tilt(), np = grid.n_pan();
    if (static_cast<int>(slopes.kind.size()) != np || slopes.theta.size() != np ||
        slopes.lambda1.size() != np) {
        throw std::invalid_argument("slopes must hold one entry per pan of the bubble's grid");
    }
    const double h = sensor_height;
    const LevelRays rays(grid, attitude);
    if (n_threads < 1) throw std::invalid_argument("n_threads must be >= 1");
    ElevationMap m;
    m.dc_x.resize(nt, np);
    m.dc_y.resize(nt, np);
    m.dc.resize(nt, np);
    m.dz.resize(nt, np);
    m.dz_measured.resize(nt, np);
    Eigen::VectorXd tan_theta(np);
    for (int k = 0; k < np; ++k) tan_theta[k] = std::tan(slopes.theta[k]);
    parallel_chunks(nt, n_threads, [&](int j0, int j1) {
        for (int j = j0; j < j1; ++j) {
            for (int k = 0; k < np; ++k) {
                const double rho = ranges(j, k);
                if (!std::isfinite(rho) || !(rho >= 0.0)) {
                    m.dc_x(j, k) = m.dc_y(j, k) = m.dc(j, k) = m.dz(j, k) = m.dz_measured(j, k) =
                        kNaN;
                    continue;
                }
                double v[4];
                rays(j, k, v);
                const double x = rho * v[0], y = rho * v[1];
                const double d = rho * v[3];
                m.dc_x(j, k) = x;  // 2.22, delta c along the (levelled) pan direction
                m.dc_y(j, k) = y;
                m.dc(j, k) = d;  // 2.23 / 2.25: lambda1 + lambda2 (+ lambda8) = rho cos f2
                m.dz_measured(j, k) = h + rho * v[2];
                switch (slopes.kind[k]) {
                    case SlopeKind::kUnknown:
                        m.dz(j, k) = kNaN;
                        break;
                    case SlopeKind::kFlat:
                        m.dz(j, k) = 0.0;
                        break;
                    default: {
                        const double run = d - slopes.lambda1[k];
                        // 2.23-2.26: 0 before lambda1, tan(theta) times the run beyond it.
                        m.dz(j, k) = run > 0.0 ? tan_theta[k] * run : 0.0;
                    }
                }
            }
        }
    });
    return m;
}

Surface two_plane_ranges(const BubbleGrid& grid, const Eigen::VectorXd& theta,
                         const Eigen::VectorXd& lambda1, double sensor_height) {
    if (!(sensor_height > 0.0) || !std::isfinite(sensor_height)) {
        throw std::invalid_argument("sensor_height must be a positive finite height in metres");
    }
    const int nt = grid.n_tilt(), np = grid.n_pan();
    if (theta.size() != np || lambda1.size() != np) {
        throw std::invalid_argument("theta and lambda1 must hold one value per pan");
    }
    const double h = sensor_height;
    Surface out(nt, np);
    for (int k = 0; k < np; ++k) {
        const double g = std::tan(theta[k]), lam = lambda1[k];
        const bool flat = theta[k] == 0.0 || lam == kInf;
        for (int j = 0; j < nt; ++j) {
            const double f2 = grid.tilt(j), s2 = std::sin(f2), c2 = std::cos(f2);
            if (std::isnan(theta[k]) || std::isnan(lam)) {
                out(j, k) = kNaN;
                continue;
            }
            // Ground z = 0 first (Eq 2.1) when the ray lands before the slope starts.
            if (s2 < 0.0 && (flat || h * c2 / -s2 <= lam)) {
                out(j, k) = h / -s2;
                continue;
            }
            const double den = g * c2 - s2;  // ray meets z = g (d - lambda1) at t = (h + g l) / den
            out(j, k) = (!flat && den > 0.0) ? (h + g * lam) / den : kInf;
        }
    }
    return out;
}

}  // namespace bubble
