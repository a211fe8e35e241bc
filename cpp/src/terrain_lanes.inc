// The slope map's per-pan fit (terrain.cpp) with one pan per vector lane. terrain.cpp includes
// this file once per instruction set, inside its own namespace, with KW (lanes: 8 AVX-512,
// 4 AVX2, 2 SSE2) defined and contraction into fused multiply-adds off, so every lane does the
// same IEEE operations in the same order: the result of a pan depends neither on the
// instruction set nor on which pans share its vector.
//
// A vector holds KW neighbouring pans. Their tilt rows are contiguous in the ranges, so a
// profile point of every lane is one load. Each lane's profile is sorted by d (stable, the
// unusable cells last with zero weight); the breakpoint search then runs over the splits from
// the far end in, summing each lane's sloped group as it goes, and keeps per lane the first
// strict minimum of the cost in the order flat, s = n - min_points, ..., 0.

typedef double vd __attribute__((vector_size(KW * 8)));
typedef long long vm __attribute__((vector_size(KW * 8)));

inline vd splat(double x) { return vd{} + x; }

inline vd load(const double* p, int n, double fill) {
    vd v;
    if (n == KW) {
        std::memcpy(&v, p, sizeof v);
    } else {
        v = splat(fill);
        for (int l = 0; l < n; ++l) v[l] = p[l];
    }
    return v;
}

inline vd vsqrt(vd x) {
#if KW == 8
    return (vd)_mm512_mask_sqrt_pd((__m512d)x, 0xFF, (__m512d)x);
#elif KW == 4
    return (vd)_mm256_sqrt_pd((__m256d)x);
#else
    return (vd)_mm_sqrt_pd((__m128d)x);
#endif
}

inline vd vabs(vd x) { return (vd)((vm)x & (vm{} + 0x7fffffffffffffffLL)); }

inline bool any(vm m) {
    long long r = 0;
    for (int l = 0; l < KW; ++l) r |= m[l];
    return r != 0;
}

// Inverse range-noise variance of a height residual on the line of slope b:
// 1 / max(|sn - b cs|, kGrazeFloor)^2.
inline vd noise_weight(vd sn, vd cs, vd b) {
    const vd g = vabs(sn - b * cs), f = splat(kGrazeFloor);
    const vd gf = g < f ? f : g;
    return 1.0 / (gf * gf);
}

// atan to double precision: Cephes' reduction to |x| <= tan(pi / 8) and its rational
// approximation (relative error about 2e-16, as the C library's).
inline vd vatan(vd x) {
    const vm sign_mask = vm{} + static_cast<long long>(0x8000000000000000ULL);
    const vm sign = (vm)x & sign_mask;
    const vd xa = (vd)((vm)x & ~sign_mask), one = splat(1.0);
    const vm big = xa > 2.41421356237309504880;
    const vm mid = ~big & (xa > 0.66);
    // big: -1 / x, mid: (x - 1) / (x + 1), else x.
    const vd num = big ? splat(-1.0) : mid ? xa - one : xa;
    const vd den = big ? xa : mid ? xa + one : one;
    const vd xr = num / den;
    const double more = 6.123233995736765886130E-17;
    const vd y0 = big ? splat(M_PI_2) : mid ? splat(M_PI_4) : splat(0.0);
    const vd extra = big ? splat(more) : mid ? splat(0.5 * more) : splat(0.0);
    const vd z = xr * xr;
    vd pz = splat(-8.750608600031904122785E-1);
    for (double c : {-1.615753718733365076637E1, -7.500855792314704667340E1,
                     -1.228866684490136173410E2, -6.485021904942025371773E1}) {
        pz = pz * z + c;
    }
    vd qz = z + 2.485846490142306297962E1;
    for (double c : {1.650270098316988542046E2, 4.328810604912902668951E2,
                     4.853903996359136964868E2, 1.945506571482613964425E2}) {
        qz = qz * z + c;
    }
    const vd r = z * pz / qz;
    const vd t = xr * r + xr + extra;
    return (vd)((vm)(y0 + t) | sign);
}

// The lanes' profile points and their buffers; kept across the batches of a thread.
class Lanes {
  private:
    std::vector<double> store_;

  public:
    vd *d, *z, *sn, *cs, *w0, *w1, *left;  // [point], left [nt + 1]
    vm* ok;
    std::vector<int> row;  // tilt row of each sorted point, [point * KW + lane]
    std::vector<double> td, tz, tsn, tcs;
    std::vector<int> trow;

