// The explorer's per-bubble obstacle geometry: see bubble/openings.hpp. The arithmetic mirrors
// the numpy reference in explorer.py operation by operation (no fused multiply-add: the core is
// built for baseline x86-64), so results are bit-identical to it.
#include "bubble/openings.hpp"

#include <cmath>
#include <limits>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace bubble {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.14159265358979323846;

// np.maximum(x, 0): NaN stays NaN. With SSE2 one maxsd (0 > x ? 0 : x, the second operand when
// either is NaN): the compiler's branch here mispredicts on every other return.
inline double MaxZero(double x) {
#if defined(__SSE2__)
    return _mm_cvtsd_f64(_mm_max_sd(_mm_set_sd(0.0), _mm_set_sd(x)));
#else
    return 0.0 > x ? 0.0 : x;
#endif
}
}  // namespace

void ObstacleMask(const double* ranges, std::size_t n_tilt, std::size_t n_pan, const double* tilt,
                  const double* cos_tilt, const double* sin_tilt, double sensor_height,
                  double max_step, double slope, std::uint8_t* mask, double* profile) {
    const std::size_t n = n_tilt * n_pan;
    // reused between calls: a fresh 2 x 180 kB per bubble costs more in page faults than the
    // work itself
    thread_local std::vector<double> dh, z;
    if (dh.size() < n) {
        dh.resize(n);
        z.resize(n);
    }
    double* __restrict dhp = dh.data();
    double* __restrict zp = z.data();
    std::uint8_t* __restrict mp = mask;
    for (std::size_t i = 0; i < n_tilt; ++i) {
        const bool up = tilt[i] >= -1e-9;
        const double ct = cos_tilt[i], st = sin_tilt[i];
        const double* __restrict row = ranges + i * n_pan;
        for (std::size_t j = 0; j < n_pan; ++j) {
            const std::size_t c = i * n_pan + j;
            const double r = row[j];
            const bool finite = std::isfinite(r);
            const double h = finite ? r * ct : kNaN;
            const double zz = finite ? sensor_height + r * st : kNaN;
            dhp[c] = h;
            zp[c] = zz;
            mp[c] = finite & (up | ((zz > max_step) & (h < 2.0)));
        }
    }
    for (std::size_t k : {1, 3, 6}) {  // short and longer baselines: faces, too-steep slopes
        if (k >= n_tilt) break;
        const std::size_t off = k * n_pan;
        for (std::size_t c = off; c < n; ++c) {
            const double dz = zp[c] - zp[c - off];
            const double dd = dhp[c] - dhp[c - off];
            // dz and dd are NaN together (a non-finite return): dz > ... is then false, as in numpy
            mp[c] |= dz > 0.03 + slope * MaxZero(dd);
        }
    }
    for (std::size_t j = 0; j < n_pan; ++j) profile[j] = kInf;
    for (std::size_t i = 0; i < n_tilt; ++i) {
        for (std::size_t j = 0; j < n_pan; ++j) {
            const std::size_t c = i * n_pan + j;
            const double v = mp[c] ? dhp[c] : kInf;
            profile[j] = v < profile[j] ? v : profile[j];
        }
    }
}

std::vector<double> FreeRanges(const double* pans, std::size_t n, const double* d, const double* pg,
                               std::size_t m, double half_width) {
    std::vector<double> out(n, kInf);
    const double two_pi = 2.0 * kPi;
    const double bound = half_width * (1.0 + 1e-9);
    for (std::size_t p = 0; p < n; ++p) {
        const double pan = pans[p];
        double best = kInf;
        for (std::size_t i = 0; i < m; ++i) {
            const double delta = pg[i] - pan;
            // the angle wrapped to [-pi, pi] (to ~1e-15): a point behind (|x| > pi / 2) has
            // cos < 0, one beside has |d sin| >= d 2 |x| / pi (Jordan): neither can qualify
            const double x = std::fabs(delta - two_pi * std::nearbyint(delta / two_pi)) - 1e-9;
            if (x > 0.5 * kPi || d[i] * (2.0 / kPi) * x > bound) continue;
            const double fwd = d[i] * std::cos(delta);
            if (!(fwd > 0.05) || !(std::fabs(d[i] * std::sin(delta)) < half_width)) continue;
            if (fwd < best) best = fwd;
        }
        out[p] = best;
    }
    return out;
}

}  // namespace bubble
