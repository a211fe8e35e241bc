// PCD export and import of bubbles through PCL (pcl::io). PCL headers stay in this file.
#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "bubble/bubble.hpp"

namespace bubble {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool valid_field_name(const std::string& name) {
    if (name.empty()) return false;
    for (char c : name)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
    return name != "x" && name != "y" && name != "z" && name != "range";
}

pcl::PCLPointField make_field(const std::string& name, uint32_t offset, uint8_t type) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    return f;
}

// One scalar of any PCD numeric type as a double.
double read_scalar(const uint8_t* p, uint8_t type) {
    switch (type) {
        case pcl::PCLPointField::INT8:
            return *reinterpret_cast<const int8_t*>(p);
        case pcl::PCLPointField::UINT8:
            return *p;
        case pcl::PCLPointField::INT16: {
            int16_t v;
            std::memcpy(&v, p, 2);
            return v;
        }
        case pcl::PCLPointField::UINT16: {
            uint16_t v;
            std::memcpy(&v, p, 2);
            return v;
        }
        case pcl::PCLPointField::INT32: {
            int32_t v;
            std::memcpy(&v, p, 4);
            return v;
        }
        case pcl::PCLPointField::UINT32: {
            uint32_t v;
            std::memcpy(&v, p, 4);
            return v;
        }
        case pcl::PCLPointField::FLOAT32: {
            float v;
            std::memcpy(&v, p, 4);
            return v;
        }
        case pcl::PCLPointField::FLOAT64: {
            double v;
            std::memcpy(&v, p, 8);
            return v;
        }
        default:
            return kNaN;
    }
}

const pcl::PCLPointField* find_field(const pcl::PCLPointCloud2& c, const std::string& name) {
    for (const auto& f : c.fields)
        if (f.name == name) return &f;
    return nullptr;
}

double value_at(const pcl::PCLPointCloud2& c, const pcl::PCLPointField& f, size_t i) {
    return read_scalar(c.data.data() + i * c.point_step + f.offset, f.datatype);
}

}  // namespace

void save_pcd(const Bubble& bubble, const std::string& path) {
    const BubbleGrid& g = bubble.grid();
    for (const auto& [name, values] : bubble.channels()) {
        (void)values;
        if (!valid_field_name(name))
            throw std::invalid_argument("channel name '" + name +
                                        "' cannot be a PCD field (letters, digits, _; not x, y, "
                                        "z, range)");
    }
    pcl::PCLPointCloud2 cloud;
    cloud.width = static_cast<uint32_t>(g.n_pan());
    cloud.height = static_cast<uint32_t>(g.n_tilt());
    cloud.is_dense = false;
    cloud.is_bigendian = false;
    cloud.fields.push_back(make_field("x", 0, pcl::PCLPointField::FLOAT32));
    cloud.fields.push_back(make_field("y", 4, pcl::PCLPointField::FLOAT32));
    cloud.fields.push_back(make_field("z", 8, pcl::PCLPointField::FLOAT32));
    cloud.fields.push_back(make_field("range", 12, pcl::PCLPointField::FLOAT64));
    uint32_t offset = 20;
    std::vector<const Surface*> channels;
    for (const auto& [name, values] : bubble.channels()) {
        cloud.fields.push_back(make_field(name, offset, pcl::PCLPointField::FLOAT64));
        channels.push_back(&values);
        offset += 8;
    }
    cloud.point_step = offset;
    cloud.row_step = cloud.point_step * cloud.width;
    cloud.data.resize(static_cast<size_t>(cloud.row_step) * cloud.height);
    for (int j = 0; j < g.n_tilt(); ++j) {
        for (int k = 0; k < g.n_pan(); ++k) {
            uint8_t* p = cloud.data.data() + (static_cast<size_t>(j) * g.n_pan() + k) * offset;
            const double r = bubble.ranges()(j, k);
            const Eigen::Vector3d q = std::isfinite(r) ? Eigen::Vector3d(r * g.direction(j, k))
                                                       : Eigen::Vector3d::Constant(kNaN);
            for (int a = 0; a < 3; ++a) {
                const float v = static_cast<float>(q[a]);
                std::memcpy(p + 4 * a, &v, 4);
            }
            std::memcpy(p + 12, &r, 8);
            for (size_t c = 0; c < channels.size(); ++c) {
                const double v = (*channels[c])(j, k);
                std::memcpy(p + 20 + 8 * c, &v, 8);
            }
        }
    }
    const Pose2& pose = bubble.pose();
    const Eigen::Vector4f origin(static_cast<float>(pose.x), static_cast<float>(pose.y), 0.f, 0.f);
    const Eigen::Quaternionf orientation(
        Eigen::AngleAxisf(static_cast<float>(pose.alpha), Eigen::Vector3f::UnitZ()));
    pcl::PCDWriter writer;
    if (writer.writeBinary(path, cloud, origin, orientation) != 0)
        throw std::invalid_argument("path: cannot write PCD file '" + path + "'");
}

