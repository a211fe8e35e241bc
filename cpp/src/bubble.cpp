// Bubble surfaces (thesis Appendix A, eq. A.1): construction from points, back-projection and
// rotation about the vertical axis.
#include "bubble/bubble.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace bubble {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

void require_shape(const Surface& s, const BubbleGrid& g, const std::string& what) {
    if (s.rows() != g.n_tilt() || s.cols() != g.n_pan()) {
        std::ostringstream err;
        err << what << " must have shape (n_tilt, n_pan) = (" << g.n_tilt() << ", " << g.n_pan()
            << "), got (" << s.rows() << ", " << s.cols() << ")";
        throw std::invalid_argument(err.str());
    }
}

// atan(t) for |t| <= 1, absolute error below 1e-5 rad (Abramowitz & Stegun 4.4.49).
inline double atan_unit(double t) {
    const double t2 = t * t;
    return t *
           (0.99997726 +
            t2 * (-0.33262347 +
                  t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332 - t2 * 0.01172120)))));
}

// atan2(y, x) for x >= 0 (a tilt), within 1e-5 rad.
inline double fast_atan2_right(double y, double x) {
    const double ay = std::abs(y);
    if (ay <= x) return atan_unit(y / x);
    const double a = 0.5 * M_PI - atan_unit(x / ay);
    return y < 0.0 ? -a : a;
}

// Pan in [0, 2 pi), within 1e-5 rad.
inline double fast_pan(double y, double x) {
    const double ax = std::abs(x), ay = std::abs(y);
    double a = ax >= ay ? atan_unit(ay / ax) : 0.5 * M_PI - atan_unit(ax / ay);
    if (x < 0.0) a = M_PI - a;
    return y < 0.0 ? kTwoPi - a : a;
}

// Grid index arithmetic shared by from_points and the open rays: cell nearest to a direction by
// rounding (pan periodic), or -1 when the direction lies outside the tilt band. The fast
// arctangents are exact up to 1e-5 rad; a direction within that slack of a cell boundary is
// rounded again with std::atan2 so the result equals exact rounding.
class CellIndexer {
  public:
    explicit CellIndexer(const BubbleGrid& g)
        : n_pan_(g.n_pan()),
          n_tilt_(g.n_tilt()),
          inv_pan_(g.n_pan() / kTwoPi),
          tilt_min_(g.tilt_min()),
          inv_tilt_(g.n_tilt() > 1 ? 1.0 / g.tilt_step() : 0.0),
          single_band_(0.5 * g.pan_step()),
          pan_slack_(2e-5 * inv_pan_),
          tilt_slack_(2e-5 * inv_tilt_) {}

    // (x, y, z) must be finite and not the origin.
    inline int operator()(double x, double y, double z) const {
        const double h = std::sqrt(x * x + y * y);
        int j = 0;
        if (n_tilt_ > 1) {
            double u = (fast_atan2_right(z, h) - tilt_min_) * inv_tilt_;
            if (std::abs(u - std::floor(u) - 0.5) < tilt_slack_)
                u = (std::atan2(z, h) - tilt_min_) * inv_tilt_;
            j = static_cast<int>(std::floor(u + 0.5));
            if (j < 0 || j >= n_tilt_) return -1;
        } else if (std::abs(std::atan2(z, h) - tilt_min_) > single_band_) {
            return -1;
        }
        double v = fast_pan(y, x) * inv_pan_;
        if (std::abs(v - std::floor(v) - 0.5) < pan_slack_) {
            double p = std::atan2(y, x);
            if (p < 0.0) p += kTwoPi;
            v = p * inv_pan_;
        }
        int k = static_cast<int>(std::floor(v + 0.5));
        if (k >= n_pan_) k -= n_pan_;
        return j * n_pan_ + k;
    }

  private:
    int n_pan_, n_tilt_;
    double inv_pan_, tilt_min_, inv_tilt_, single_band_, pan_slack_, tilt_slack_;
};

inline double wrap_angle(double a) {
    a = std::fmod(a + M_PI, kTwoPi);
    if (a < 0.0) a += kTwoPi;
    return a - M_PI;
}

