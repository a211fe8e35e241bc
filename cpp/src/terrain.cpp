#include "bubble/terrain.hpp"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace bubble {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// Smallest |sin f2 - tan(theta) cos f2| used in a weight: rays grazing the surface.
constexpr double kGrazeFloor = 0.01;

void check_inputs(const RangesRef& ranges, const BubbleGrid& grid, double sensor_height) {
    if (!(sensor_height > 0.0) || !std::isfinite(sensor_height)) {
        std::ostringstream err;
        err << "sensor_height must be a positive finite height in metres, got " << sensor_height;
        throw std::invalid_argument(err.str());
    }
    if (ranges.rows() != grid.n_tilt() || ranges.cols() != grid.n_pan()) {
        std::ostringstream err;
        err << "ranges must have shape (n_tilt, n_pan) = (" << grid.n_tilt() << ", " << grid.n_pan()
            << "), got (" << ranges.rows() << ", " << ranges.cols() << ")";
        throw std::invalid_argument(err.str());
    }
}

// Levelling rotation Ry(pitch) Rx(roll).
Eigen::Matrix3d level_rotation(const Attitude& a) {
    const double cp = std::cos(a.pitch), sp = std::sin(a.pitch);
    const double cr = std::cos(a.roll), sr = std::sin(a.roll);
    Eigen::Matrix3d ry, rx;
    ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
    rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
    return ry * rx;
}

// Per-pan and per-tilt cos/sin of a grid, kept for the last grid seen by this thread (a robot
// uses one grid, so the trigonometry is done once, not per call).
struct GridTrig {
    int n_pan = -1, n_tilt = -1;
    double tilt_min = 0.0, tilt_max = 0.0;
    std::vector<double> c1, s1, c2, s2;
};

const GridTrig& grid_trig(const BubbleGrid& grid) {
    thread_local GridTrig t;
    if (t.n_pan == grid.n_pan() && t.n_tilt == grid.n_tilt() && t.tilt_min == grid.tilt_min() &&
        t.tilt_max == grid.tilt_max()) {
        return t;
    }
    t.n_pan = grid.n_pan(), t.n_tilt = grid.n_tilt();
    t.tilt_min = grid.tilt_min(), t.tilt_max = grid.tilt_max();
    t.c1.resize(t.n_pan), t.s1.resize(t.n_pan), t.c2.resize(t.n_tilt), t.s2.resize(t.n_tilt);
    for (int k = 0; k < t.n_pan; ++k)
        t.c1[k] = std::cos(grid.pan(k)), t.s1[k] = std::sin(grid.pan(k));
    for (int j = 0; j < t.n_tilt; ++j) {
        t.c2[j] = std::cos(grid.tilt(j)), t.s2[j] = std::sin(grid.tilt(j));
    }
    return t;
}

// Levelled unit ray directions v = R u(f1, f2) from the tables: with u = (c2 c1, c2 s1, s2),
// v_i = c2 (R_i0 c1 + R_i1 s1) + R_i2 s2, so each component is one multiply-add per cell from
// a per-pan coefficient a_i[k] and a per-tilt pair (c2, R_i2 s2).
class LevelRays {
  public:
    LevelRays(const BubbleGrid& grid, const Attitude& att)
        : t_(grid_trig(grid)), identity_(att.pitch == 0.0 && att.roll == 0.0) {
        if (identity_) return;
        const Eigen::Matrix3d r = level_rotation(att);
        const int np = grid.n_pan(), nt = grid.n_tilt();
        for (int i = 0; i < 3; ++i) {
            a_[i].resize(np);
            b_[i].resize(nt);
            for (int k = 0; k < np; ++k) a_[i][k] = r(i, 0) * t_.c1[k] + r(i, 1) * t_.s1[k];
            for (int j = 0; j < nt; ++j) b_[i][j] = r(i, 2) * t_.s2[j];
        }
    }

    bool identity() const { return identity_; }
    const GridTrig& trig() const { return t_; }
    const double* a(int i) const { return a_[i].data(); }
    const double* b(int i) const { return b_[i].data(); }

  private:
    const GridTrig& t_;
    bool identity_;
    std::vector<double> a_[3], b_[3];
};

// One pan's profile in structure-of-arrays form, sorted by d. d_lo[s] = d[s - 1] (0 for s = 0)
// is the near end of the gap before point s.
struct Workspace {
    std::vector<double> d, z, sn, cs, w0, w1, left, d_lo;
    std::vector<int> row;
    // Suffix sums of the sloped group and the per-split results of the search.
    std::vector<double> sw, swd, swdd, swz, swzz, swdz, cost, slope, lam, icept;

    explicit Workspace(int n) {
        for (auto* v : {&d, &z, &sn, &cs, &w0, &w1, &sw, &swd, &swdd, &swz, &swzz, &swdz, &cost,
                        &slope, &lam, &icept}) {
            v->resize(n);
        }
        left.resize(n + 1);
        d_lo.resize(n + 1);
        row.resize(n);
    }
};

struct Split {
    int s = -1;      // number of points on the ground
    double b = 0.0;  // slope tan(theta) of the sloped line
    double lambda = kInf;
    double cost = kInf;  // weighted residual sum of squares
};

// The fit of one split s from the suffix sums (W, Wd, Wdd, Wz, Wzz, Wdz) of its sloped group
// [s, n) and the gap [lo, hi] = [d_{s-1}, d_s] before it. The weighted line z = a + b d meets
// the ground at lambda = -a / b; when that falls outside the gap, the line is held to a hinge at
// the nearer end lc of the gap, z = bc (d - lc). With det = W Wdd - Wd^2 > 0, b = num / det and
// the gap tests are done on num and det without dividing; b and a share one
// reciprocal. Writes the cost (weighted residual sum of squares, +inf if neither fit exists),
// the slope, the hinge point and the intercept a (NaN for a hinge).
struct SplitSums {
    const double *W, *Wd, *Wdd, *Wz, *Wzz, *Wdz, *lo, *hi, *left;
    double *cost, *slope, *lam, *icept;
};