Bubble load_pcd(const std::string& path, const BubbleGrid& grid, double max_range) {
    if (!std::filesystem::is_regular_file(path))
        throw std::invalid_argument("path: no such PCD file '" + path + "'");
    pcl::PCLPointCloud2 cloud;
    Eigen::Vector4f origin;
    Eigen::Quaternionf orientation;
    pcl::PCDReader reader;
    int version = 0;
    if (reader.read(path, cloud, origin, orientation, version) != 0)
        throw std::invalid_argument("path: cannot read PCD file '" + path + "'");
    const auto* fx = find_field(cloud, "x");
    const auto* fy = find_field(cloud, "y");
    const auto* fz = find_field(cloud, "z");
    if (fx == nullptr || fy == nullptr || fz == nullptr)
        throw std::invalid_argument("path: PCD file '" + path + "' has no x y z fields");
    const auto* frange = find_field(cloud, "range");
    const size_t n = static_cast<size_t>(cloud.width) * cloud.height;
    std::vector<const pcl::PCLPointField*> extra;
    for (const auto& f : cloud.fields)
        if (valid_field_name(f.name) && f.count == 1) extra.push_back(&f);

    const Eigen::Vector3f fwd = orientation * Eigen::Vector3f::UnitX();
    const Pose2 pose{origin.x(), origin.y(), std::atan2(fwd.y(), fwd.x())};

    const bool same_size = static_cast<int>(cloud.width) == grid.n_pan() &&
                           static_cast<int>(cloud.height) == grid.n_tilt();
    if (frange != nullptr && (cloud.height > 1 || same_size)) {
        if (!same_size) {
            std::ostringstream err;
            err << "grid: PCD bubble is " << cloud.height << " x " << cloud.width
                << " (n_tilt x n_pan), grid is " << grid.n_tilt() << " x " << grid.n_pan();
            throw std::invalid_argument(err.str());
        }
        Surface r(grid.n_tilt(), grid.n_pan());
        for (size_t i = 0; i < n; ++i) r.data()[i] = value_at(cloud, *frange, i);
        Bubble b(grid, r, pose);
        for (const auto* f : extra) {
            Surface ch(grid.n_tilt(), grid.n_pan());
            for (size_t i = 0; i < n; ++i) ch.data()[i] = value_at(cloud, *f, i);
            b.set_channel(f->name, ch);
        }
        return b;
    }

    // Any other cloud: bin its finite points.
    Points pts(static_cast<Eigen::Index>(n), 3);
    std::vector<size_t> keep;
    keep.reserve(n);
    Eigen::Index m = 0;
    for (size_t i = 0; i < n; ++i) {
        const double x = value_at(cloud, *fx, i), y = value_at(cloud, *fy, i),
                     z = value_at(cloud, *fz, i);
        if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
        pts.row(m++) << x, y, z;
        keep.push_back(i);
    }
    if (m == 0) throw std::invalid_argument("path: PCD file '" + path + "' has no finite points");
    std::map<std::string, Eigen::VectorXd> features;
    for (const auto* f : extra) {
        Eigen::VectorXd v(m);
        for (Eigen::Index i = 0; i < m; ++i) v[i] = value_at(cloud, *f, keep[i]);
        features[f->name] = v;
    }
    Bubble b = Bubble::from_points(pts.topRows(m), grid, max_range, nullptr, features);
    b.set_pose(pose);
    return b;
}

}  // namespace bubble