    explicit Lanes(int nt)
        : store_(static_cast<size_t>(8 * nt + 1) * KW + 8),
          row(static_cast<size_t>(nt) * KW),
          td(nt),
          tz(nt),
          tsn(nt),
          tcs(nt),
          trow(nt) {
        // Vectors sit on their natural (64-byte) boundary inside one buffer.
        const auto base = reinterpret_cast<std::uintptr_t>(store_.data());
        vd* p = reinterpret_cast<vd*>((base + 63) & ~std::uintptr_t{63});
        for (vd** v : {&d, &z, &sn, &cs, &w0, &w1}) *v = p, p += nt;
        left = p, p += nt + 1;
        ok = reinterpret_cast<vm*>(p);
    }
};

struct Best {
    vd s, cost, b, icept, lam;  // split (n: flat), its cost, slope, intercept (NaN: hinge), hinge
};

// The breakpoint search of every lane for the weights w1 (as the numpy reference's
// _search_numpy, one split at a time). Splits s <= n - min_points; the fit of
// split s: the weighted line z = a + b d through the sloped group [s, n) meets the ground at
// lambda = -a / b; when that falls outside the gap [d_{s-1}, d_s] before the group, the line is
// held to a hinge at the nearer end lc of the gap, z = bc (d - lc). The gap tests are done on
// num and det (b = num / det) without dividing.
inline Best search(const Lanes& ws, int nt, vd n, int min_points) {
    const vd* d = ws.d;
    const vd* z = ws.z;
    const vd* w1 = ws.w1;
    const vd zero = splat(0.0), one = splat(1.0), inf = splat(kInf), nan = splat(kNaN);
    Best best{n, ws.left[nt], zero, nan, inf};  // the unusable tail adds zeros: left[nt] = left[n]
    const vd s_last = n - static_cast<double>(min_points);
    vd W = zero, Wd = zero, Wdd = zero, Wz = zero, Wzz = zero, Wdz = zero;
    for (int s = nt - 1; s >= 0; --s) {
        const vd w = w1[s], wd = w * d[s], wz = w * z[s];
        W += w, Wd += wd, Wdd += wd * d[s], Wz += wz, Wzz += wz * z[s], Wdz += wd * z[s];
        if (s > nt - min_points) continue;  // no lane has min_points points beyond s
        const vd lo = s > 0 ? d[s - 1] : zero, hi = d[s];
        const vd det = W * Wdd - Wd * Wd;
        const vm det_ok = det > 1e-12 * W * Wdd;
        const vd num = det_ok ? W * Wdz - Wd * Wz : zero;
        const vd detg = det_ok ? det : one;
        // x = -a W and W b, each times det.
        const vd x = num * Wd - Wz * detg, wb = W * num;
        const vm pos = num > 0.0;
        const vd lw = lo * wb, hw = hi * wb;
        const vm below = pos ? (vm)(x < lw) : (vm)(x > lw);
        const vm above = pos ? (vm)(x > hw) : (vm)(x < hw);
        const vm has_b = num != 0.0;
        const vm inside = has_b & ~below & ~above;
        const vd lc = (has_b & above & ~below) ? hi : lo;
        const vd sxz = Wdz - lc * Wz;
        const vd sxx = Wdd - 2.0 * lc * Wd + lc * lc * W;
        const vm hinge_ok = sxx > 0.0;
        const vd sxxg = hinge_ok ? sxx : one;
        // One reciprocal for b = num / det, 1 / W and bc = sxz / sxx.
        const vd dw = detg * W;
        const vd q = 1.0 / (dw * sxxg);
        const vd r = q * sxxg;  // 1 / (det W)
        const vd b = num * (r * W);
        const vd a = (Wz - b * Wd) * (r * detg);
        const vd bc = sxz * (q * dw);
        const vd sse_in = Wzz - a * Wz - b * Wdz;
        const vd sse_c = Wzz - bc * sxz;
        const vd sse = inside ? sse_in : sse_c;
        const vd c = ws.left[s] + (sse > 0.0 ? sse : 0.0 * sse);
        const vd cost = (inside | hinge_ok) ? c : inf;
        // A NaN cost never wins.
        const vm take = (splat(s) <= s_last) & (cost < best.cost);
        best.s = take ? splat(s) : best.s;
        best.cost = take ? cost : best.cost;
        best.b = take ? (inside ? b : bc) : best.b;
        best.icept = take ? (inside ? a : nan) : best.icept;
        best.lam = take ? lc : best.lam;
    }
    return best;
}

