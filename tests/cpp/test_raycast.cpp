// Ray casts against analytic answers: a floor at depth h, a wall at distance d, empty sky.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "bubble/raycast.hpp"

namespace {

using bubble::BubbleGrid;
using bubble::Points;
using bubble::RayCaster;
using bubble::Triangles;

// A square z = z0 of half side s, plus optionally a wall x = d (|y| <= s, 0 <= z <= s).
RayCaster floor_and_wall(double z0, double s, double wall_x) {
    const bool wall = std::isfinite(wall_x);
    Points v(wall ? 8 : 4, 3);
    Triangles t(wall ? 4 : 2, 3);
    v.topRows(4) << -s, -s, z0, s, -s, z0, s, s, z0, -s, s, z0;
    t.topRows(2) << 0, 1, 2, 0, 2, 3;
    if (wall) {
        v.bottomRows(4) << wall_x, -s, 0, wall_x, s, 0, wall_x, s, s, wall_x, -s, s;
        t.bottomRows(2) << 4, 5, 6, 4, 6, 7;
    }
    return RayCaster(v, t);
}

TEST(RayCast, FlatFloorGivesHOverSinTilt) {
    const double h = 0.8;
    const RayCaster caster = floor_and_wall(-h, 200.0, INFINITY);
    const BubbleGrid grid(360, -0.5, -0.05, 10);
    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
    const bubble::Surface r = caster.cast_bubble(grid, pose, 100.0);
    for (int j = 0; j < grid.n_tilt(); ++j) {
        const double expected = h / std::sin(std::abs(grid.tilt(j)));
        for (int k = 0; k < grid.n_pan(); ++k) EXPECT_NEAR(r(j, k), expected, 1e-5 * expected);
    }
}

TEST(RayCast, WallGivesDOverCosTilt) {
    const double d = 3.0;
    const RayCaster caster = floor_and_wall(-50.0, 20.0, d);
    // Rays straight ahead (pan 0) at tilts above the horizontal hit the wall (0 <= z <= 20).
    Points dirs(5, 3);
    Eigen::VectorXd tilts(5);
    for (int i = 0; i < 5; ++i) {
        tilts[i] = 0.05 + 0.2 * i;
        dirs.row(i) << std::cos(tilts[i]), 0.0, std::sin(tilts[i]);
    }
    Points origin(1, 3);
    origin << 0, 0, 0.01;
    const Eigen::VectorXd r = caster.cast(origin, dirs, 100.0);
    for (int i = 0; i < 5; ++i) EXPECT_NEAR(r[i], d / std::cos(tilts[i]), 1e-5);
}

TEST(RayCast, NoHitIsInfinityAndMaxRangeCuts) {
    const RayCaster caster = floor_and_wall(-1.0, 10.0, INFINITY);
    Points dirs(3, 3);
    dirs << 0, 0, 1,  // up: nothing
        0, 0, -1,     // down: floor at 1 m
        1, 0, -0.01;  // grazing: floor far beyond max range 5 m
    Points origin(1, 3);
    origin << 0, 0, 0;
    Eigen::VectorXi ids;
    const Eigen::VectorXd r = caster.cast(origin, dirs, 5.0, &ids);
    EXPECT_TRUE(std::isinf(r[0]) && r[0] > 0);
    EXPECT_NEAR(r[1], 1.0, 1e-6);
    EXPECT_TRUE(std::isinf(r[2]));
    EXPECT_EQ(ids[0], -1);
    EXPECT_GE(ids[1], 0);
}

TEST(RayCast, ThreadsDoNotChangeTheAnswer) {
    const RayCaster caster = floor_and_wall(-0.5, 30.0, 7.0);
    const BubbleGrid grid(400, -0.6, 0.6, 40);
    Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
    pose(0, 3) = 0.3;
    const bubble::Surface a = caster.cast_bubble(grid, pose, 50.0, 1);
    const bubble::Surface b = caster.cast_bubble(grid, pose, 50.0, 4);
    for (Eigen::Index i = 0; i < a.size(); ++i) {
        EXPECT_TRUE(a.data()[i] == b.data()[i] ||
                    (std::isnan(a.data()[i]) && std::isnan(b.data()[i])));
    }
}

TEST(RayCast, VisibleSegments) {
    const RayCaster caster = floor_and_wall(0.0, 20.0, 5.0);
    Points origin(1, 3);
    origin << 0, 0, 1;
    Points targets(3, 3);
    targets << 3, 0, 0,  // on the floor in front of the wall
        8, 0, 0,         // behind the wall
        4, 1, 0.5;       // in free space
    const auto vis = caster.visible(origin, targets, 1e-3);
    EXPECT_TRUE(vis[0]);
    EXPECT_FALSE(vis[1]);
    EXPECT_TRUE(vis[2]);
}

TEST(RayCast, BadInputThrows) {
    Points v(3, 3);
    v << 0, 0, 0, 1, 0, 0, 0, 1, 0;
    Triangles bad(1, 3);
    bad << 0, 1, 3;
    EXPECT_THROW(RayCaster(v, bad), std::invalid_argument);
    Triangles ok(1, 3);
    ok << 0, 1, 2;
    const RayCaster caster(v, ok);
    Points o(2, 3);
    o.setZero();
    Points d(3, 3);
    d.setOnes();
    EXPECT_THROW(caster.cast(o, d, 1.0), std::invalid_argument);
    Points o1(1, 3);
    o1.setZero();
    EXPECT_THROW(caster.cast(o1, d, -1.0), std::invalid_argument);
}

}  // namespace