inline void fit_split(const SplitSums& p, int s) {
    const double W = p.W[s], Wd = p.Wd[s], Wdd = p.Wdd[s], Wz = p.Wz[s], Wzz = p.Wzz[s],
                 Wdz = p.Wdz[s], lo = p.lo[s], hi = p.hi[s];
    const double det = W * Wdd - Wd * Wd;
    const bool det_ok = det > 1e-12 * W * Wdd;
    const double num = det_ok ? W * Wdz - Wd * Wz : 0.0;
    const double detg = det_ok ? det : 1.0;
    // x = -a W and W b, each times det.
    const double x = num * Wd - Wz * detg, wb = W * num;
    const bool pos = num > 0.0;
    const bool below = pos ? x < lo * wb : x > lo * wb;
    const bool above = pos ? x > hi * wb : x < hi * wb;
    const bool has_b = num != 0.0;
    const bool inside = has_b & !below & !above;
    const double lc = has_b & above & !below ? hi : lo;
    const double sxz = Wdz - lc * Wz;
    const double sxx = Wdd - 2.0 * lc * Wd + lc * lc * W;
    const bool hinge_ok = sxx > 0.0;
    const double sxxg = hinge_ok ? sxx : 1.0;
    const double r = 1.0 / (detg * W);
    const double b = num * (r * W);
    const double a = (Wz - b * Wd) * (r * detg);
    const double bc = sxz / sxxg;
    const double sse_in = Wzz - a * Wz - b * Wdz;
    const double sse_c = Wzz - bc * sxz;
    const double sse = inside ? sse_in : sse_c;
    const double c = p.left[s] + (sse > 0.0 ? sse : 0.0 * sse);
    p.cost[s] = inside | hinge_ok ? c : kInf;
    p.slope[s] = inside ? b : bc;
    p.lam[s] = lc;
    p.icept[s] = inside ? a : kNaN;
}

// fit_split on four splits [s, s + 4) at once, operation for operation (no fused multiply-add,
// so the lanes give the scalar results).
__attribute__((target("avx2"))) inline void fit_split4(const SplitSums& p, int s) {
    const __m256d W = _mm256_loadu_pd(p.W + s), Wd = _mm256_loadu_pd(p.Wd + s);
    const __m256d Wdd = _mm256_loadu_pd(p.Wdd + s), Wz = _mm256_loadu_pd(p.Wz + s);
    const __m256d Wzz = _mm256_loadu_pd(p.Wzz + s), Wdz = _mm256_loadu_pd(p.Wdz + s);
    const __m256d lo = _mm256_loadu_pd(p.lo + s), hi = _mm256_loadu_pd(p.hi + s);
    const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
    const __m256d det = _mm256_sub_pd(_mm256_mul_pd(W, Wdd), _mm256_mul_pd(Wd, Wd));
    const __m256d det_ok =
        _mm256_cmp_pd(det, _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(1e-12), W), Wdd), _CMP_GT_OQ);
    const __m256d num =
        _mm256_and_pd(det_ok, _mm256_sub_pd(_mm256_mul_pd(W, Wdz), _mm256_mul_pd(Wd, Wz)));
    const __m256d detg = _mm256_blendv_pd(one, det, det_ok);
    const __m256d x = _mm256_sub_pd(_mm256_mul_pd(num, Wd), _mm256_mul_pd(Wz, detg));
    const __m256d wb = _mm256_mul_pd(W, num);
    const __m256d pos = _mm256_cmp_pd(num, zero, _CMP_GT_OQ);
    const __m256d lw = _mm256_mul_pd(lo, wb), hw = _mm256_mul_pd(hi, wb);
    const __m256d below =
        _mm256_blendv_pd(_mm256_cmp_pd(x, lw, _CMP_GT_OQ), _mm256_cmp_pd(x, lw, _CMP_LT_OQ), pos);
    const __m256d above =
        _mm256_blendv_pd(_mm256_cmp_pd(x, hw, _CMP_LT_OQ), _mm256_cmp_pd(x, hw, _CMP_GT_OQ), pos);
    const __m256d has_b = _mm256_cmp_pd(num, zero, _CMP_NEQ_UQ);
    const __m256d inside = _mm256_andnot_pd(_mm256_or_pd(below, above), has_b);
    const __m256d lc =
        _mm256_blendv_pd(lo, hi, _mm256_andnot_pd(below, _mm256_and_pd(has_b, above)));
    const __m256d sxz = _mm256_sub_pd(Wdz, _mm256_mul_pd(lc, Wz));
    const __m256d sxx =
        _mm256_add_pd(_mm256_sub_pd(Wdd, _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(2.0), lc), Wd)),
                      _mm256_mul_pd(_mm256_mul_pd(lc, lc), W));
    const __m256d hinge_ok = _mm256_cmp_pd(sxx, zero, _CMP_GT_OQ);
    const __m256d sxxg = _mm256_blendv_pd(one, sxx, hinge_ok);
    const __m256d r = _mm256_div_pd(one, _mm256_mul_pd(detg, W));
    const __m256d b = _mm256_mul_pd(num, _mm256_mul_pd(r, W));
    const __m256d a =
        _mm256_mul_pd(_mm256_sub_pd(Wz, _mm256_mul_pd(b, Wd)), _mm256_mul_pd(r, detg));
    const __m256d bc = _mm256_div_pd(sxz, sxxg);
    const __m256d sse_in =
        _mm256_sub_pd(_mm256_sub_pd(Wzz, _mm256_mul_pd(a, Wz)), _mm256_mul_pd(b, Wdz));
    const __m256d sse_c = _mm256_sub_pd(Wzz, _mm256_mul_pd(bc, sxz));
    const __m256d sse = _mm256_blendv_pd(sse_c, sse_in, inside);
    const __m256d clip =
        _mm256_blendv_pd(_mm256_mul_pd(zero, sse), sse, _mm256_cmp_pd(sse, zero, _CMP_GT_OQ));
    const __m256d c = _mm256_add_pd(_mm256_loadu_pd(p.left + s), clip);
    _mm256_storeu_pd(p.cost + s,
                     _mm256_blendv_pd(_mm256_set1_pd(kInf), c, _mm256_or_pd(inside, hinge_ok)));
    _mm256_storeu_pd(p.slope + s, _mm256_blendv_pd(bc, b, inside));
    _mm256_storeu_pd(p.lam + s, lc);
    _mm256_storeu_pd(p.icept + s, _mm256_blendv_pd(_mm256_set1_pd(kNaN), a, inside));
}

