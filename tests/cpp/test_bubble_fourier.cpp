// Double Fourier series and bump deformation of bubble surfaces (Appendix A).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "bubble/bubble.hpp"

using bubble::Bubble;
using bubble::BubbleGrid;
using bubble::FourierCoefficients;
using bubble::Surface;

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

// Random coefficients for harmonics up to (h1, h2), zero where the basis vanishes.
FourierCoefficients random_coefficients(int h1, int h2, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    FourierCoefficients c;
    c.h1 = h1;
    c.h2 = h2;
    c.z.resize((h1 + 1) * (h2 + 1), 4);
    for (int m = 0; m <= h1; ++m) {
        for (int k = 0; k <= h2; ++k) {
            auto row = c.z.row(m * (h2 + 1) + k);
            for (int a = 0; a < 4; ++a) row[a] = n(rng);
            if (m == 0) row[1] = row[3] = 0.0;
            if (k == 0) row[2] = row[3] = 0.0;
        }
    }
    c.z(0, 0) += 10.0;
    return c;
}

// rho(f) = sum z(m, n) . e_mn(f) evaluated directly from the Appendix A basis.
double series(const FourierCoefficients& c, double f1, double f2) {
    double rho = 0.0;
    for (int m = 0; m <= c.h1; ++m) {
        for (int n = 0; n <= c.h2; ++n) {
            const Eigen::Vector4d e(
                std::cos(m * f1) * std::cos(n * f2), std::sin(m * f1) * std::cos(n * f2),
                std::cos(m * f1) * std::sin(n * f2), std::sin(m * f1) * std::sin(n * f2));
            rho += c(m, n).dot(e);
        }
    }
    return rho;
}

}  // namespace

TEST(BubbleFourier, FromFourierEvaluatesTheAppendixABasis) {
    const BubbleGrid g(24, -1.0, 1.0, 9);
    const FourierCoefficients c = random_coefficients(3, 2, 1);
    const Bubble b = Bubble::from_fourier(c, g);
    for (int j = 0; j < g.n_tilt(); ++j)
        for (int k = 0; k < g.n_pan(); ++k)
            EXPECT_NEAR(b.ranges()(j, k), series(c, g.pan(k), g.tilt(j)), 1e-12);
}

