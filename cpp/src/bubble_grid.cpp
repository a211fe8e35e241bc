#include <cmath>
#include <sstream>
#include <stdexcept>

#include "bubble/bubble.hpp"

namespace bubble {

namespace {
constexpr double kHalfPi = M_PI / 2.0;
constexpr double kAngleSlack = 1e-12;
}  // namespace

BubbleGrid::BubbleGrid(int n_pan, double tilt_min, double tilt_max, int n_tilt)
    : n_pan_(n_pan), tilt_min_(tilt_min), tilt_max_(tilt_max), n_tilt_(n_tilt) {
    std::ostringstream err;
    if (n_pan < 8) {
        err << "n_pan must be >= 8, got " << n_pan;
    } else if (n_tilt < 1) {
        err << "n_tilt must be >= 1, got " << n_tilt;
    } else if (!std::isfinite(tilt_min) || !std::isfinite(tilt_max)) {
        err << "tilt_min and tilt_max must be finite, got " << tilt_min << ", " << tilt_max;
    } else if (tilt_min < -kHalfPi - kAngleSlack || tilt_max > kHalfPi + kAngleSlack) {
        err << "tilt_min/tilt_max must lie in [-pi/2, pi/2] rad, got " << tilt_min << ", "
            << tilt_max;
    } else if (n_tilt == 1 ? tilt_min != tilt_max : !(tilt_min < tilt_max)) {
        err << (n_tilt == 1 ? "with n_tilt == 1, tilt_min must equal tilt_max"
                            : "tilt_min must be < tilt_max")
            << ", got " << tilt_min << ", " << tilt_max;
    }
    if (!err.str().empty()) throw std::invalid_argument("BubbleGrid: " + err.str());
}

double BubbleGrid::pan_step() const { return 2.0 * M_PI / n_pan_; }

double BubbleGrid::tilt_step() const {
    return n_tilt_ == 1 ? 0.0 : (tilt_max_ - tilt_min_) / (n_tilt_ - 1);
}

double BubbleGrid::pan(int k) const { return k * pan_step(); }

double BubbleGrid::tilt(int j) const {
    return j == n_tilt_ - 1 ? tilt_max_ : tilt_min_ + j * tilt_step();
}

Eigen::VectorXd BubbleGrid::pans() const {
    Eigen::VectorXd p(n_pan_);
    for (int k = 0; k < n_pan_; ++k) p[k] = pan(k);
    return p;
}

Eigen::VectorXd BubbleGrid::tilts() const {
    Eigen::VectorXd t(n_tilt_);
    for (int j = 0; j < n_tilt_; ++j) t[j] = tilt(j);
    return t;
}

Eigen::Vector3d BubbleGrid::direction(int j, int k) const {
    const double f1 = pan(k), f2 = tilt(j);
    return {std::cos(f2) * std::cos(f1), std::cos(f2) * std::sin(f1), std::sin(f2)};
}

bool BubbleGrid::operator==(const BubbleGrid& o) const {
    return n_pan_ == o.n_pan_ && n_tilt_ == o.n_tilt_ && tilt_min_ == o.tilt_min_ &&
           tilt_max_ == o.tilt_max_;
}

}  // namespace bubble