// fit_split on eight splits [s, s + 8) at once (AVX-512), operation for operation.
__attribute__((target("avx512f"), optimize("fp-contract=off"))) inline void fit_split8(
    const SplitSums& p, int s) {
    const __m512d W = _mm512_loadu_pd(p.W + s), Wd = _mm512_loadu_pd(p.Wd + s);
    const __m512d Wdd = _mm512_loadu_pd(p.Wdd + s), Wz = _mm512_loadu_pd(p.Wz + s);
    const __m512d Wzz = _mm512_loadu_pd(p.Wzz + s), Wdz = _mm512_loadu_pd(p.Wdz + s);
    const __m512d lo = _mm512_loadu_pd(p.lo + s), hi = _mm512_loadu_pd(p.hi + s);
    const __m512d zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
    const __m512d det = _mm512_sub_pd(_mm512_mul_pd(W, Wdd), _mm512_mul_pd(Wd, Wd));
    const __mmask8 det_ok = _mm512_cmp_pd_mask(
        det, _mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(1e-12), W), Wdd), _CMP_GT_OQ);
    const __m512d num =
        _mm512_maskz_mov_pd(det_ok, _mm512_sub_pd(_mm512_mul_pd(W, Wdz), _mm512_mul_pd(Wd, Wz)));
    const __m512d detg = _mm512_mask_blend_pd(det_ok, one, det);
    const __m512d x = _mm512_sub_pd(_mm512_mul_pd(num, Wd), _mm512_mul_pd(Wz, detg));
    const __m512d wb = _mm512_mul_pd(W, num);
    const __mmask8 pos = _mm512_cmp_pd_mask(num, zero, _CMP_GT_OQ);
    const __m512d lw = _mm512_mul_pd(lo, wb), hw = _mm512_mul_pd(hi, wb);
    const __mmask8 below = (pos & _mm512_cmp_pd_mask(x, lw, _CMP_LT_OQ)) |
                           (~pos & _mm512_cmp_pd_mask(x, lw, _CMP_GT_OQ));
    const __mmask8 above = (pos & _mm512_cmp_pd_mask(x, hw, _CMP_GT_OQ)) |
                           (~pos & _mm512_cmp_pd_mask(x, hw, _CMP_LT_OQ));
    const __mmask8 has_b = _mm512_cmp_pd_mask(num, zero, _CMP_NEQ_UQ);
    const __mmask8 inside = has_b & ~below & ~above;
    const __m512d lc = _mm512_mask_blend_pd(has_b & above & ~below, lo, hi);
    const __m512d sxz = _mm512_sub_pd(Wdz, _mm512_mul_pd(lc, Wz));
    const __m512d sxx =
        _mm512_add_pd(_mm512_sub_pd(Wdd, _mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(2.0), lc), Wd)),
                      _mm512_mul_pd(_mm512_mul_pd(lc, lc), W));
    const __mmask8 hinge_ok = _mm512_cmp_pd_mask(sxx, zero, _CMP_GT_OQ);
    const __m512d sxxg = _mm512_mask_blend_pd(hinge_ok, one, sxx);
    const __m512d r = _mm512_div_pd(one, _mm512_mul_pd(detg, W));
    const __m512d b = _mm512_mul_pd(num, _mm512_mul_pd(r, W));
    const __m512d a =
        _mm512_mul_pd(_mm512_sub_pd(Wz, _mm512_mul_pd(b, Wd)), _mm512_mul_pd(r, detg));
    const __m512d bc = _mm512_div_pd(sxz, sxxg);
    const __m512d sse_in =
        _mm512_sub_pd(_mm512_sub_pd(Wzz, _mm512_mul_pd(a, Wz)), _mm512_mul_pd(b, Wdz));
    const __m512d sse_c = _mm512_sub_pd(Wzz, _mm512_mul_pd(bc, sxz));
    const __m512d sse = _mm512_mask_blend_pd(inside, sse_c, sse_in);
    const __m512d clip = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(sse, zero, _CMP_GT_OQ),
                                              _mm512_mul_pd(zero, sse), sse);
    const __m512d c = _mm512_add_pd(_mm512_loadu_pd(p.left + s), clip);
    _mm512_storeu_pd(p.cost + s, _mm512_mask_blend_pd(inside | hinge_ok, _mm512_set1_pd(kInf), c));
    _mm512_storeu_pd(p.slope + s, _mm512_mask_blend_pd(inside, bc, b));
    _mm512_storeu_pd(p.lam + s, lc);
    _mm512_storeu_pd(p.icept + s, _mm512_mask_blend_pd(inside, _mm512_set1_pd(kNaN), a));
}

// fit_split8 over splits [0, s_max] in steps of eight, as fit_splits_wide.
__attribute__((target("avx512f"), optimize("fp-contract=off"))) int fit_splits_512(
    const SplitSums& p, int s_max, double* least) {
    __m512d m = _mm512_set1_pd(kInf);
    int s = 0;
    for (; s + 7 <= s_max; s += 8) {
        fit_split8(p, s);
        const __m512d c = _mm512_loadu_pd(p.cost + s);
        m = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(c, m, _CMP_LT_OQ), m, c);  // NaN keeps m
    }
    double lanes[8];
    _mm512_storeu_pd(lanes, m);
    double l = kInf;
    for (double v : lanes) l = std::min(l, v);
    *least = l;
    return s;
}

bool cpu_has_avx512() {
    static const bool has = __builtin_cpu_supports("avx512f");
    return has;
}

bool cpu_has_avx2() {
    static const bool has = __builtin_cpu_supports("avx2");
    return has;
}