// new(f1_k) = old(f1_k + dalpha): exact column roll or periodic linear interpolation.
Surface rotate_surface(const Surface& s, double dalpha, double pan_step) {
    const int n = static_cast<int>(s.cols());
    const double shift = dalpha / pan_step;
    const double whole = std::round(shift);
    Surface out(s.rows(), s.cols());
    if (std::abs(shift - whole) < 1e-9) {
        int si = static_cast<int>(std::fmod(whole, static_cast<double>(n)));
        if (si < 0) si += n;
        for (int k = 0; k < n; ++k) out.col(k) = s.col((k + si) % n);
        return out;
    }
    const double base = std::floor(shift);
    const double w = shift - base;
    int b = static_cast<int>(std::fmod(base, static_cast<double>(n)));
    if (b < 0) b += n;
    for (int k = 0; k < n; ++k) {
        const int k0 = (k + b) % n, k1 = (k0 + 1) % n;
        out.col(k) = (1.0 - w) * s.col(k0) + w * s.col(k1);
    }
    return out;
}

}  // namespace

Bubble::Bubble(const BubbleGrid& grid)
    : grid_(grid), ranges_(Surface::Constant(grid.n_tilt(), grid.n_pan(), kNaN)) {}

Bubble::Bubble(const BubbleGrid& grid, const Surface& ranges, Pose2 pose)
    : grid_(grid), ranges_(ranges), pose_(pose) {
    require_shape(ranges, grid, "ranges");
    if ((ranges.array() < 0.0).any())
        throw std::invalid_argument("ranges must be >= 0 (NaN = unknown, +inf = open)");
}

Bubble Bubble::sphere(const BubbleGrid& grid, double rho0) {
    if (!std::isfinite(rho0) || rho0 <= 0.0)
        throw std::invalid_argument("rho0 must be finite and > 0");
    Bubble b(grid);
    b.ranges_.setConstant(rho0);
    return b;
}

void Bubble::set_channel(const std::string& name, const Surface& values) {
    if (name.empty()) throw std::invalid_argument("channel name must not be empty");
    require_shape(values, grid_, "channel '" + name + "'");
    channels_[name] = values;
}

Bubble Bubble::from_points(const Eigen::Ref<const Points>& points, const BubbleGrid& grid,
                           double max_range, const Points* open_rays,
                           const std::map<std::string, Eigen::VectorXd>& features) {
    const Eigen::Index n = points.rows();
    if (n == 0) throw std::invalid_argument("points must not be empty");
    if (!(max_range > 0.0)) throw std::invalid_argument("max_range must be > 0");
    for (const auto& [name, values] : features) {
        if (values.size() != n) {
            std::ostringstream err;
            err << "features['" << name << "'] must hold one value per point (" << n << "), got "
                << values.size();
            throw std::invalid_argument(err.str());
        }
    }
    const CellIndexer cell_of(grid);
    const int n_cells = grid.n_tilt() * grid.n_pan();
    Bubble bubble(grid);
    double* best = bubble.ranges_.data();
    std::fill(best, best + n_cells, kInf);
    std::vector<int> winner(features.empty() ? 0 : n_cells, -1);
    const double max_r2 = max_range * max_range;

    for (Eigen::Index i = 0; i < n; ++i) {
        const double x = points(i, 0), y = points(i, 1), z = points(i, 2);
        const double r2 = x * x + y * y + z * z;
        if (!std::isfinite(r2)) {
            std::ostringstream err;
            err << "points must be finite; row " << i << " is (" << x << ", " << y << ", " << z
                << ")";
            throw std::invalid_argument(err.str());
        }
        if (r2 > max_r2 || r2 == 0.0) continue;
        const int c = cell_of(x, y, z);
        if (c < 0) continue;
        const double r = std::sqrt(r2);
        if (r < best[c]) {
            best[c] = r;
            if (!winner.empty()) winner[c] = static_cast<int>(i);
        }
    }

    // Cells still at the +inf sentinel saw no return: unknown unless an open ray marks them.
    std::vector<char> open(n_cells, 0);
    if (open_rays != nullptr) {
        for (Eigen::Index i = 0; i < open_rays->rows(); ++i) {
            const double x = (*open_rays)(i, 0), y = (*open_rays)(i, 1), z = (*open_rays)(i, 2);
            const double r2 = x * x + y * y + z * z;
            if (!std::isfinite(r2) || r2 == 0.0) {
                std::ostringstream err;
                err << "open_rays must be finite non-zero directions; row " << i << " is (" << x
                    << ", " << y << ", " << z << ")";
                throw std::invalid_argument(err.str());
            }
            const int c = cell_of(x, y, z);
            if (c >= 0) open[c] = 1;
        }
    }
    for (int c = 0; c < n_cells; ++c)
        if (best[c] == kInf && !open[c]) best[c] = kNaN;

    for (const auto& [name, values] : features) {
        Surface ch = Surface::Constant(grid.n_tilt(), grid.n_pan(), kNaN);
        for (int c = 0; c < n_cells; ++c)
            if (winner[c] >= 0) ch.data()[c] = values[winner[c]];
        bubble.set_channel(name, ch);
    }
    return bubble;
}