// Gathers pans [k, k + n_live) into the lanes (n_live <= KW, the rest stay empty): each lane's
// usable points sorted by d, then its unusable cells (d = z = 0, zero weight). Returns the
// number of usable points per lane and whether any lane's points are not simply its tilt rows
// in order (then ws.row holds each point's row).
inline vd gather(const SlopeContext& c, int k, int n_live, Lanes& ws, bool* permuted) {
    const int nt = c.nt;
    const vd inf = splat(kInf);
    const vd sin_max = splat(c.sin_max), max_d = splat(c.options.max_distance);
    vd a0{}, a1{}, a2{};
    if (!c.identity) {
        a0 = load(c.a0 + k, n_live, 0.0), a1 = load(c.a1 + k, n_live, 0.0);
        a2 = load(c.a2 + k, n_live, 0.0);
    }
    vm bad = vm{};
    vd prev = splat(-kInf);
    for (int j = 0; j < nt; ++j) {
        const vd rho = load(c.ranges + static_cast<std::ptrdiff_t>(j) * c.stride + k, n_live, kNaN);
        vd sn, cs;
        if (c.identity) {
            sn = splat(c.s2[j]), cs = splat(c.c2[j]);
        } else {
            // Levelled ray (LevelRays): v_i = c2 a_i[k] + b_i[j].
            const double c2 = c.c2[j];
            const vd x = c2 * a0 + c.b0[j], y = c2 * a1 + c.b1[j];
            sn = c2 * a2 + c.b2[j];
            cs = vsqrt(x * x + y * y);
        }
        const vd d = rho * cs;
        // NaN: no data, +inf: open; only rays looking down (f2 < f_H) and near enough.
        const vm ok = (rho > 0.0) & (rho < inf) & (sn < sin_max) & ~(d > max_d);
        ws.d[j] = d, ws.z[j] = c.h + rho * sn, ws.sn[j] = sn, ws.cs[j] = cs, ws.ok[j] = ok;
        bad |= ~ok | (d < prev);
        prev = d;
    }
    vd n = splat(nt);
    *permuted = any(bad);
    if (!*permuted) return n;
    for (int j = 0; j < nt; ++j) {
        for (int l = 0; l < KW; ++l) ws.row[j * KW + l] = j;
    }
    for (int l = 0; l < KW; ++l) {
        if (!bad[l]) continue;
        // The lane's points, KW apart.
        double* d = reinterpret_cast<double*>(ws.d) + l;
        double* z = reinterpret_cast<double*>(ws.z) + l;
        double* sn = reinterpret_cast<double*>(ws.sn) + l;
        double* cs = reinterpret_cast<double*>(ws.cs) + l;
        int* row = ws.row.data() + l;
        int m = 0;
        bool all_ok = l < n_live;
        for (int j = 0; j < nt && all_ok; ++j) all_ok = ws.ok[j][l] != 0;
        if (all_ok) {
            m = nt;
        } else {
            // The usable points first (in tilt order), then the rest with zeros.
            for (int j = 0; j < nt; ++j) {
                if (l >= n_live || !ws.ok[j][l]) continue;
                ws.td[m] = d[j * KW], ws.tz[m] = z[j * KW], ws.tsn[m] = sn[j * KW];
                ws.tcs[m] = cs[j * KW], ws.trow[m++] = j;
            }
            int tail = m;
            for (int j = 0; j < nt; ++j) {
                if (l < n_live && ws.ok[j][l]) continue;
                ws.td[tail] = ws.tz[tail] = ws.tsn[tail] = ws.tcs[tail] = 0.0;
                ws.trow[tail++] = j;
            }
            for (int i = 0; i < nt; ++i) {
                d[i * KW] = ws.td[i], z[i * KW] = ws.tz[i], sn[i * KW] = ws.tsn[i];
                cs[i * KW] = ws.tcs[i], row[i * KW] = ws.trow[i];
            }
        }
        // Rows ascend in tilt, so d is nearly sorted already: a stable insertion sort.
        for (int i = 1; i < m; ++i) {
            const double di = d[i * KW];
            if (!(d[(i - 1) * KW] > di)) continue;
            const double zi = z[i * KW], sni = sn[i * KW], csi = cs[i * KW];
            const int ri = row[i * KW];
            int q = i;
            for (; q > 0 && d[(q - 1) * KW] > di; --q) {
                d[q * KW] = d[(q - 1) * KW], z[q * KW] = z[(q - 1) * KW];
                sn[q * KW] = sn[(q - 1) * KW], cs[q * KW] = cs[(q - 1) * KW];
                row[q * KW] = row[(q - 1) * KW];
            }
            d[q * KW] = di, z[q * KW] = zi, sn[q * KW] = sni, cs[q * KW] = csi, row[q * KW] = ri;
        }
        n[l] = m;
    }
    return n;
}

