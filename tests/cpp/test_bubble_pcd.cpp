// PCD export/import of bubbles through PCL.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>

#include "bubble/bubble.hpp"

using bubble::Bubble;
using bubble::BubbleGrid;
using bubble::Points;
using bubble::Surface;

namespace {

std::string temp_path(const std::string& name) {
    const auto dir = std::filesystem::temp_directory_path() / "bubble_pcd_test";
    std::filesystem::create_directories(dir);
    return (dir / name).string();
}

Surface random_surface(const BubbleGrid& g, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.5, 20.0);
    Surface s(g.n_tilt(), g.n_pan());
    for (Eigen::Index i = 0; i < s.size(); ++i) s.data()[i] = u(rng);
    return s;
}

}  // namespace

TEST(BubblePcd, OrganizedRoundTripIsExact) {
    const BubbleGrid g(40, -0.6, 0.3, 7);
    Surface r = random_surface(g, 1);
    r(0, 0) = std::numeric_limits<double>::quiet_NaN();
    r(3, 5) = std::numeric_limits<double>::infinity();
    Bubble b(g, r, {1.5, -2.0, 0.25});
    b.set_channel("intensity", random_surface(g, 2));
    const std::string path = temp_path("organized.pcd");
    bubble::save_pcd(b, path);
    const Bubble c = bubble::load_pcd(path, g);
    EXPECT_TRUE(std::isnan(c.ranges()(0, 0)));
    EXPECT_TRUE(std::isinf(c.ranges()(3, 5)));
    EXPECT_TRUE(((c.ranges().array() == r.array()) || r.array().isNaN()).all());
    EXPECT_EQ(c.channels().at("intensity"), b.channels().at("intensity"));
    EXPECT_NEAR(c.pose().x, 1.5, 1e-6);
    EXPECT_NEAR(c.pose().y, -2.0, 1e-6);
    EXPECT_NEAR(c.pose().alpha, 0.25, 1e-6);
}

TEST(BubblePcd, UnorganizedCloudIsBinned) {
    const BubbleGrid g(40, -0.6, 0.3, 7);
    const Bubble b(g, random_surface(g, 3));
    const Points pts = b.to_points();
    // Write a plain x y z cloud with PCL's ASCII layout by hand (as another tool would).
    const std::string path = temp_path("plain.pcd");
    {
        std::ofstream f(path);
        f << "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\n"
          << "WIDTH " << pts.rows() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << pts.rows()
          << "\nDATA ascii\n";
        f.precision(17);
        for (Eigen::Index i = 0; i < pts.rows(); ++i)
            f << pts(i, 0) << " " << pts(i, 1) << " " << pts(i, 2) << "\n";
        f << "nan nan nan\n";  // skipped
    }
    const Bubble c = bubble::load_pcd(path, g);
    EXPECT_LT((c.ranges() - b.ranges()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(BubblePcd, RejectsMismatchAndBadPaths) {
    const BubbleGrid g(40, -0.6, 0.3, 7);
    const std::string path = temp_path("mismatch.pcd");
    bubble::save_pcd(Bubble(g, random_surface(g, 4)), path);
    EXPECT_THROW(bubble::load_pcd(path, BubbleGrid(41, -0.6, 0.3, 7)), std::invalid_argument);
    EXPECT_THROW(bubble::load_pcd(temp_path("missing.pcd"), g), std::invalid_argument);
    Bubble bad(g);
    bad.set_channel("not a field", random_surface(g, 5));
    EXPECT_THROW(bubble::save_pcd(bad, temp_path("bad.pcd")), std::invalid_argument);
    EXPECT_THROW(bubble::save_pcd(Bubble(g), "/nonexistent-dir/x.pcd"), std::invalid_argument);
}