// fit_split4 over splits [0, s_max] in steps of four; returns where it stopped and the least
// cost so far (NaN costs never win).
__attribute__((target("avx2"))) int fit_splits_wide(const SplitSums& p, int s_max, double* least) {
    __m256d m = _mm256_set1_pd(kInf);
    int s = 0;
    for (; s + 3 <= s_max; s += 4) {
        fit_split4(p, s);
        m = _mm256_min_pd(_mm256_loadu_pd(p.cost + s), m);  // a NaN cost keeps m
    }
    double lanes[4];
    _mm256_storeu_pd(lanes, m);
    *least = std::min(std::min(lanes[0], lanes[1]), std::min(lanes[2], lanes[3]));
    return s;
}

// The largest i <= s_max with c[i] == v (one exists), four at a time from the top.
__attribute__((target("avx2"))) int last_equal_wide(const double* c, int s_max, double v) {
    const __m256d vv = _mm256_set1_pd(v);
    int i = s_max - 3;
    for (; i >= 0; i -= 4) {
        const int mask = _mm256_movemask_pd(_mm256_cmp_pd(_mm256_loadu_pd(c + i), vv, _CMP_EQ_OQ));
        if (mask) return i + 31 - __builtin_clz(static_cast<unsigned>(mask));
    }
    for (i += 3; !(c[i] == v); --i) {
    }
    return i;
}

// Breakpoint search over a profile of n points sorted by d: points [0, s) on z = 0, points
// [s, n) on the line z = b (d - lambda) (lambda in [d_{s-1}, d_s], the line meets the ground
// between the two groups). w1: weights of each point's residual on the sloped line; ws.left
// holds the prefix sums of the ground residuals w0 z^2. Every split comes from suffix sums, O(n)
// in all. Returns the best split (first strict minimum in the order flat, s = n - min_points,
// ..., 0, i.e. the largest s of the least cost); s == n is the flat model. kWide: four splits
// per step on AVX2 lanes (the same arithmetic, so the same result).
template <bool kWide>
inline Split search_impl(Workspace& ws, int n, int min_points) {
    const double* __restrict d = ws.d.data();
    const double* __restrict z = ws.z.data();
    const double* __restrict w1 = ws.w1.data();
    double* __restrict sw = ws.sw.data();
    double* __restrict swd = ws.swd.data();
    double* __restrict swdd = ws.swdd.data();
    double* __restrict swz = ws.swz.data();
    double* __restrict swzz = ws.swzz.data();
    double* __restrict swdz = ws.swdz.data();
    double W = 0, Wd = 0, Wdd = 0, Wz = 0, Wzz = 0, Wdz = 0;
    for (int s = n - 1; s >= 0; --s) {
        const double w = w1[s], wd = w * d[s], wz = w * z[s];
        W += w, Wd += wd, Wdd += wd * d[s], Wz += wz, Wzz += wz * z[s], Wdz += wd * z[s];
        sw[s] = W, swd[s] = Wd, swdd[s] = Wdd, swz[s] = Wz, swzz[s] = Wzz, swdz[s] = Wdz;
    }
    const int s_max = n - min_points;  // the sloped line needs min_points points
    const SplitSums p{sw,
                      swd,
                      swdd,
                      swz,
                      swzz,
                      swdz,
                      ws.d_lo.data(),
                      d,
                      ws.left.data(),
                      ws.cost.data(),
                      ws.slope.data(),
                      ws.lam.data(),
                      ws.icept.data()};
    const double* cost = ws.cost.data();
    int s = 0;
    double least = kInf;
    if constexpr (kWide) {
        // Eight lanes where there is AVX-512, then four, then one at a time.
        double l8 = kInf;
        if (cpu_has_avx512()) s = fit_splits_512(p, s_max, &l8);
        double l4 = kInf;
        const SplitSums rest{p.W + s,     p.Wd + s,  p.Wdd + s,  p.Wz + s,   p.Wzz + s,
                             p.Wdz + s,   p.lo + s,  p.hi + s,   p.left + s, p.cost + s,
                             p.slope + s, p.lam + s, p.icept + s};
        s += fit_splits_wide(rest, s_max - s, &l4);
        least = std::min(l8, l4);
    }
    for (; s <= s_max; ++s) {
        fit_split(p, s);
        if (cost[s] < least) least = cost[s];
    }
    Split best;
    best.s = n;
    best.cost = ws.left[n];
    if (least < best.cost) {
        int i = s_max;
        if constexpr (kWide) {
            i = last_equal_wide(cost, s_max, least);
        } else {
            while (!(cost[i] == least)) --i;
        }
        best.s = i, best.cost = least, best.b = ws.slope[i];
        const double a = ws.icept[i];
        best.lambda = std::isnan(a) ? ws.lam[i] : -a / best.b;
    }
    return best;
}

// Runs body(k0, k1) over [0, n) split into n_threads contiguous chunks.
template <typename Body>
void parallel_chunks(int n, int n_threads, const Body& body) {
    const int t = std::max(1, std::min(n_threads, n));
    if (t == 1) {
        body(0, n);
        return;
    }
    std::vector<std::thread> pool;
    for (int i = 1; i < t; ++i) pool.emplace_back(body, n * i / t, n * (i + 1) / t);
    body(0, n / t);
    for (auto& th : pool) th.join();
}

// w[i] = 1 / max(|sn[i] - b cs[i]|, kGrazeFloor)^2 (the inverse range-noise variance of a
// height residual), four at a time.
__attribute__((target("avx2"))) int noise_weights_wide(const double* sn, const double* cs, double b,
                                                       double* w, int n) {
    const __m256d vb = _mm256_set1_pd(b), floor = _mm256_set1_pd(kGrazeFloor);
    const __m256d one = _mm256_set1_pd(1.0), abs_mask = _mm256_set1_pd(-0.0);
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        const __m256d g = _mm256_andnot_pd(
            abs_mask,
            _mm256_sub_pd(_mm256_loadu_pd(sn + i), _mm256_mul_pd(vb, _mm256_loadu_pd(cs + i))));
        const __m256d gf = _mm256_max_pd(g, floor);
        _mm256_storeu_pd(w + i, _mm256_div_pd(one, _mm256_mul_pd(gf, gf)));
    }
    return i;
}

