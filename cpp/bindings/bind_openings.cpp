// Bindings for openings.hpp (wrapped by bubble_explore/explorer/openings.py).
#include <pybind11/numpy.h>

#include <stdexcept>
#include <vector>

#include "bindings.hpp"
#include "bubble/openings.hpp"

namespace bubble::py {

namespace {

// obstacle_mask's scalar settings, bound as _ObstacleTest (the core takes them unpacked).
struct ObstacleTest {
    double sensor_height;  // m above the robot's ground
    double max_step;       // highest climbable step, m
    double slope;          // tan of the steepest climbable slope
};

// free_ranges' corridor, bound as _Corridor: half the robot's width, m.
struct Corridor {
    double half_width;
};

}  // namespace

void bind_openings(pybind11::module_& m) {
    namespace pyb = pybind11;
    using Arr = pyb::array_t<double, pyb::array::c_style | pyb::array::forcecast>;
    pyb::class_<ObstacleTest>(m, "_ObstacleTest")
        .def(pyb::init([](double sensor_height, double max_step, double slope) {
                 return ObstacleTest{sensor_height, max_step, slope};
             }),
             pyb::kw_only(), pyb::arg("sensor_height"), pyb::arg("max_step"), pyb::arg("slope"))
        .def_readwrite("sensor_height", &ObstacleTest::sensor_height)
        .def_readwrite("max_step", &ObstacleTest::max_step)
        .def_readwrite("slope", &ObstacleTest::slope);
    pyb::class_<Corridor>(m, "_Corridor")
        .def(pyb::init([](double half_width) { return Corridor{half_width}; }), pyb::kw_only(),
             pyb::arg("half_width"))
        .def_readwrite("half_width", &Corridor::half_width);
    m.def(
        "_obstacle_mask",
        [](Arr ranges, Arr tilt, Arr cos_tilt, Arr sin_tilt, const ObstacleTest& test) {
            if (ranges.ndim() != 2) throw std::invalid_argument("ranges: expected (n_tilt, n_pan)");
            const auto nt = static_cast<std::size_t>(ranges.shape(0));
            const auto np_ = static_cast<std::size_t>(ranges.shape(1));
            if (static_cast<std::size_t>(tilt.size()) != nt ||
                static_cast<std::size_t>(cos_tilt.size()) != nt ||
                static_cast<std::size_t>(sin_tilt.size()) != nt)
                throw std::invalid_argument("tilt, cos_tilt, sin_tilt: expected one per row");
            pyb::array_t<bool> mask({ranges.shape(0), ranges.shape(1)});
            pyb::array_t<double> profile(ranges.shape(1));
            {
                pyb::gil_scoped_release release;
                obstacle_mask(ranges.data(), nt, np_, tilt.data(), cos_tilt.data(), sin_tilt.data(),
                              test.sensor_height, test.max_step, test.slope,
                              reinterpret_cast<std::uint8_t*>(mask.mutable_data()),
                              profile.mutable_data());
            }
            return named({{"mask", mask}, {"profile", profile}});
        },
        pyb::arg("ranges"), pyb::arg("tilt"), pyb::arg("cos_tilt"), pyb::arg("sin_tilt"),
        pyb::arg("test"));
    m.def(
        "_free_ranges",
        [](Arr pans, Arr d, Arr pg, const Corridor& corridor) {
            if (d.size() != pg.size()) throw std::invalid_argument("d, pg: expected equal sizes");
            std::vector<double> out;
            {
                pyb::gil_scoped_release release;
                out =
                    free_ranges(pans.data(), static_cast<std::size_t>(pans.size()), d.data(),
                                pg.data(), static_cast<std::size_t>(d.size()), corridor.half_width);
            }
            return pyb::array_t<double>(static_cast<pyb::ssize_t>(out.size()), out.data());
        },
        pyb::arg("pans"), pyb::arg("d"), pyb::arg("pg"), pyb::arg("corridor"));
    pyb::class_<GapSearch>(m, "_GapSearch")
        .def(pyb::init<>())
        .def_readwrite("circular", &GapSearch::circular)
        .def_readwrite("min_width", &GapSearch::min_width)
        .def_readwrite("max_width", &GapSearch::max_width)
        .def_readwrite("reach", &GapSearch::reach)
        .def_readwrite("max_range", &GapSearch::max_range);
    using Flags = pyb::array_t<bool, pyb::array::c_style | pyb::array::forcecast>;
    // Returns {"gaps": ..., "edges": ...}: dicts of named arrays, one row per gap (see Gap and
    // EdgeGap).
    m.def(
        "_find_gaps",
        [](Arr dh, Arr px, Arr py, Arr pans, Arr cp, Arr sp, Flags rise, Flags fall, Flags edge,
           const GapSearch& search) {
            const auto n = static_cast<std::size_t>(dh.size());
            for (auto s : {px.size(), py.size(), pans.size(), cp.size(), sp.size(), rise.size(),
                           fall.size(), edge.size()})
                if (static_cast<std::size_t>(s) != n)
                    throw std::invalid_argument("_find_gaps: every per-pan array needs n values");
            std::vector<Gap> gaps;
            std::vector<EdgeGap> edges;
            {
                pyb::gil_scoped_release release;
                auto u8 = [](const Flags& f) {
                    return reinterpret_cast<const std::uint8_t*>(f.data());
                };
                find_gaps(dh.data(), px.data(), py.data(), pans.data(), cp.data(), sp.data(),
                          u8(rise), u8(fall), u8(edge), n, search, &gaps, &edges);
            }
            const auto m_ = static_cast<pyb::ssize_t>(gaps.size());
            const pyb::ssize_t two = 2, six = 6;
            pyb::array_t<int> flanks({m_, two}), run({m_, two});
            pyb::array_t<double> left({m_, two}), right({m_, two}), normal({m_, two}),
                middle({m_, two}), targets({m_, six, two}), target_normal({m_, six});
            pyb::array_t<double> width(m_), height(m_), depth(m_);
            pyb::array_t<bool> in_reach(m_), wall({m_, six});
            auto fl = flanks.mutable_unchecked<2>();
            auto rn = run.mutable_unchecked<2>();
            auto lf = left.mutable_unchecked<2>();
            auto rt = right.mutable_unchecked<2>();
            auto nm = normal.mutable_unchecked<2>();
            auto md = middle.mutable_unchecked<2>();
            auto tg = targets.mutable_unchecked<3>();
            auto tn = target_normal.mutable_unchecked<2>();
            auto wd = width.mutable_unchecked<1>();
            auto ht = height.mutable_unchecked<1>();
            auto dp = depth.mutable_unchecked<1>();
            auto ir = in_reach.mutable_unchecked<1>();
            auto wl = wall.mutable_unchecked<2>();
            for (pyb::ssize_t i = 0; i < m_; ++i) {
                const Gap& g = gaps[static_cast<std::size_t>(i)];
                fl(i, 0) = g.k;
                fl(i, 1) = g.jr;
                rn(i, 0) = g.run_first;
                rn(i, 1) = g.run_len;
                for (int c = 0; c < 2; ++c) {
                    lf(i, c) = g.pl[c];
                    rt(i, c) = g.pr[c];
                    nm(i, c) = g.nrm[c];
                    md(i, c) = g.mid[c];
                }
                wd(i) = g.w;
                ht(i) = g.h;
                for (int a = 0; a < 6; ++a) {
                    tg(i, a, 0) = g.tgt[a][0];
                    tg(i, a, 1) = g.tgt[a][1];
                    tn(i, a) = g.tn[a];
                    wl(i, a) = g.wall[a];
                }
                dp(i) = g.depth;
                ir(i) = g.in_reach;
            }
            pyb::dict out_gaps = named({{"flanks", flanks},
                                        {"run", run},
                                        {"left", left},
                                        {"right", right},
                                        {"width", width},
                                        {"normal", normal},
                                        {"middle", middle},
                                        {"height", height},
                                        {"targets", targets},
                                        {"target_normal", target_normal},
                                        {"depth", depth},
                                        {"in_reach", in_reach},
                                        {"wall", wall}});
            const auto e_ = static_cast<pyb::ssize_t>(edges.size());
            pyb::array_t<double> e_left({e_, two}), e_right({e_, two}), e_middle({e_, two}),
                e_normal({e_, two});
            pyb::array_t<double> e_width(e_), e_pan(e_), e_dist(e_);
            auto el = e_left.mutable_unchecked<2>();
            auto er = e_right.mutable_unchecked<2>();
            auto em = e_middle.mutable_unchecked<2>();
            auto en = e_normal.mutable_unchecked<2>();
            auto ew = e_width.mutable_unchecked<1>();
            auto ep = e_pan.mutable_unchecked<1>();
            auto ed = e_dist.mutable_unchecked<1>();
            for (pyb::ssize_t i = 0; i < e_; ++i) {
                const EdgeGap& e = edges[static_cast<std::size_t>(i)];
                for (int c = 0; c < 2; ++c) {
                    el(i, c) = e.p2[c];
                    er(i, c) = e.p3[c];
                    em(i, c) = e.mid[c];
                    en(i, c) = e.nrm[c];
                }
                ew(i) = e.w;
                ep(i) = e.pan;
                ed(i) = e.dist;
            }
            return named({{"gaps", out_gaps},
                          {"edges", named({{"left", e_left},
                                           {"right", e_right},
                                           {"width", e_width},
                                           {"middle", e_middle},
                                           {"normal", e_normal},
                                           {"pan", e_pan},
                                           {"dist", e_dist}})}});
        },
        pyb::arg("dh"), pyb::arg("px"), pyb::arg("py"), pyb::arg("pans"), pyb::arg("cp"),
        pyb::arg("sp"), pyb::arg("rise"), pyb::arg("fall"), pyb::arg("edge"), pyb::arg("search"));
}

}  // namespace bubble::py
