#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "bubble/bubble.hpp"

using bubble::Bubble;
using bubble::BubbleGrid;
using bubble::Points;
using bubble::Surface;

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

// The CPET3DM grid of the thesis: pan 0.36 deg, tilt -30..-3 deg at 0.5 deg.
BubbleGrid cpet_grid() { return BubbleGrid(1000, -30.0 * M_PI / 180, -3.0 * M_PI / 180, 55); }

Surface random_ranges(const BubbleGrid& g, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.5, 20.0);
    Surface r(g.n_tilt(), g.n_pan());
    for (Eigen::Index i = 0; i < r.size(); ++i) r.data()[i] = u(rng);
    return r;
}

// Ranges of a box room |x| <= a, |y| <= b, floor at z = -h, seen from the origin (analytic).
double box_range(const Eigen::Vector3d& d, double a, double b, double h) {
    double t = kInf;
    if (d.x() != 0) t = std::min(t, a / std::abs(d.x()));
    if (d.y() != 0) t = std::min(t, b / std::abs(d.y()));
    if (d.z() < 0) t = std::min(t, h / -d.z());
    return t;
}

}  // namespace

TEST(Bubble, FromPointsOfCellCentresRecoversRanges) {
    const BubbleGrid g = cpet_grid();
    const Surface r = random_ranges(g, 1);
    const Bubble b(g, r);
    const Points pts = b.to_points();
    ASSERT_EQ(pts.rows(), r.size());
    const Bubble c = Bubble::from_points(pts, g, 100.0);
    EXPECT_LT((c.ranges() - r).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Bubble, NearestReturnWinsAndEmptyCellsAreNaN) {
    const BubbleGrid g(8, -0.2, 0.2, 3);
    Points pts(3, 3);
    pts << 5.0, 0.0, 0.0,  //
        2.0, 0.0, 0.0,     // nearer, same cell (pan 0, tilt 0)
        0.0, 3.0, 0.0;     // pan pi/2
    const Bubble b = Bubble::from_points(pts, g, 10.0);
    EXPECT_DOUBLE_EQ(b.ranges()(1, 0), 2.0);
    EXPECT_DOUBLE_EQ(b.ranges()(1, 2), 3.0);
    EXPECT_EQ(b.ranges().array().isNaN().count(), 3 * 8 - 2);
}

TEST(Bubble, MaxRangeDropsAndOpenRaysMarkInfinity) {
    const BubbleGrid g(8, -0.2, 0.2, 3);
    Points pts(2, 3);
    pts << 5.0, 0.0, 0.0, 0.0, 30.0, 0.0;  // second beyond max_range
    Points open(2, 3);
    open << 0.0, 1.0, 0.0,  // pan pi/2: no return there within max range
        1.0, 0.0, 0.0;      // pan 0 has a return: stays finite
    const Bubble b = Bubble::from_points(pts, g, 10.0, &open);
    EXPECT_DOUBLE_EQ(b.ranges()(1, 0), 5.0);
    EXPECT_TRUE(std::isinf(b.ranges()(1, 2)));
    EXPECT_TRUE(std::isnan(b.ranges()(0, 2)));
}

TEST(Bubble, PointsToBubbleToPointsWithinHalfACell) {
    const BubbleGrid g = cpet_grid();
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> pan(0, 2 * M_PI), tilt(g.tilt_min(), g.tilt_max());
    const int n = 5000;
    Points pts(n, 3);
    for (int i = 0; i < n; ++i) {
        const double p = pan(rng), t = tilt(rng);
        const Eigen::Vector3d dir(std::cos(t) * std::cos(p), std::cos(t) * std::sin(p),
                                  std::sin(t));
        pts.row(i) = box_range(dir, 6.0, 4.0, 0.8) * dir.transpose();
    }
    const Bubble b = Bubble::from_points(pts, g, 50.0);
    std::vector<int> cells;
    const Points back = b.to_points(&cells);
    // Every back-projected point lies at the range of a return whose direction is within half a
    // cell of the cell centre: compare the angle to the nearest input point of that cell.
    const double half_diag = 0.5 * std::hypot(g.pan_step(), g.tilt_step()) + 1e-12;
    int checked = 0;
    for (Eigen::Index i = 0; i < back.rows(); ++i) {
        const int j = cells[i] / g.n_pan(), k = cells[i] % g.n_pan();
        const Eigen::Vector3d dir = g.direction(j, k);
        double best = kInf;
        for (int q = 0; q < n; ++q) {
            const Eigen::Vector3d p = pts.row(q);
            if (std::abs(p.norm() - b.ranges()(j, k)) < 1e-12)
                best = std::min(best, std::acos(std::min(1.0, p.normalized().dot(dir))));
        }
        EXPECT_LE(best, half_diag);
        ++checked;
    }
    EXPECT_GT(checked, 3000);
}

TEST(Bubble, RotationByWholeStepsIsAColumnRoll) {
    const BubbleGrid g(16, -0.5, 0.5, 5);
    Bubble b(g, random_ranges(g, 3), {1.0, 2.0, 0.1});
    b.set_channel("intensity", random_ranges(g, 4));
    for (int s : {-17, -3, 0, 1, 5, 16, 33}) {
        const Bubble r = b.rotated(s * g.pan_step());
        for (int k = 0; k < g.n_pan(); ++k) {
            const int src = ((k + s) % 16 + 16) % 16;
            EXPECT_EQ(r.ranges().col(k), b.ranges().col(src)) << "shift " << s;
            EXPECT_EQ(r.channels().at("intensity").col(k), b.channels().at("intensity").col(src));
        }
        EXPECT_NEAR(std::remainder(r.pose().alpha - 0.1 - s * g.pan_step(), 2 * M_PI), 0, 1e-12);
        EXPECT_EQ(r.pose().x, 1.0);
    }
}

TEST(Bubble, RotationComposes) {
    const BubbleGrid g(64, -0.5, 0.5, 3);
    // A smooth surface: linear interpolation composes to within the interpolation error.
    Surface r(3, 64);
    for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 64; ++k) r(j, k) = 3.0 + std::cos(g.pan(k)) + 0.1 * j;
    const Bubble b(g, r);
    const Bubble ab = b.rotated(0.3).rotated(0.5);
    const Bubble c = b.rotated(0.8);
    EXPECT_LT((ab.ranges() - c.ranges()).cwiseAbs().maxCoeff(), 2e-3);
    const Bubble w = b.rotated(3 * g.pan_step()).rotated(-5 * g.pan_step());
    EXPECT_EQ(w.ranges(), b.rotated(-2 * g.pan_step()).ranges());
}

