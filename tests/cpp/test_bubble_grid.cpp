#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "bubble/bubble.hpp"

using bubble::BubbleGrid;

TEST(BubbleGrid, PansAndTiltsAreEvenAndInclusive) {
    const BubbleGrid g(1000, -30.0 * M_PI / 180, -3.0 * M_PI / 180, 55);
    EXPECT_DOUBLE_EQ(g.pan(250), M_PI / 2);
    EXPECT_DOUBLE_EQ(g.tilt(0), -30.0 * M_PI / 180);
    EXPECT_DOUBLE_EQ(g.tilt(54), -3.0 * M_PI / 180);
    EXPECT_NEAR(g.tilt_step(), 0.5 * M_PI / 180, 1e-15);
}

TEST(BubbleGrid, DirectionIsUnitAndFollowsRep103) {
    const BubbleGrid g(8, -0.5, 0.5, 3);
    const auto left = g.direction(1, 2);  // pan pi/2, tilt 0: +y
    EXPECT_NEAR(left.x(), 0.0, 1e-15);
    EXPECT_NEAR(left.y(), 1.0, 1e-15);
    EXPECT_NEAR(g.direction(0, 0).z(), std::sin(-0.5), 1e-15);
}

TEST(BubbleGrid, RejectsBadArguments) {
    EXPECT_THROW(BubbleGrid(7, -0.5, 0.0, 3), std::invalid_argument);
    EXPECT_THROW(BubbleGrid(8, -0.5, 0.0, 0), std::invalid_argument);
    EXPECT_THROW(BubbleGrid(8, 0.0, -0.5, 3), std::invalid_argument);
    EXPECT_THROW(BubbleGrid(8, -2.0, 0.0, 3), std::invalid_argument);
    EXPECT_THROW(BubbleGrid(8, -0.5, -0.4, 1), std::invalid_argument);
    EXPECT_NO_THROW(BubbleGrid(8, -0.5, -0.5, 1));
}