Points Bubble::to_points(std::vector<int>* cells) const {
    const int np = grid_.n_pan(), nt = grid_.n_tilt();
    const Eigen::ArrayXd cp = grid_.pans().array().cos(), sp = grid_.pans().array().sin();
    const Eigen::ArrayXd ct = grid_.tilts().array().cos(), st = grid_.tilts().array().sin();
    const Eigen::Index count = ranges_.array().isFinite().count();
    Points out(count, 3);
    if (cells != nullptr) cells->resize(static_cast<size_t>(count));
    Eigen::Index i = 0;
    for (int j = 0; j < nt; ++j) {
        for (int k = 0; k < np; ++k) {
            const double r = ranges_(j, k);
            if (!std::isfinite(r)) continue;
            out.row(i) << r * ct[j] * cp[k], r * ct[j] * sp[k], r * st[j];
            if (cells != nullptr) (*cells)[static_cast<size_t>(i)] = j * np + k;
            ++i;
        }
    }
    return out;
}

Bubble Bubble::rotated(double dalpha) const {
    if (!std::isfinite(dalpha)) throw std::invalid_argument("dalpha must be finite");
    Bubble out(grid_, rotate_surface(ranges_, dalpha, grid_.pan_step()),
               {pose_.x, pose_.y, wrap_angle(pose_.alpha + dalpha)});
    for (const auto& [name, values] : channels_)
        out.channels_[name] = rotate_surface(values, dalpha, grid_.pan_step());
    return out;
}

void Bubble::deform(double pan, double tilt, double value, double epsilon) {
    if (!std::isfinite(pan) || !std::isfinite(tilt) || std::abs(tilt) > 0.5 * M_PI + 1e-12)
        throw std::invalid_argument("direction must be a finite (pan, tilt) with |tilt| <= pi/2");
    if (!std::isfinite(value) || value <= 0.0)
        throw std::invalid_argument("value must be finite and > 0");
    if (!(epsilon > 0.0) || epsilon > M_PI)
        throw std::invalid_argument("epsilon must lie in (0, pi]");
    const Eigen::Vector3d b(std::cos(tilt) * std::cos(pan), std::cos(tilt) * std::sin(pan),
                            std::sin(tilt));
    // rho(b, t-) at the cell nearest b (largest cosine to b).
    int jb = 0, kb = 0;
    double best_cos = -2.0;
    const int np = grid_.n_pan(), nt = grid_.n_tilt();
    Surface g(nt, np);
    for (int j = 0; j < nt; ++j) {
        for (int k = 0; k < np; ++k) {
            const double c = std::clamp(grid_.direction(j, k).dot(b), -1.0, 1.0);
            if (c > best_cos) {
                best_cos = c;
                jb = j;
                kb = k;
            }
            const double d = std::acos(c);
            g(j, k) = d < epsilon ? 0.5 * (1.0 + std::cos(M_PI * d / epsilon)) : 0.0;
        }
    }
    const double rho_b = ranges_(jb, kb);
    const double q = std::isfinite(rho_b) ? value - rho_b : 0.0;
    for (int j = 0; j < nt; ++j) {
        for (int k = 0; k < np; ++k) {
            if (g(j, k) <= 0.0) continue;
            double& r = ranges_(j, k);
            r = std::isfinite(r) ? r + g(j, k) * q : value;
        }
    }
}

}  // namespace bubble