// The slope map of pans [k0, k1) (see slope_map), KW pans at a time.
inline void slope_pans(const SlopeContext& c, int k0, int k1, SlopeMap& out) {
    const SlopeOptions& options = c.options;
    const int nt = c.nt, mp = options.min_points, passes = options.reweight_passes;
    const double sigma = c.sigma;
    const vd zero = splat(0.0), one = splat(1.0), inf = splat(kInf), nan = splat(kNaN);
    Lanes ws(nt);
    double* tilt_theta = out.tilt_theta.data();
    const std::ptrdiff_t np = out.tilt_theta.cols();
    for (int k = k0; k < k1; k += KW) {
        const int n_live = std::min(KW, k1 - k);
        bool permuted = false;
        const vd n = gather(c, k, n_live, ws, &permuted);

        // Each residual is weighted by the inverse of the variance range noise gives it: z on
        // the ground moves by d_rho sin f2, the residual z - b d on the sloped line by
        // d_rho (sin f2 - b cos f2). The first pass takes b = 0 (flat ground), each later one
        // the previous pass' slope. With no passes: plain least squares in height.
        ws.left[0] = zero;  // left[s] = sum_{i<s} w0 z^2
        for (int j = 0; j < nt; ++j) {
            const vm used = splat(j) < n;
            const vd w = passes > 0 ? noise_weight(ws.sn[j], ws.cs[j], zero) : one;
            ws.w0[j] = used ? w : zero;
            ws.left[j + 1] = ws.left[j] + ws.w0[j] * ws.z[j] * ws.z[j];
        }
        Best best{};
        vd b = zero;
        for (int pass = 0; pass < std::max(passes, 1); ++pass) {
            if (pass == 0) {
                std::copy_n(ws.w0, nt, ws.w1);
            } else {
                for (int j = 0; j < nt; ++j) {
                    const vm used = splat(j) < n;
                    ws.w1[j] = used ? noise_weight(ws.sn[j], ws.cs[j], b) : zero;
                }
            }
            best = search(ws, nt, n, mp);
            b = best.s < n ? best.b : zero;
        }

        // Per lane: the kind and the numbers (the lanes beyond n_live hold no pan).
        vd lam_v = inf, b_v = zero;
        vm sloped_v = vm{};
        for (int l = 0; l < n_live; ++l) {
            const int kk = k + l, n_l = static_cast<int>(n[l]);
            out.n_points[kk] = n_l;
            if (n_l < mp) continue;
            const bool split = best.s[l] < n[l];
            const double bl = split ? best.b[l] : 0.0;
            const double lambda = !split                      ? kInf
                                  : std::isnan(best.icept[l]) ? best.lam[l]
                                                              : -best.icept[l] / bl;
            // With the weights the costs are in range units: the gain counts noise variances.
            const double gain = (ws.left[nt][l] - best.cost[l]) / (sigma * sigma);
            const double theta = std::atan(bl);
            const bool sloped =
                split && gain > options.min_gain && std::abs(theta) >= options.min_slope;
            if (!sloped) {
                out.kind[kk] = SlopeKind::kFlat;
                out.theta[kk] = 0.0;
                out.lambda1[kk] = kInf;
            } else {
                // Eq 2.2: beyond f2* a ramp returns rho < h / |sin f2| (z > 0), an incline the
                // opposite; the sign of the fitted line's heights is that test.
                out.kind[kk] = bl > 0.0 ? SlopeKind::kRamp : SlopeKind::kIncline;
                out.theta[kk] = theta;
                out.lambda1[kk] = lambda;
                out.f2_star[kk] = -std::atan2(c.h, lambda);
                lam_v[l] = lambda, b_v[l] = bl, sloped_v[l] = -1;
            }
        }
        // The rms residual of the two-plane fit (flat: lambda1 = inf, the heights themselves)
        // and eq 2.11's per-tilt slope, the point seen from the slope start.
        const bool any_sloped = any(sloped_v);
        const vd min_run = splat(options.tilt_slope_min_run);
        vd sse = zero;
        for (int j = 0; j < nt; ++j) {
            const vm used = splat(j) < n;
            const vd run = ws.d[j] - lam_v;
            const vd model = run > 0.0 ? b_v * run : zero;
            const vd e = ws.z[j] - model;
            sse += used ? e * e : zero;
            vd tt = nan;
            if (any_sloped) {
                const vm has = sloped_v & used & (run >= min_run);
                tt = has ? vatan(ws.z[j] / run) : nan;
            }
            if (!permuted) {
                std::memcpy(tilt_theta + j * np + k, &tt, sizeof(double) * n_live);
            } else {
                for (int l = 0; l < n_live; ++l)
                    tilt_theta[ws.row[j * KW + l] * np + k + l] = tt[l];
            }
        }
        for (int l = 0; l < n_live; ++l) {
            if (n[l] >= mp) out.rms[k + l] = std::sqrt(sse[l] / n[l]);
        }
    }
}