TEST(Bubble, FractionalRotationInterpolatesPeriodically) {
    const BubbleGrid g(8, 0.0, 0.0, 1);
    Surface r(1, 8);
    r << 0, 1, 2, 3, 4, 5, 6, 7;
    r(0, 0) = 8;  // wrap: value between column 7 (7) and column 0 (8)
    const Bubble b(g, r);
    const Bubble h = b.rotated(0.5 * g.pan_step());
    EXPECT_DOUBLE_EQ(h.ranges()(0, 1), 1.5);
    EXPECT_DOUBLE_EQ(h.ranges()(0, 7), 7.5);
    Surface s = r;
    s(0, 3) = kNaN;
    s(0, 5) = kInf;
    const Bubble q = Bubble(g, s).rotated(0.25 * g.pan_step());
    EXPECT_TRUE(std::isnan(q.ranges()(0, 2)));
    EXPECT_TRUE(std::isnan(q.ranges()(0, 3)));
    EXPECT_TRUE(std::isinf(q.ranges()(0, 4)));
    EXPECT_DOUBLE_EQ(q.ranges()(0, 1), 1.25);
}

TEST(Bubble, RejectsBadInput) {
    const BubbleGrid g(8, -0.2, 0.2, 3);
    EXPECT_THROW(Bubble(g, Surface::Ones(2, 8)), std::invalid_argument);
    EXPECT_THROW(Bubble(g, -Surface::Ones(3, 8)), std::invalid_argument);
    EXPECT_THROW(Bubble::from_points(Points(0, 3), g, 10.0), std::invalid_argument);
    Points bad(2, 3);
    bad << 1, 0, 0, kNaN, 0, 0;
    EXPECT_THROW(Bubble::from_points(bad, g, 10.0), std::invalid_argument);
    bad(1, 0) = kInf;
    EXPECT_THROW(Bubble::from_points(bad, g, 10.0), std::invalid_argument);
    Points ok(1, 3);
    ok << 1, 0, 0;
    EXPECT_THROW(Bubble::from_points(ok, g, 0.0), std::invalid_argument);
    EXPECT_THROW(Bubble::from_points(ok, g, kNaN), std::invalid_argument);
    Points zero = Points::Zero(1, 3);
    EXPECT_THROW(Bubble::from_points(ok, g, 10.0, &zero), std::invalid_argument);
    std::map<std::string, Eigen::VectorXd> feats{{"intensity", Eigen::VectorXd::Ones(2)}};
    EXPECT_THROW(Bubble::from_points(ok, g, 10.0, nullptr, feats), std::invalid_argument);
    Bubble b(g);
    EXPECT_THROW(b.set_channel("i", Surface::Ones(3, 7)), std::invalid_argument);
    EXPECT_THROW(b.rotated(kNaN), std::invalid_argument);
    try {
        Bubble::from_points(bad, g, 10.0);
        ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("points"), std::string::npos);
    }
    // Deep inside a large cloud (the vectorized path): the message names the row.
    Points many = Points::Constant(5000, 3, 1.0);
    many(1001, 2) = kNaN;
    try {
        Bubble::from_points(many, g, 10.0);
        ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("row 1001"), std::string::npos) << e.what();
    }
    many(1001, 2) = 1.0;
    many(4998, 0) = -kInf;
    EXPECT_THROW(Bubble::from_points(many, g, 10.0), std::invalid_argument);
}