template <bool kWide>
inline void noise_weights(const double* sn, const double* cs, double b, double* w, int n) {
    int i = 0;
    if constexpr (kWide) i = noise_weights_wide(sn, cs, b, w, n);
    for (; i < n; ++i) {
        const double g = std::max(std::abs(sn[i] - b * cs[i]), kGrazeFloor);
        w[i] = 1.0 / (g * g);
    }
}

// atan on four lanes, to double precision: Cephes' reduction to |x| <= tan(pi / 8) and its
// rational approximation (relative error about 2e-16, as the C library's).
__attribute__((target("avx2"))) inline __m256d atan4(__m256d x) {
    const __m256d sign_mask = _mm256_set1_pd(-0.0), one = _mm256_set1_pd(1.0);
    const __m256d sign = _mm256_and_pd(x, sign_mask), xa = _mm256_andnot_pd(sign_mask, x);
    const __m256d big = _mm256_cmp_pd(xa, _mm256_set1_pd(2.41421356237309504880), _CMP_GT_OQ);
    const __m256d mid = _mm256_andnot_pd(big, _mm256_cmp_pd(xa, _mm256_set1_pd(0.66), _CMP_GT_OQ));
    // big: -1 / x, mid: (x - 1) / (x + 1), else x.
    const __m256d num = _mm256_blendv_pd(_mm256_blendv_pd(xa, _mm256_sub_pd(xa, one), mid),
                                         _mm256_set1_pd(-1.0), big);
    const __m256d den =
        _mm256_blendv_pd(_mm256_blendv_pd(one, _mm256_add_pd(xa, one), mid), xa, big);
    const __m256d xr = _mm256_div_pd(num, den);
    const __m256d y0 =
        _mm256_blendv_pd(_mm256_blendv_pd(_mm256_setzero_pd(), _mm256_set1_pd(M_PI_4), mid),
                         _mm256_set1_pd(M_PI_2), big);
    const double more = 6.123233995736765886130E-17;
    const __m256d extra =
        _mm256_blendv_pd(_mm256_blendv_pd(_mm256_setzero_pd(), _mm256_set1_pd(0.5 * more), mid),
                         _mm256_set1_pd(more), big);
    const __m256d z = _mm256_mul_pd(xr, xr);
    __m256d pz = _mm256_set1_pd(-8.750608600031904122785E-1);
    for (double c : {-1.615753718733365076637E1, -7.500855792314704667340E1,
                     -1.228866684490136173410E2, -6.485021904942025371773E1}) {
        pz = _mm256_add_pd(_mm256_mul_pd(pz, z), _mm256_set1_pd(c));
    }
    __m256d qz = _mm256_add_pd(z, _mm256_set1_pd(2.485846490142306297962E1));
    for (double c : {1.650270098316988542046E2, 4.328810604912902668951E2,
                     4.853903996359136964868E2, 1.945506571482613964425E2}) {
        qz = _mm256_add_pd(_mm256_mul_pd(qz, z), _mm256_set1_pd(c));
    }
    const __m256d r = _mm256_div_pd(_mm256_mul_pd(z, pz), qz);
    const __m256d t = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(xr, r), xr), extra);
    return _mm256_or_pd(_mm256_add_pd(y0, t), sign);
}

// v[i] = atan(v[i]) for i < n, four at a time; returns how many were done.
__attribute__((target("avx2"))) int atan_in_place_wide(double* v, int n) {
    int i = 0;
    for (; i + 4 <= n; i += 4) _mm256_storeu_pd(v + i, atan4(_mm256_loadu_pd(v + i)));
    return i;
}

template <bool kWide>
inline void atan_in_place(double* v, int n) {
    int i = 0;
    if constexpr (kWide) i = atan_in_place_wide(v, n);
    for (; i < n; ++i) v[i] = std::atan(v[i]);
}

// Levelled sine and cosine of the tilts of one pan (see LevelRays), four tilts at a time;
// returns how many were done.
__attribute__((target("avx2"))) int levelled_pan_wide(const double* c2, double a0, double a1,
                                                      double a2, const double* b0, const double* b1,
                                                      const double* b2, double* sn, double* cs,
                                                      int nt) {
    const __m256d va0 = _mm256_set1_pd(a0), va1 = _mm256_set1_pd(a1), va2 = _mm256_set1_pd(a2);
    int j = 0;
    for (; j + 4 <= nt; j += 4) {
        const __m256d c = _mm256_loadu_pd(c2 + j);
        const __m256d x = _mm256_add_pd(_mm256_mul_pd(c, va0), _mm256_loadu_pd(b0 + j));
        const __m256d y = _mm256_add_pd(_mm256_mul_pd(c, va1), _mm256_loadu_pd(b1 + j));
        _mm256_storeu_pd(sn + j, _mm256_add_pd(_mm256_mul_pd(c, va2), _mm256_loadu_pd(b2 + j)));
        _mm256_storeu_pd(cs + j,
                         _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(x, x), _mm256_mul_pd(y, y))));
    }
    return j;
}

struct PanContext {
    const RangesRef& ranges;
    const LevelRays& rays;
    const GridTrig& trig;
    const SlopeOptions& options;
    double h, sigma, sin_max;
    int nt;
};