TEST(BubbleFourier, FitIsExactOnBandLimitedSurfaces) {
    const BubbleGrid g(64, -1.2, 1.2, 21);
    const FourierCoefficients c = random_coefficients(5, 3, 2);
    const Bubble b = Bubble::from_fourier(c, g);
    const FourierCoefficients fit = b.fourier(5, 3);
    EXPECT_LT((fit.z - c.z).cwiseAbs().maxCoeff(), 1e-9);
    // Asking for more harmonics than present finds zeros for the extra ones.
    const FourierCoefficients more = b.fourier(8, 4);
    EXPECT_LT((Bubble::from_fourier(more, g).ranges() - b.ranges()).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT(more.z.row(7 * 5 + 4).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(BubbleFourier, FitIgnoresUnknownAndOpenCells) {
    const BubbleGrid g(48, -1.0, 1.0, 15);
    const FourierCoefficients c = random_coefficients(4, 2, 3);
    Surface r = Bubble::from_fourier(c, g).ranges();
    std::mt19937 rng(4);
    std::uniform_real_distribution<double> u(0, 1);
    for (Eigen::Index i = 0; i < r.size(); ++i) {
        const double x = u(rng);
        if (x < 0.15) r.data()[i] = kNaN;
        if (x > 0.9) r.data()[i] = kInf;
    }
    Bubble holes(g);
    holes.ranges() = r;
    const FourierCoefficients fit = holes.fourier(4, 2);
    EXPECT_LT((fit.z - c.z).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(BubbleFourier, ErrorFallsAsHarmonicsRise) {
    // A box room seen from its centre: not band-limited (corners), smooth enough to converge.
    const BubbleGrid g(180, -0.6, 0.6, 25);
    Surface r(g.n_tilt(), g.n_pan());
    for (int j = 0; j < g.n_tilt(); ++j) {
        for (int k = 0; k < g.n_pan(); ++k) {
            const Eigen::Vector3d d = g.direction(j, k);
            r(j, k) = std::min(5.0 / std::abs(d.x()) + 0 * d.z(), 3.0 / std::abs(d.y()));
            r(j, k) = std::min(r(j, k), 12.0);
        }
    }
    const Bubble b(g, r);
    double last = kInf;
    for (int h : {2, 4, 8, 16, 32}) {
        const Bubble back = Bubble::from_fourier(b.fourier(h, 2), g);
        const double rms = std::sqrt((back.ranges() - r).array().square().mean());
        EXPECT_LT(rms, last) << "h1 = " << h;
        last = rms;
    }
    EXPECT_LT(last, 0.5);
}

TEST(BubbleFourier, RejectsBadInput) {
    const BubbleGrid g(16, -0.5, 0.5, 5);
    EXPECT_THROW(Bubble(g).fourier(2, 1), std::invalid_argument);  // no finite cells
    const Bubble b = Bubble::sphere(g, 2.0);
    EXPECT_THROW(b.fourier(-1, 1), std::invalid_argument);
    EXPECT_THROW(b.fourier(1, -1), std::invalid_argument);
    FourierCoefficients c = random_coefficients(2, 1, 5);
    c.h1 = 3;  // rows no longer match
    EXPECT_THROW(Bubble::from_fourier(c, g), std::invalid_argument);
    EXPECT_THROW(Bubble::sphere(g, 0.0), std::invalid_argument);
}

TEST(BubbleDeform, BumpIsCompactAndHitsTheObservation) {
    const BubbleGrid g(72, -1.0, 1.0, 41);
    Bubble b = Bubble::sphere(g, 2.0);
    const int jb = 20, kb = 10;  // a grid direction
    const double eps = 0.3;
    b.deform(g.pan(kb), g.tilt(jb), 5.0, eps);
    EXPECT_DOUBLE_EQ(b.ranges()(jb, kb), 5.0);
    const Eigen::Vector3d db = g.direction(jb, kb);
    for (int j = 0; j < g.n_tilt(); ++j) {
        for (int k = 0; k < g.n_pan(); ++k) {
            const double d = std::acos(std::clamp(g.direction(j, k).dot(db), -1.0, 1.0));
            const double r = b.ranges()(j, k);
            if (d >= eps) {
                EXPECT_EQ(r, 2.0);
            } else {
                EXPECT_NEAR(r, 2.0 + 3.0 * 0.5 * (1 + std::cos(M_PI * d / eps)), 1e-12);
            }
        }
    }
}

TEST(BubbleDeform, SparseFixationsBuildAContinuousSurface) {
    // Fixations every 10 deg of pan on the horizon, bumps of radius 15 deg: the surface between
    // fixations stays between the observations and has no jumps.
    const BubbleGrid g(360, -0.2, 0.2, 3);
    Bubble b = Bubble::sphere(g, 1.0);
    const double eps = 15.0 * M_PI / 180;
    std::vector<double> obs;
    for (int i = 0; i < 36; ++i) {
        const double value = 3.0 + std::sin(i * 10.0 * M_PI / 180);
        obs.push_back(value);
        b.deform(g.pan(10 * i), 0.0, value, eps);
    }
    double max_jump = 0.0;
    for (int k = 0; k < g.n_pan(); ++k)
        max_jump = std::max(max_jump, std::abs(b.ranges()(1, (k + 1) % 360) - b.ranges()(1, k)));
    EXPECT_LT(max_jump, 0.1);
    EXPECT_GT(b.ranges().minCoeff(), 1.0);
    // The last fixation sits exactly on its observation.
    EXPECT_NEAR(b.ranges()(1, 350), obs.back(), 1e-12);
}

TEST(BubbleDeform, RejectsBadInput) {
    Bubble b = Bubble::sphere(BubbleGrid(16, -0.5, 0.5, 5), 1.0);
    EXPECT_THROW(b.deform(0.0, 0.0, 2.0, 0.0), std::invalid_argument);
    EXPECT_THROW(b.deform(0.0, 0.0, 2.0, 4.0), std::invalid_argument);
    EXPECT_THROW(b.deform(0.0, 0.0, -1.0, 0.3), std::invalid_argument);
    EXPECT_THROW(b.deform(0.0, 0.0, kInf, 0.3), std::invalid_argument);
    EXPECT_THROW(b.deform(kNaN, 0.0, 2.0, 0.3), std::invalid_argument);
    EXPECT_THROW(b.deform(0.0, 2.0, 2.0, 0.3), std::invalid_argument);
}