TEST(Bubble, FeaturesFollowTheNearestReturn) {
    const BubbleGrid g(8, -0.2, 0.2, 3);
    Points pts(2, 3);
    pts << 5.0, 0.0, 0.0, 2.0, 0.0, 0.0;
    Eigen::VectorXd intensity(2);
    intensity << 10.0, 20.0;
    const Bubble b = Bubble::from_points(pts, g, 10.0, nullptr, {{"intensity", intensity}});
    EXPECT_DOUBLE_EQ(b.channels().at("intensity")(1, 0), 20.0);
    EXPECT_TRUE(std::isnan(b.channels().at("intensity")(1, 1)));
}

TEST(Bubble, ResampledKeepsSharedDirectionsAndInterpolatesBetween) {
    const BubbleGrid g(16, -0.5, 0.5, 5);
    Surface r(5, 16);
    for (int j = 0; j < 5; ++j)
        for (int k = 0; k < 16; ++k) r(j, k) = 1.0 + k + 0.25 * j;
    r(2, 5) = kNaN;
    Bubble b(g, r, {1.0, 2.0, 0.5});
    const BubbleGrid fine(32, -0.5, 0.5, 9);
    const Bubble f = b.resampled(fine);
    EXPECT_EQ(f.pose().alpha, 0.5);
    EXPECT_DOUBLE_EQ(f.ranges()(0, 0), 1.0);
    EXPECT_DOUBLE_EQ(f.ranges()(2, 6), r(1, 3));              // shared direction
    EXPECT_DOUBLE_EQ(f.ranges()(0, 7), 4.5);                  // between pans 3 and 4
    EXPECT_DOUBLE_EQ(f.ranges()(0, 31), 0.5 * (16.0 + 1.0));  // across the pan seam
    EXPECT_DOUBLE_EQ(f.ranges()(1, 0), 1.125);                // between tilts 0 and 1
    EXPECT_TRUE(std::isnan(f.ranges()(4, 10)));               // the NaN cell itself
    EXPECT_TRUE(std::isnan(f.ranges()(4, 11)));               // a neighbour of it
    EXPECT_TRUE(std::isnan(b.resampled(BubbleGrid(16, -0.9, 0.5, 8)).ranges()(0, 0)));
}
