// Local exploration directions (thesis 3.2.1).
#include "bubble/directions.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

namespace bubble {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

[[noreturn]] void Fail(const std::string& what) {
    throw std::invalid_argument("FindDirections: " + what);
}

void CheckParams(const DirectionParams& p) {
    std::ostringstream err;
    if (!std::isfinite(p.f_h))
        err << "params.f_h must be finite, got " << p.f_h;
    else if (!(p.robot_width >= 0.0) || !std::isfinite(p.robot_width))
        err << "params.robot_width must be finite and >= 0, got " << p.robot_width;
    else if (!(p.nu_star > 0.0) || !std::isfinite(p.nu_star))
        err << "params.nu_star must be finite and > 0, got " << p.nu_star;
    else if (!(p.tau2 >= p.nu_star))
        err << "params.tau2 must be >= nu_star, got " << p.tau2 << " < " << p.nu_star;
    else if (!std::isnan(p.open_range) && !(p.open_range > 0.0 && std::isfinite(p.open_range)))
        err << "params.open_range must be NaN (auto) or finite and > 0, got " << p.open_range;
    else if (!std::isnan(p.sensor_height) && !std::isfinite(p.sensor_height))
        err << "params.sensor_height must be NaN (auto) or finite, got " << p.sensor_height;
    else if (!std::isfinite(p.step_height))
        err << "params.step_height must be finite, got " << p.step_height;
    else if (p.connectivity != 4 && p.connectivity != 8)
        err << "params.connectivity must be 4 or 8, got " << p.connectivity;
    if (!err.str().empty()) Fail(err.str());
}

// Union-find over component labels, for merging across the pan seam.
struct Dsu {
    std::vector<int> parent;
    explicit Dsu(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
    int Find(int a) {
        while (parent[a] != a) a = parent[a] = parent[parent[a]];
        return a;
    }
    void Unite(int a, int b) {
        a = Find(a);
        b = Find(b);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
};

double Median(std::vector<double> v) {
    const auto mid = v.begin() + static_cast<long>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    return *mid;
}

}  // namespace

DirectionsResult FindDirections(const BubbleGrid& grid, const Eigen::Ref<const Surface>& ranges,
                                const DirectionParams& params,
                                const std::vector<std::uint8_t>* traversable) {
    const int nt = grid.n_tilt();
    const int np = grid.n_pan();
    if (ranges.rows() != nt || ranges.cols() != np) {
        std::ostringstream err;
        err << "ranges must have shape (n_tilt, n_pan) = (" << nt << ", " << np << "), got ("
            << ranges.rows() << ", " << ranges.cols() << ")";
        Fail(err.str());
    }
    if (traversable != nullptr && static_cast<int>(traversable->size()) != np) {
        std::ostringstream err;
        err << "traversable must hold one flag per pan (" << np << "), got " << traversable->size();
        Fail(err.str());
    }
    CheckParams(params);
    if (np >= 65536) Fail("n_pan must be < 65536");
    const double pan_step = grid.pan_step();
    const Eigen::VectorXd tilts = grid.tilts();

    DirectionsResult out;
    // One pass: per parallel the finite cells' sums relative to the first finite value (so that
    // a constant parallel gets tau_1 equal to that value exactly), its +inf count, and the
    // bubble's largest finite range.
    std::vector<double> ref(nt, kNaN), sum(nt, 0.0), sum2(nt, 0.0);
    std::vector<int> n_fin(nt, 0), n_inf(nt, 0);
    double max_finite = -kInf;
    bool negative = false;
    // Only the part of the bubble at or below f_H is considered (3.2.1): the parallels above it
    // get no tau_1, are never candidates and block nothing below.
    const double tilt_eps = 1e-9;
    int na = 0;
    while (na < nt && tilts[na] <= params.f_h + tilt_eps) ++na;
    for (int j = 0; j < na; ++j) {
        const double* row = ranges.row(j).data();
        int first = 0;
        while (first < np && !std::isfinite(row[first])) ++first;
        const double rf = first < np ? row[first] : kNaN;
        // Branch-free accumulation (cells are a mix of finite, NaN and +inf), four partial sums
        // to break the dependency chains.
        double a1[4] = {0, 0, 0, 0}, a2[4] = {0, 0, 0, 0}, am[4] = {-kInf, -kInf, -kInf, -kInf};
        int cf[4] = {0, 0, 0, 0}, ci[4] = {0, 0, 0, 0};
        bool neg = false;
        int k = 0;
        for (; k + 4 <= np; k += 4) {
            for (int q = 0; q < 4; ++q) {
                const double r = row[k + q];
                const bool fin = r < kInf && r > -kInf;
                const double d = fin ? r - rf : 0.0;
                a1[q] += d;
                a2[q] += d * d;
                cf[q] += fin;
                ci[q] += r == kInf;
                am[q] = std::max(am[q], fin ? r : -kInf);
                neg |= r < 0.0;
            }
        }
        for (; k < np; ++k) {
            const double r = row[k];
            const bool fin = r < kInf && r > -kInf;
            const double d = fin ? r - rf : 0.0;
            a1[0] += d;
            a2[0] += d * d;
            cf[0] += fin;
            ci[0] += r == kInf;
            am[0] = std::max(am[0], fin ? r : -kInf);
            neg |= r < 0.0;
        }
        const double s1 = (a1[0] + a1[1]) + (a1[2] + a1[3]);
        const double s2 = (a2[0] + a2[1]) + (a2[2] + a2[3]);
        const double mx = std::max(std::max(am[0], am[1]), std::max(am[2], am[3]));
        const int nf = cf[0] + cf[1] + cf[2] + cf[3], ni = ci[0] + ci[1] + ci[2] + ci[3];
        max_finite = std::max(max_finite, mx);
        negative |= neg;
        ref[j] = rf;
        sum[j] = s1;
        sum2[j] = s2;
        n_fin[j] = nf;
        n_inf[j] = ni;
    }
    for (int j = na; j < nt && !negative; ++j)
        for (int k = 0; k < np; ++k) negative |= ranges(j, k) < 0.0;
    if (negative) Fail("ranges must be >= 0 (or NaN / +inf)");
    if (std::all_of(n_fin.begin(), n_fin.end(), [](int n) { return n == 0; }) &&
        std::all_of(n_inf.begin(), n_inf.end(), [](int n) { return n == 0; }))
        Fail("the bubble has no valid cell (all NaN) at or below f_H");
    // open_range: what +inf stands for in the statistics and the utility.
    out.open_range = !std::isnan(params.open_range) ? params.open_range
                     : std::isfinite(max_finite)    ? max_finite
                                                    : 1.0;
    const double open_range = out.open_range;
    auto value = [&](double r) { return std::isinf(r) ? open_range : r; };

    // tau_1 = mu + sigma along each parallel over its valid cells (+inf as open_range).
    out.tau1 = Eigen::VectorXd::Constant(nt, kNaN);
    for (int j = 0; j < nt; ++j) {
        const int n = n_fin[j] + n_inf[j];
        if (n == 0) continue;
        const double rf = n_fin[j] > 0 ? ref[j] : open_range;
        const double di = open_range - rf;
        const double s1 = sum[j] + n_inf[j] * di, s2 = sum2[j] + n_inf[j] * di * di;
        const double mean_dev = s1 / n;
        const double var = std::max(0.0, s2 / n - mean_dev * mean_dev);
        out.tau1[j] = rf + mean_dev + std::sqrt(var);
    }

    // Ground model for the blocking rule.
    out.sensor_height = kNaN;
    if (params.block_rule == BlockRule::kGroundAware) {
        if (!std::isnan(params.sensor_height)) {
            out.sensor_height = params.sensor_height;
        } else {
            for (int j = 0; j < nt && std::isnan(out.sensor_height); ++j) {
                if (!(tilts[j] < -1e-9)) break;
                std::vector<double> h;
                for (int k = 0; k < np; ++k) {
                    const double r = ranges(j, k);
                    if (std::isfinite(r)) h.push_back(-r * std::sin(tilts[j]));
                }
                if (!h.empty()) out.sensor_height = Median(std::move(h));
            }
        }
    }
    const bool ground_model = !std::isnan(out.sensor_height);
    const double floor_z = -out.sensor_height + params.step_height;

    // Usable parallels: at or below f_H with a valid cell. nu is measured on the one nearest
    // f2 = 0 (the horizon), i.e. the highest usable parallel when the scan stops below it.
    for (int j = 0; j < na; ++j) {
        if (std::isnan(out.tau1[j])) continue;
        if (out.horizon_row < 0 || std::abs(tilts[j]) < std::abs(tilts[out.horizon_row]) - tilt_eps)
            out.horizon_row = j;
    }
    const int hr = out.horizon_row;

    // Binarization kappa (3.1).
    out.explored = Mask::Zero(nt, np);
    out.blocked = Mask::Zero(nt, np);
    out.binary = Mask::Zero(nt, np);
    // Per column: smallest range of an obstacle cell below the current row and its horizontal
    // distance; rows are walked upwards, row-major, for cache locality.
    std::vector<double> nearest(np, kInf);
    for (int j = 0; j < na; ++j) {
        const double* row = ranges.row(j).data();
        const double t1 = out.tau1[j];
        const double sj = std::sin(tilts[j]);
        const bool accessible = tilts[j] <= params.f_h + tilt_eps && !std::isnan(t1);
        std::uint8_t* ex = out.explored.row(j).data();
        std::uint8_t* bl = out.blocked.row(j).data();
        std::uint8_t* bi = out.binary.row(j).data();
        // Comparisons with NaN are false and +inf > tau_1, so no class tests are needed:
        // explored rho <= tau_1 (finite only), blocked by an obstacle below closer than tau_1.
        if (accessible) {
            for (int k = 0; k < np; ++k) {
                const double r = row[k];
                const double nb = nearest[k];
                const std::uint8_t e = r <= t1;
                const std::uint8_t b = nb < t1;
                ex[k] = e;
                bl[k] = b;
                bi[k] = static_cast<std::uint8_t>((r == r) & !e & !b);
                const bool obst = r < kInf && (!ground_model || r * sj > floor_z);
                nearest[k] = obst && r < nb ? r : nb;
            }
        } else {
            for (int k = 0; k < np; ++k) {
                const double r = row[k];
                const bool obst = r < kInf && (!ground_model || r * sj > floor_z);
                if (obst && r < nearest[k]) nearest[k] = r;
            }
        }
    }

    // Connected components (OpenCV), then merged across the seam between pan n-1 and pan 0.
    cv::Mat lab;
    int n_raw = 1;
    if (na > 0) {
        cv::Mat bin(na, np, CV_8U, out.binary.data());
        n_raw = cv::connectedComponents(bin, lab, params.connectivity, CV_32S);
    }
    Dsu dsu(n_raw);
    for (int j = 0; j < na; ++j) {
        const int a = lab.at<int>(j, np - 1);
        if (a == 0) continue;
        for (int dj = -1; dj <= 1; ++dj) {
            if (dj != 0 && params.connectivity == 4) continue;
            const int jj = j + dj;
            if (jj < 0 || jj >= na) continue;
            const int b = lab.at<int>(jj, 0);
            if (b != 0) dsu.Unite(a, b);
        }
    }
    // Compact labels 1..M in row-major order of first appearance.
    std::vector<int> remap(n_raw, -1);
    remap[0] = 0;
    int m = 0;
    out.labels = Labels::Zero(nt, np);
    // Cells of each component (0-based), packed as j << 16 | k (n_pan < 65536 is checked).
    std::vector<std::vector<int>> cells;
    std::vector<int> raw_to_comp(n_raw, -1);
    for (int j = 0; j < na; ++j) {
        const int* row = lab.ptr<int>(j);
        for (int k = 0; k < np; ++k) {
            if (row[k] == 0) continue;
            int& c = raw_to_comp[row[k]];
            if (c < 0) {
                const int root = dsu.Find(row[k]);
                if (remap[root] < 0) {
                    remap[root] = ++m;
                    cells.emplace_back();
                }
                c = remap[root];
            }
            out.labels(j, k) = c;
            cells[c - 1].push_back(j << 16 | k);
        }
    }
    out.num_components = m;

    // Horizontal distance of whatever flanks an opening in column k on the horizon parallel.
    auto obstacle = [&](int j, double r) {
        return std::isfinite(r) && (!ground_model || r * std::sin(tilts[j]) > floor_z);
    };
    auto flank_dist = [&](int row, int k) {
        const double ch = std::cos(tilts[row]);
        const double r = ranges(row, k);
        if (out.explored(row, k)) return r * ch;
        if (out.blocked(row, k)) {  // the nearest obstacle below
            double best = kInf, dist = kNaN;
            for (int j = 0; j < row; ++j) {
                const double rj = ranges(j, k);
                if (obstacle(j, rj) && rj < best) {
                    best = rj;
                    dist = rj * std::cos(tilts[j]);
                }
            }
            if (std::isfinite(dist)) return dist;
        }
        return out.tau1[row] * ch;
    };

    // Direction u(A), rho(b*) and phi for a set of cells. The circular mean is taken relative to
    // a reference pan column `ref` that rotates with the world, so that rotating the bubble by k
    // pan steps rotates u(A) by exactly k steps (ties at half a step round up).
    // cos / sin of k pan steps by the angle-addition recurrence, re-anchored every 32 steps.
    std::vector<double> cos_pan(np), sin_pan(np);
    const double cs = std::cos(pan_step), sn = std::sin(pan_step);
    for (int k = 0; k < np; ++k) {
        if (k % 32 == 0) {
            cos_pan[k] = std::cos(k * pan_step);
            sin_pan[k] = std::sin(k * pan_step);
        } else {
            cos_pan[k] = cos_pan[k - 1] * cs - sin_pan[k - 1] * sn;
            sin_pan[k] = sin_pan[k - 1] * cs + cos_pan[k - 1] * sn;
        }
    }
    auto describe = [&](const std::vector<int>& idx, int label, int ref, int row) {
        Direction d;
        double sc = 0.0, ss = 0.0, st = 0.0, sr = 0.0;
        int nr = 0;
        for (int c : idx) {
            const int j = c >> 16, k = c & 0xffff;
            int rel = k - ref;
            if (rel < 0) rel += np;
            sc += cos_pan[rel];
            ss += sin_pan[rel];
            st += tilts[j];
            if (j == row) ++d.extension_cells;
            const double r = ranges(j, k);
            if (!std::isnan(r)) {
                sr += value(r);
                ++nr;
            }
        }
        const double rel = std::atan2(ss, sc);
        const int rel_index = static_cast<int>(std::floor(rel / pan_step + 0.5 + 1e-9));
        d.pan_index = ((ref + rel_index) % np + np) % np;
        d.pan = std::fmod(ref * pan_step + rel + 2.0 * kTwoPi, kTwoPi);
        d.tilt = st / static_cast<double>(idx.size());
        d.tilt_index = nt == 1 ? 0
                               : std::clamp(static_cast<int>(std::lround(
                                                (d.tilt - grid.tilt_min()) / grid.tilt_step())),
                                            0, nt - 1);
        const double r_star = ranges(d.tilt_index, d.pan_index);
        d.range = std::isnan(r_star) ? (nr > 0 ? sr / nr : kNaN) : value(r_star);
        d.extension = d.extension_cells * pan_step;
        d.utility = d.extension * d.range;  // (3.3)
        d.component = label;
        d.extension_row = row;
        return d;
    };

    std::vector<int> horizon_cols;
    for (int c = 1; c <= m; ++c) {
        const auto& idx = cells[c - 1];
        // nu is measured on the horizon parallel, or on the component's highest parallel when
        // it does not reach the horizon (an opening seen only low down, e.g. through a door).
        int row = hr;
        bool on_horizon = false;
        for (int i : idx) on_horizon |= (i >> 16) == hr;
        if (!on_horizon) row = idx.back() >> 16;
        horizon_cols.clear();
        for (int i : idx)
            if ((i >> 16) == row) horizon_cols.push_back(i & 0xffff);
        const int nh = static_cast<int>(horizon_cols.size());
        // The arc [start, start + len) of pans the component spans on the horizon parallel.
        int start = 0, len = np;
        double width = kInf;
        if (nh < np) {
            int best_gap = -1, best_i = 0;
            for (int i = 0; i < nh; ++i) {
                const int gap = i + 1 < nh ? horizon_cols[i + 1] - horizon_cols[i]
                                           : horizon_cols[0] + np - horizon_cols[i];
                if (gap > best_gap) {
                    best_gap = gap;
                    best_i = i;
                }
            }
            start = horizon_cols[(best_i + 1) % nh];
            len = ((horizon_cols[best_i] - start) % np + np) % np + 1;
            if (len < np) {
                const double dl = flank_dist(row, (start - 1 + np) % np);
                const double dr = flank_dist(row, (start + len) % np);
                const double delta = (len + 1) * pan_step;
                width = delta >= M_PI
                            ? dl + dr
                            : std::sqrt(std::max(
                                  0.0, dl * dl + dr * dr - 2.0 * dl * dr * std::cos(delta)));
            }
        }
        if (len == np) {
            // A full ring: start the pieces after the nearest horizon cell (rotates with the
            // world).
            double best = kInf;
            for (int k = 0; k < np; ++k) {
                const double v = value(ranges(row, k));
                if (v < best) {
                    best = v;
                    start = (k + 1) % np;
                }
            }
        }
        const double nu = nh * pan_step;
        if (width < params.robot_width) {  // tau_3: too narrow to pass
            Direction d = describe(idx, c, start, row);
            d.width = width;
            d.status = DirectionStatus::kNarrow;
            out.narrow.push_back(d);
            continue;
        }
        int pieces = 1;
        if (nu > params.tau2) pieces = static_cast<int>(std::ceil(nu / params.nu_star - 1e-9));
        std::vector<std::vector<int>> parts(pieces);
        if (pieces == 1) {
            parts[0] = idx;
        } else {
            for (int i : idx) {
                int off = (i & 0xffff) - start;
                if (off < 0) off += np;
                int p;
                if (off < len) {
                    p = std::min(pieces - 1,
                                 static_cast<int>(static_cast<long>(off) * pieces / len));
                } else {  // outside the horizon arc: the nearer end piece
                    p = (off - len) < (np - off) ? pieces - 1 : 0;
                }
                parts[p].push_back(i);
            }
        }
        for (int p = 0; p < pieces; ++p) {
            if (parts[p].empty()) continue;
            Direction d = describe(parts[p], c, start, row);
            d.width = width;
            d.piece = p;
            d.pieces = pieces;
            if (traversable != nullptr && (*traversable)[d.pan_index] == 0) {
                d.status = DirectionStatus::kInaccessible;
                out.inaccessible.push_back(d);
            } else {
                out.directions.push_back(d);
            }
        }
    }
    std::stable_sort(out.directions.begin(), out.directions.end(),
                     [](const Direction& a, const Direction& b) {
                         if (a.utility != b.utility) return a.utility > b.utility;
                         return a.pan_index < b.pan_index;
                     });
    return out;
}

}  // namespace bubble