// The slope map of pans [k0, k1) (see slope_map). kWide: compiled for AVX2 lanes.
template <bool kWide>
__attribute__((always_inline)) inline void slope_pans(const PanContext& c, int k0, int k1,
                                                      SlopeMap& out) {
    const RangesRef& ranges = c.ranges;
    const LevelRays& rays = c.rays;
    const GridTrig& trig = c.trig;
    const SlopeOptions& options = c.options;
    const double h = c.h, sigma = c.sigma, sin_max = c.sin_max;
    const int nt = c.nt;
    Workspace ws(nt);
    // Levelled sine and cosine of each tilt of one pan (the tables themselves when level).
    std::vector<double> pan_sn(nt), pan_cs(nt);
    for (int k = k0; k < k1; ++k) {
        const double* sn_k = trig.s2.data();
        const double* cs_k = trig.c2.data();
        if (!rays.identity()) {
            const double a0 = rays.a(0)[k], a1 = rays.a(1)[k], a2 = rays.a(2)[k];
            const double *b0 = rays.b(0), *b1 = rays.b(1), *b2 = rays.b(2);
            int j0 = 0;
            if constexpr (kWide) {
                j0 = levelled_pan_wide(trig.c2.data(), a0, a1, a2, b0, b1, b2, pan_sn.data(),
                                       pan_cs.data(), nt);
            }
            for (int j = j0; j < nt; ++j) {
                const double c2 = trig.c2[j];
                const double x = c2 * a0 + b0[j], y = c2 * a1 + b1[j];
                pan_sn[j] = c2 * a2 + b2[j];
                pan_cs[j] = std::sqrt(x * x + y * y);
            }
            sn_k = pan_sn.data(), cs_k = pan_cs.data();
        }
        int n = 0;
        for (int j = 0; j < nt; ++j) {
            const double rho = ranges(j, k);
            if (!(rho > 0.0 && rho < kInf)) continue;  // NaN: no data, +inf: open
            if (!(sn_k[j] < sin_max)) continue;        // only rays looking down (f2 < f_H)
            const double d = rho * cs_k[j];
            if (d > options.max_distance) continue;
            ws.d[n] = d, ws.z[n] = h + rho * sn_k[j], ws.sn[n] = sn_k[j], ws.cs[n] = cs_k[j];
            ws.row[n++] = j;
        }
        out.n_points[k] = n;
        if (n < options.min_points) continue;
        // Rows ascend in tilt, so d is nearly sorted already: a stable insertion sort.
        for (int i = 1; i < n; ++i) {
            const double d = ws.d[i], z = ws.z[i], sn = ws.sn[i], cs = ws.cs[i];
            const int row = ws.row[i];
            int m = i;
            for (; m > 0 && ws.d[m - 1] > d; --m) {
                ws.d[m] = ws.d[m - 1], ws.z[m] = ws.z[m - 1], ws.sn[m] = ws.sn[m - 1];
                ws.cs[m] = ws.cs[m - 1], ws.row[m] = ws.row[m - 1];
            }
            ws.d[m] = d, ws.z[m] = z, ws.sn[m] = sn, ws.cs[m] = cs, ws.row[m] = row;
        }
        ws.d_lo[0] = 0.0;
        for (int i = 0; i < n; ++i) ws.d_lo[i + 1] = ws.d[i];

        // Each residual is weighted by the inverse of the variance range noise gives it: z on
        // the ground moves by d_rho sin f2, the residual z - b d on the sloped line by
        // d_rho (sin f2 - b cos f2). The first pass takes b = 0 (flat ground), each later one
        // the previous pass' slope. With no passes: plain least squares in height.
        const int passes = options.reweight_passes;
        if (passes > 0) {
            noise_weights<kWide>(ws.sn.data(), ws.cs.data(), 0.0, ws.w0.data(), n);
        } else {
            std::fill_n(ws.w0.begin(), n, 1.0);
            std::fill_n(ws.w1.begin(), n, 1.0);
        }
        ws.left[0] = 0.0;  // left[s] = sum_{i<s} w0 z^2
        for (int i = 0; i < n; ++i) ws.left[i + 1] = ws.left[i] + ws.w0[i] * ws.z[i] * ws.z[i];
        Split best;
        if (passes == 0) best = search_impl<kWide>(ws, n, options.min_points);
        for (int pass = 0; pass < passes; ++pass) {
            const double b = pass > 0 && best.s < n ? best.b : 0.0;
            if (b == 0.0) {  // flat ground: the ground weights
                std::copy_n(ws.w0.begin(), n, ws.w1.begin());
            } else {
                noise_weights<kWide>(ws.sn.data(), ws.cs.data(), b, ws.w1.data(), n);
            }
            best = search_impl<kWide>(ws, n, options.min_points);
        }
        const double flat_cost = ws.left[n];
        // With the weights the costs are in range units: the gain counts noise variances.
        const double gain = (flat_cost - best.cost) / (sigma * sigma);
        const double theta = std::atan(best.b);
        const bool sloped =
            best.s < n && gain > options.min_gain && std::abs(theta) >= options.min_slope;

        double sse = 0.0;
        if (!sloped) {
            for (int i = 0; i < n; ++i) sse += ws.z[i] * ws.z[i];
            out.kind[k] = SlopeKind::kFlat;
            out.theta[k] = 0.0;
            out.lambda1[k] = kInf;
        } else {
            // Eq 2.2: beyond f2* a ramp returns rho < h / |sin f2| (z > 0), an incline the
            // opposite; the sign of the fitted line's heights is that test.
            out.kind[k] = best.b > 0.0 ? SlopeKind::kRamp : SlopeKind::kIncline;
            out.theta[k] = theta;
            out.lambda1[k] = best.lambda;
            out.f2_star[k] = -std::atan2(h, best.lambda);
            int m = 0;  // cells with a per-tilt slope, gathered in ws.cost / ws.lam
            for (int i = 0; i < n; ++i) {
                const double run = ws.d[i] - best.lambda;
                const double model = run > 0.0 ? best.b * run : 0.0;
                sse += (ws.z[i] - model) * (ws.z[i] - model);
                // Eq 2.11's per-tilt slope: the point seen from the slope start.
                if (run >= options.tilt_slope_min_run) {
                    ws.cost[m] = ws.z[i] / run;
                    ws.row[m++] = ws.row[i];
                }
            }
            atan_in_place<kWide>(ws.cost.data(), m);
            for (int i = 0; i < m; ++i) out.tilt_theta(ws.row[i], k) = ws.cost[i];
        }
        out.rms[k] = std::sqrt(sse / n);
    }
}

__attribute__((target("avx2"))) void slope_pans_avx2(const PanContext& c, int k0, int k1,
                                                     SlopeMap& out) {
    slope_pans<true>(c, k0, k1, out);
}

}  // namespace

