// Double Fourier series of a bubble surface (thesis Appendix A):
//   rho(b, t) = sum_{m=0}^{H1} sum_{n=0}^{H2} varsigma_mn z_mn^T e_mn(f),
// with e_mn the four products of {cos, sin}(m f1) and {cos, sin}(n f2). The basis is separable,
// rho ~= T C P^T with P the pan factor (n_pan x (2 H1 + 1)) and T the tilt factor
// (n_tilt x (2 H2 + 1)); C holds the coefficients.
#include <Eigen/Dense>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "bubble/bubble.hpp"

namespace bubble {

namespace {

// Columns [1, cos a, sin a, cos 2a, sin 2a, ...] up to harmonic h.
Eigen::MatrixXd trig_factor(const Eigen::VectorXd& angles, int h) {
    Eigen::MatrixXd f(angles.size(), 2 * h + 1);
    for (Eigen::Index i = 0; i < angles.size(); ++i) {
        f(i, 0) = 1.0;
        for (int m = 1; m <= h; ++m) {
            f(i, 2 * m - 1) = std::cos(m * angles[i]);
            f(i, 2 * m) = std::sin(m * angles[i]);
        }
    }
    return f;
}

inline int cos_col(int m) { return m == 0 ? 0 : 2 * m - 1; }
inline int sin_col(int m) { return 2 * m; }

// C ((2 h2 + 1) x (2 h1 + 1)) -> z(m, n) = [eta, beta, mu, nu].
FourierCoefficients to_coefficients(const Eigen::MatrixXd& c, int h1, int h2) {
    FourierCoefficients out;
    out.h1 = h1;
    out.h2 = h2;
    out.z.setZero((h1 + 1) * (h2 + 1), 4);
    for (int m = 0; m <= h1; ++m) {
        for (int n = 0; n <= h2; ++n) {
            auto row = out.z.row(m * (h2 + 1) + n);
            row[0] = c(cos_col(n), cos_col(m));
            if (m > 0) row[1] = c(cos_col(n), sin_col(m));
            if (n > 0) row[2] = c(sin_col(n), cos_col(m));
            if (m > 0 && n > 0) row[3] = c(sin_col(n), sin_col(m));
        }
    }
    return out;
}

Eigen::MatrixXd from_coefficients(const FourierCoefficients& z) {
    Eigen::MatrixXd c = Eigen::MatrixXd::Zero(2 * z.h2 + 1, 2 * z.h1 + 1);
    for (int m = 0; m <= z.h1; ++m) {
        for (int n = 0; n <= z.h2; ++n) {
            const Eigen::Vector4d e = z(m, n);
            c(cos_col(n), cos_col(m)) += e[0];
            if (m > 0) c(cos_col(n), sin_col(m)) += e[1];
            if (n > 0) c(sin_col(n), cos_col(m)) += e[2];
            if (m > 0 && n > 0) c(sin_col(n), sin_col(m)) += e[3];
        }
    }
    return c;
}

}  // namespace

FourierCoefficients Bubble::fourier(int h1, int h2) const {
    if (h1 < 0) throw std::invalid_argument("h1 must be >= 0");
    if (h2 < 0) throw std::invalid_argument("h2 must be >= 0");
    const Eigen::MatrixXd p = trig_factor(grid_.pans(), h1);
    const Eigen::MatrixXd t = trig_factor(grid_.tilts(), h2);
    const auto finite = ranges_.array().isFinite();
    const Eigen::Index n_finite = finite.count();
    if (n_finite == 0) throw std::invalid_argument("bubble has no finite cells to fit");

    if (n_finite == ranges_.size()) {
        // Full grid: the least-squares solution of a Kronecker system factorises,
        // C = pinv(T) R pinv(P)^T (minimum norm when a factor is rank deficient).
        const Eigen::MatrixXd x =
            t.completeOrthogonalDecomposition().solve(Eigen::MatrixXd(ranges_));
        const Eigen::MatrixXd ct = p.completeOrthogonalDecomposition().solve(x.transpose());
        return to_coefficients(ct.transpose(), h1, h2);
    }

    // Partial grid: least squares over the finite cells only (NaN = unknown and +inf = open are
    // left out). Unknowns are vec(C) with index a * (2 h1 + 1) + b.
    const Eigen::Index np = p.cols(), nt = t.cols(), nu = np * nt;
    Eigen::VectorXd sol;
    if (static_cast<double>(n_finite) * nu * nu < 4e8) {
        Eigen::MatrixXd a(n_finite, nu);
        Eigen::VectorXd r(n_finite);
        Eigen::Index row = 0;
        for (int j = 0; j < grid_.n_tilt(); ++j) {
            for (int k = 0; k < grid_.n_pan(); ++k) {
                if (!finite(j, k)) continue;
                for (Eigen::Index ia = 0; ia < nt; ++ia)
                    a.row(row).segment(ia * np, np) = t(j, ia) * p.row(k);
                r[row++] = ranges_(j, k);
            }
        }
        sol = a.completeOrthogonalDecomposition().solve(r);
    } else {
        // Large fits: normal equations assembled per tilt row, sum_j (t_j t_j^T) (x) (P_Sj^T P_Sj).
        Eigen::MatrixXd ata = Eigen::MatrixXd::Zero(nu, nu);
        Eigen::VectorXd atr = Eigen::VectorXd::Zero(nu);
        for (int j = 0; j < grid_.n_tilt(); ++j) {
            Eigen::MatrixXd pg = Eigen::MatrixXd::Zero(np, np);
            Eigen::VectorXd pr = Eigen::VectorXd::Zero(np);
            for (int k = 0; k < grid_.n_pan(); ++k) {
                if (!finite(j, k)) continue;
                pg.noalias() += p.row(k).transpose() * p.row(k);
                pr.noalias() += p.row(k).transpose() * ranges_(j, k);
            }
            for (Eigen::Index ia = 0; ia < nt; ++ia) {
                atr.segment(ia * np, np) += t(j, ia) * pr;
                for (Eigen::Index ib = 0; ib < nt; ++ib)
                    ata.block(ia * np, ib * np, np, np) += (t(j, ia) * t(j, ib)) * pg;
            }
        }
        sol = ata.completeOrthogonalDecomposition().solve(atr);
    }
    const Eigen::MatrixXd c =
        Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            sol.data(), nt, np);
    return to_coefficients(c, h1, h2);
}

Bubble Bubble::from_fourier(const FourierCoefficients& coeffs, const BubbleGrid& grid) {
    if (coeffs.h1 < 0 || coeffs.h2 < 0) throw std::invalid_argument("coeffs: h1, h2 must be >= 0");
    if (coeffs.z.rows() != (coeffs.h1 + 1) * (coeffs.h2 + 1)) {
        std::ostringstream err;
        err << "coeffs must hold (h1 + 1) * (h2 + 1) = " << (coeffs.h1 + 1) * (coeffs.h2 + 1)
            << " rows of z, got " << coeffs.z.rows();
        throw std::invalid_argument(err.str());
    }
    if (!coeffs.z.allFinite()) throw std::invalid_argument("coeffs must be finite");
    const Eigen::MatrixXd p = trig_factor(grid.pans(), coeffs.h1);
    const Eigen::MatrixXd t = trig_factor(grid.tilts(), coeffs.h2);
    const Surface r = t * from_coefficients(coeffs) * p.transpose();
    Bubble b(grid);
    b.ranges() = r;
    return b;
}

}  // namespace bubble
