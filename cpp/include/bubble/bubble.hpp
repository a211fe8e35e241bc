#pragma once
// Bubble surfaces (thesis Appendix A): the robot's egocentric deformed sphere rho(f1, f2) sampled
// on a pan x tilt grid. Storage is row-major (n_tilt, n_pan), rows ascending in tilt, columns
// ascending in pan. Range in metres; NaN = no measurement, +inf = no return within max range.
#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

namespace bubble {

// Row-major matrix of ranges or feature values, shape (n_tilt, n_pan).
using Surface = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// (N, 3) points, one per row.
using Points = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// Base pose x = (c_x, c_y, alpha), Appendix A.
struct Pose2 {
    double x = 0.0;
    double y = 0.0;
    double alpha = 0.0;
};

// The discrete viewing directions F: pans f1 = k 2 pi / n_pan (k = 0..n_pan-1), periodic; tilts
// evenly spaced from tilt_min to tilt_max inclusive (f2 < 0 looks down). Radians.
class BubbleGrid {
public:
    // Throws std::invalid_argument naming the bad argument: n_pan >= 8, n_tilt >= 1,
    // -pi/2 <= tilt_min < tilt_max <= pi/2, or n_tilt == 1 with tilt_min == tilt_max.
    BubbleGrid(int n_pan, double tilt_min, double tilt_max, int n_tilt);

    int n_pan() const { return n_pan_; }
    int n_tilt() const { return n_tilt_; }
    double tilt_min() const { return tilt_min_; }
    double tilt_max() const { return tilt_max_; }
    double pan_step() const;   // 2 pi / n_pan
    double tilt_step() const;  // 0 when n_tilt == 1
    double pan(int k) const;   // k * pan_step
    double tilt(int j) const;  // tilt_min + j * tilt_step
    Eigen::VectorXd pans() const;
    Eigen::VectorXd tilts() const;
    // Unit direction of cell (j, k) in the sensor frame: x forward, y left, z up.
    Eigen::Vector3d direction(int j, int k) const;
    bool operator==(const BubbleGrid& other) const;
    bool operator!=(const BubbleGrid& other) const { return !(*this == other); }

private:
    int n_pan_;
    double tilt_min_;
    double tilt_max_;
    int n_tilt_;
};

class Bubble {
public:
    // A bubble with every cell NaN.
    explicit Bubble(const BubbleGrid& grid);
    // ranges must be (n_tilt, n_pan); throws std::invalid_argument otherwise.
    Bubble(const BubbleGrid& grid, const Surface& ranges, Pose2 pose = {});

    // Each cell keeps its nearest return (ranges above max_range are dropped). If `open` is
    // given it holds one unit-less ray direction per row (N, 3): rays that returned nothing
    // within max_range; their cells become +inf unless a return landed there.
    static Bubble from_points(const Points& points, const BubbleGrid& grid, double max_range,
                              const Points* open_rays = nullptr);

    const BubbleGrid& grid() const { return grid_; }
    const Surface& ranges() const { return ranges_; }
    Surface& ranges() { return ranges_; }
    const Pose2& pose() const { return pose_; }
    void set_pose(const Pose2& pose) { pose_ = pose; }

    // Extra feature channels (intensity, ...), each (n_tilt, n_pan), carried through rotation.
    const std::map<std::string, Surface>& channels() const { return channels_; }
    void set_channel(const std::string& name, const Surface& values);

    // Finite cells back-projected to points in the sensor frame.
    Points to_points() const;

    // The bubble seen after the robot turns by dalpha (counter-clockwise): new(f1) = old(f1 +
    // dalpha). Exact column roll for whole pan steps, linear interpolation in pan otherwise.
    Bubble rotated(double dalpha) const;

private:
    BubbleGrid grid_;
    Surface ranges_;
    Pose2 pose_;
    std::map<std::string, Surface> channels_;
};

}  // namespace bubble