SlopeMap slope_map(const Bubble& bubble, double sensor_height, const SlopeOptions& options,
                   const Attitude& attitude) {
    return slope_map(bubble.ranges(), bubble.grid(), sensor_height, options, attitude);
}

SlopeMap slope_map(const RangesRef& ranges, const BubbleGrid& grid, double sensor_height,
                   const SlopeOptions& options, const Attitude& attitude) {
    check_inputs(ranges, grid, sensor_height);
    if (options.min_points < 2) throw std::invalid_argument("options.min_points must be >= 2");
    if (options.n_threads < 1) throw std::invalid_argument("options.n_threads must be >= 1");
    const int nt = grid.n_tilt(), np = grid.n_pan();
    const double h = sensor_height;
    const double sigma = std::max(options.range_noise, 1e-3);
    const double sin_max = std::sin(std::min(options.max_tilt, 0.0));
    const LevelRays rays(grid, attitude);
    const GridTrig& trig = rays.trig();

    SlopeMap out;
    out.kind.assign(np, SlopeKind::kUnknown);
    out.theta = Eigen::VectorXd::Constant(np, kNaN);
    out.lambda1 = Eigen::VectorXd::Constant(np, kNaN);
    out.f2_star = Eigen::VectorXd::Constant(np, kNaN);
    out.rms = Eigen::VectorXd::Constant(np, kNaN);
    out.n_points = Eigen::VectorXi::Zero(np);
    out.tilt_theta = Surface::Constant(nt, np, kNaN);

    parallel_chunks(np, options.n_threads, [&](int k0, int k1) {
        const PanContext c{ranges, rays, trig, options, h, sigma, sin_max, nt};
        if (cpu_has_avx2()) {
            slope_pans_avx2(c, k0, k1, out);
        } else {
            slope_pans<false>(c, k0, k1, out);
        }
    });
    return out;
}

ElevationMap elevation_map(const Bubble& bubble, const SlopeMap& slopes, double sensor_height,
                           const Attitude& attitude, int n_threads) {
    return elevation_map(bubble.ranges(), bubble.grid(), slopes, sensor_height, attitude,
                         n_threads);
}

namespace {

// elevation_row on four pans at a time (the same operations); returns how many pans were done.
__attribute__((target("avx2"))) int elevation_row_wide(
    bool level, const double* __restrict rho, int np, double h, double c2, double s2,
    const GridTrig& t, const LevelRays& rays, int j, const double* __restrict tn,
    const double* __restrict lam, const double* __restrict unknown, double* __restrict ox,
    double* __restrict oy, double* __restrict oc, double* __restrict oz, double* __restrict om) {
    const __m256d vc2 = _mm256_set1_pd(c2), vh = _mm256_set1_pd(h), zero = _mm256_setzero_pd();
    const __m256d nan = _mm256_set1_pd(kNaN), inf = _mm256_set1_pd(kInf);
    const double* p0 = level ? t.c1.data() : rays.a(0);
    const double* p1 = level ? t.s1.data() : rays.a(1);
    const double* p2 = level ? t.c1.data() : rays.a(2);
    const __m256d b0 = _mm256_set1_pd(level ? 0.0 : rays.b(0)[j]);
    const __m256d b1 = _mm256_set1_pd(level ? 0.0 : rays.b(1)[j]);
    const __m256d b2 = _mm256_set1_pd(level ? 0.0 : rays.b(2)[j]);
    int k = 0;
    for (; k + 4 <= np; k += 4) {
        const __m256d r0 = _mm256_loadu_pd(rho + k);
        const __m256d ok =
            _mm256_and_pd(_mm256_cmp_pd(r0, zero, _CMP_GE_OQ), _mm256_cmp_pd(r0, inf, _CMP_LT_OQ));
        const __m256d r = _mm256_blendv_pd(nan, r0, ok);
        __m256d vx, vy, vz, vc;
        if (level) {
            vx = _mm256_mul_pd(vc2, _mm256_loadu_pd(p0 + k));
            vy = _mm256_mul_pd(vc2, _mm256_loadu_pd(p1 + k));
            vz = _mm256_set1_pd(s2), vc = vc2;
        } else {
            vx = _mm256_add_pd(_mm256_mul_pd(vc2, _mm256_loadu_pd(p0 + k)), b0);
            vy = _mm256_add_pd(_mm256_mul_pd(vc2, _mm256_loadu_pd(p1 + k)), b1);
            vz = _mm256_add_pd(_mm256_mul_pd(vc2, _mm256_loadu_pd(p2 + k)), b2);
            vc = _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(vx, vx), _mm256_mul_pd(vy, vy)));
        }
        _mm256_storeu_pd(ox + k, _mm256_mul_pd(r, vx));
        _mm256_storeu_pd(oy + k, _mm256_mul_pd(r, vy));
        const __m256d d = _mm256_mul_pd(r, vc);
        _mm256_storeu_pd(oc + k, d);
        _mm256_storeu_pd(om + k, _mm256_add_pd(vh, _mm256_mul_pd(r, vz)));
        const __m256d run = _mm256_sub_pd(d, _mm256_loadu_pd(lam + k));
        // std::max(run, 0): run where !(run < 0), so a NaN run stays NaN.
        const __m256d pos = _mm256_blendv_pd(run, zero, _mm256_cmp_pd(run, zero, _CMP_LT_OQ));
        const __m256d slope = _mm256_mul_pd(_mm256_loadu_pd(tn + k), pos);
        _mm256_storeu_pd(oz + k, _mm256_add_pd(_mm256_add_pd(slope, _mm256_loadu_pd(unknown + k)),
                                               _mm256_mul_pd(zero, r)));
    }
    return k;
}

// One tilt row of the local terrain map (2.22-2.26), branch-free over the pans.
template <bool kLevel>
void elevation_row(int k0, const double* __restrict rho, int np, double h, double c2, double s2,
                   const GridTrig& t, const LevelRays& rays, int j, const double* __restrict tn,
                   const double* __restrict lam, const double* __restrict unknown,
                   double* __restrict ox, double* __restrict oy, double* __restrict oc,
                   double* __restrict oz, double* __restrict om) {
    const double* __restrict c1 = t.c1.data();
    const double* __restrict s1 = t.s1.data();
    const double *a0 = rays.a(0), *a1 = rays.a(1), *a2 = rays.a(2);
    const double b0 = kLevel ? 0.0 : rays.b(0)[j], b1 = kLevel ? 0.0 : rays.b(1)[j];
    const double b2 = kLevel ? 0.0 : rays.b(2)[j];
    for (int k = k0; k < np; ++k) {
        const double r0 = rho[k];
        // NaN where the cell has no finite range (NaN, +inf, or negative).
        const double r = (r0 >= 0.0) & (r0 < kInf) ? r0 : kNaN;
        double vx, vy, vz, vc;
        if (kLevel) {
            vx = c2 * c1[k], vy = c2 * s1[k], vz = s2, vc = c2;
        } else {
            vx = c2 * a0[k] + b0, vy = c2 * a1[k] + b1, vz = c2 * a2[k] + b2;
            vc = std::sqrt(vx * vx + vy * vy);
        }
        ox[k] = r * vx;  // 2.22, delta c along the (levelled) pan direction
        oy[k] = r * vy;
        const double d = r * vc;  // 2.23 / 2.25: lambda1 + lambda2 (+ lambda8) = rho cos f2
        oc[k] = d;
        om[k] = h + r * vz;
        // 2.23-2.26: 0 before lambda1, tan(theta) times the run beyond it; 0 * r is NaN where
        // the cell has no range.
        const double run = d - lam[k];
        const double slope = tn[k] * std::max(run, 0.0);
        oz[k] = slope + unknown[k] + 0.0 * r;
    }
}

}  // namespace

ElevationMap elevation_map(const RangesRef& ranges, const BubbleGrid& grid, const SlopeMap& slopes,
                           double sensor_height, const Attitude& attitude, int n_threads) {
    check_inputs(ranges, grid, sensor_height);
    const int nt = grid.n_tilt(), np = grid.n_pan();
    if (static_cast<int>(slopes.kind.size()) != np || slopes.theta.size() != np ||
        slopes.lambda1.size() != np) {
        throw std::invalid_argument("slopes must hold one entry per pan of the bubble's grid");
    }
    if (n_threads < 1) throw std::invalid_argument("n_threads must be >= 1");
    const double h = sensor_height;
    const LevelRays rays(grid, attitude);
    const GridTrig& trig = rays.trig();
    ElevationMap m;
    m.dc_x.resize(nt, np);
    m.dc_y.resize(nt, np);
    m.dc.resize(nt, np);
    m.dz.resize(nt, np);
    m.dz_measured.resize(nt, np);
    // Per pan: flat is tan 0 from +inf on, unknown adds NaN.
    std::vector<double> tn(np), lam(np), unknown(np);
    for (int k = 0; k < np; ++k) {
        const SlopeKind kind = slopes.kind[k];
        const bool sloped = kind == SlopeKind::kRamp || kind == SlopeKind::kIncline;
        tn[k] = sloped ? std::tan(slopes.theta[k]) : 0.0;
        lam[k] = sloped ? slopes.lambda1[k] : kInf;
        unknown[k] = kind == SlopeKind::kUnknown ? kNaN : 0.0;
    }
    parallel_chunks(nt, n_threads, [&](int j0, int j1) {
        for (int j = j0; j < j1; ++j) {
            const double* rho =
                ranges.data() + static_cast<std::ptrdiff_t>(j) * ranges.outerStride();
            auto row = [&](Surface& s) { return s.data() + static_cast<std::ptrdiff_t>(j) * np; };
            const double c2 = trig.c2[j], s2 = trig.s2[j];
            const bool level = rays.identity();
            const int k0 =
                cpu_has_avx2()
                    ? elevation_row_wide(level, rho, np, h, c2, s2, trig, rays, j, tn.data(),
                                         lam.data(), unknown.data(), row(m.dc_x), row(m.dc_y),
                                         row(m.dc), row(m.dz), row(m.dz_measured))
                    : 0;
            if (level) {
                elevation_row<true>(k0, rho, np, h, c2, s2, trig, rays, j, tn.data(), lam.data(),
                                    unknown.data(), row(m.dc_x), row(m.dc_y), row(m.dc), row(m.dz),
                                    row(m.dz_measured));
            } else {
                elevation_row<false>(k0, rho, np, h, c2, s2, trig, rays, j, tn.data(), lam.data(),
                                     unknown.data(), row(m.dc_x), row(m.dc_y), row(m.dc), row(m.dz),
                                     row(m.dz_measured));
            }
        }
    });
    return m;
}

Surface two_plane_ranges(const BubbleGrid& grid, const Eigen::VectorXd& theta,
                         const Eigen::VectorXd& lambda1, double sensor_height) {
    if (!(sensor_height > 0.0) || !std::isfinite(sensor_height)) {
        throw std::invalid_argument("sensor_height must be a positive finite height in metres");
    }
    const int nt = grid.n_tilt(), np = grid.n_pan();
    if (theta.size() != np || lambda1.size() != np) {
        throw std::invalid_argument("theta and lambda1 must hold one value per pan");
    }
    const double h = sensor_height;
    Surface out(nt, np);
    for (int k = 0; k < np; ++k) {
        const double g = std::tan(theta[k]), lam = lambda1[k];
        const bool flat = theta[k] == 0.0 || lam == kInf;
        for (int j = 0; j < nt; ++j) {
            const double f2 = grid.tilt(j), s2 = std::sin(f2), c2 = std::cos(f2);
            if (std::isnan(theta[k]) || std::isnan(lam)) {
                out(j, k) = kNaN;
                continue;
            }
            // Ground z = 0 first (Eq 2.1) when the ray lands before the slope starts.
            if (s2 < 0.0 && (flat || h * c2 / -s2 <= lam)) {
                out(j, k) = h / -s2;
                continue;
            }
            const double den = g * c2 - s2;  // ray meets z = g (d - lambda1) at t = (h + g l) / den
            out(j, k) = (!flat && den > 0.0) ? (h + g * lam) / den : kInf;
        }
    }
    return out;
}

}  // namespace bubble
