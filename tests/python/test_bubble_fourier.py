"""Bubble surfaces as double Fourier series and bump deformations (thesis Appendix A)."""

import math

import numpy as np
import pytest
from bubble_explore import Bubble, BubbleGrid


def random_coeffs(h1, h2, seed):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(h1 + 1, h2 + 1, 4))
    z[0, :, 1] = z[0, :, 3] = 0.0  # sin(0 f1) vanishes
    z[:, 0, 2] = z[:, 0, 3] = 0.0  # sin(0 f2) vanishes
    z[0, 0, 0] += 10.0
    return z


def series(z, f1, f2):
    """rho(f) = sum_mn z[m, n] . e_mn(f), straight from the Appendix A basis."""
    out = np.zeros(np.broadcast(f1, f2).shape)
    for m in range(z.shape[0]):
        for n in range(z.shape[1]):
            e = [
                np.cos(m * f1) * np.cos(n * f2),
                np.sin(m * f1) * np.cos(n * f2),
                np.cos(m * f1) * np.sin(n * f2),
                np.sin(m * f1) * np.sin(n * f2),
            ]
            out = out + sum(z[m, n, i] * e[i] for i in range(4))
    return out


def test_from_fourier_evaluates_the_basis():
    g = BubbleGrid(30, -1.0, 1.0, 11)
    z = random_coeffs(4, 2, 0)
    b = Bubble.from_fourier(z, g)
    expect = series(z, g.pans[None, :], g.tilts[:, None])
    np.testing.assert_allclose(b.ranges, expect, atol=1e-12)


def test_fit_is_exact_on_band_limited_surfaces_even_with_holes():
    g = BubbleGrid(64, -1.2, 1.2, 21)
    z = random_coeffs(6, 3, 1)
    r = Bubble.from_fourier(z, g).ranges.copy()
    np.testing.assert_allclose(Bubble.from_ranges(r, g).fourier(6, 3), z, atol=1e-9)
    rng = np.random.default_rng(2)
    u = rng.uniform(size=r.shape)
    r[u < 0.2] = np.nan  # unknown: left out of the fit
    r[u > 0.9] = np.inf  # open space: left out of the fit
    np.testing.assert_allclose(Bubble.from_ranges(r, g).fourier(6, 3), z, atol=1e-8)


def test_fit_is_exact_on_the_narrow_cpet3dm_band_with_holes():
    # Tilts span only 27.5 deg, so the tilt harmonics are nearly collinear there: the fit works in
    # orthonormal bases and still reproduces a band-limited surface on every cell.
    g = BubbleGrid(1000, math.radians(-30), math.radians(-2.5), 56)
    rng = np.random.default_rng(5)
    z = 0.1 * random_coeffs(20, 3, 4)
    z[0, 0, 0] += 100.0
    r = Bubble.from_fourier(z, g).ranges.copy()
    holes = r.copy()
    holes[rng.uniform(size=r.shape) < 0.1] = np.nan
    holes[:5, 100:300] = np.inf
    back = Bubble.from_fourier(Bubble.from_ranges(holes, g).fourier(20, 3), g).ranges
    np.testing.assert_allclose(back, r, atol=1e-8)


def test_reconstruction_error_falls_as_harmonics_rise():
    # A room with a ramp (analytic ranges): corners make it not band-limited.
    g = BubbleGrid(240, math.radians(-40), math.radians(-5), 36)
    d = g.directions()
    with np.errstate(divide="ignore"):
        walls = np.minimum(6.0 / np.abs(d[..., 0]), 4.0 / np.abs(d[..., 1]))
        floor = 0.8 / -d[..., 2]
    r = np.minimum(walls, floor)
    b = Bubble.from_ranges(r, g)
    errors = []
    for h in (2, 4, 8, 16, 32):
        back = Bubble.from_fourier(b.fourier(h, 4), g).ranges
        errors.append(float(np.sqrt(np.mean((back - r) ** 2))))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.5 * errors[0]


def test_fourier_rejects_bad_input():
    g = BubbleGrid(16, -0.5, 0.5, 5)
    b = Bubble.sphere(g, 2.0)
    with pytest.raises(ValueError, match="h1"):
        b.fourier(-1, 0)
    with pytest.raises(TypeError, match="h2"):
        b.fourier(1, 0.5)
    with pytest.raises(ValueError, match="finite"):
        Bubble.from_ranges(np.full(g.shape, np.nan), g).fourier(1, 1)
    with pytest.raises(ValueError, match="coeffs"):
        Bubble.from_fourier(np.zeros((2, 2, 3)), g)
    with pytest.raises(ValueError, match="coeffs"):
        Bubble.from_fourier(np.zeros((2, 2)), g)
    with pytest.raises(ValueError, match="coeffs"):
        Bubble.from_fourier(np.full((2, 2, 4), np.nan), g)
    with pytest.raises(TypeError, match="grid"):
        Bubble.from_fourier(np.zeros((2, 2, 4)), "grid")


def test_deform_is_a_compact_bump_from_the_sphere():
    g = BubbleGrid(72, -1.0, 1.0, 41)
    b = Bubble.sphere(g, 2.0)
    eps = 0.3
    out = b.deform((g.pans[10], g.tilts[20]), 5.0, eps)
    assert out is b
    assert b.ranges[20, 10] == pytest.approx(5.0, abs=1e-12)
    dirs = g.directions()
    ang = np.arccos(np.clip(dirs @ dirs[20, 10], -1, 1))
    bump = np.where(ang < eps, 0.5 * (1 + np.cos(np.pi * ang / eps)), 0.0)
    np.testing.assert_allclose(b.ranges, 2.0 + 3.0 * bump, atol=1e-12)


def test_sparse_fixations_build_a_continuous_surface():
    # Fixations every eps along the horizon: the raised-cosine bumps form a partition of unity,
    # so the sequence of updates interpolates the observations continuously.
    g = BubbleGrid(360, 0.0, 0.0, 1)
    eps = np.radians(10)
    truth = lambda pan: 3.0 + np.sin(pan)  # noqa: E731
    b = Bubble.sphere(g, 1.0)
    fixations = np.arange(0, 360, 10)
    for k in fixations:
        b.deform((g.pans[k], 0.0), truth(g.pans[k]), eps)
    r = b.ranges[0]
    np.testing.assert_allclose(r[fixations], truth(g.pans[fixations]), atol=1e-12)
    assert np.max(np.abs(r - truth(g.pans))) < 0.03
    assert np.max(np.abs(np.diff(r, append=r[:1]))) < 0.03  # no jumps, across the seam too


def test_fixations_over_the_sphere_stay_continuous():
    g = BubbleGrid(180, -0.4, 0.4, 17)
    eps = np.radians(12)
    b = Bubble.sphere(g, 3.0)
    rng = np.random.default_rng(0)
    for _ in range(60):
        b.deform((rng.uniform(0, 2 * np.pi), rng.uniform(-0.4, 0.4)), rng.uniform(2, 4), eps)
    r = b.ranges
    assert np.all(np.isfinite(r))
    # Each bump moves a cell by at most |q| times the bump's slope (pi / (2 eps)) per radian.
    step = max(g.pan_step, g.tilt_step)
    bound = 60 * 2.0 * np.pi / (2 * eps) * step
    assert np.max(np.abs(np.diff(r, axis=1, append=r[:, :1]))) < min(bound, 0.6)
    assert np.max(np.abs(np.diff(r, axis=0))) < min(bound, 0.6)


def test_deform_rejects_bad_input():
    b = Bubble.sphere(BubbleGrid(16, -0.5, 0.5, 5), 1.0)
    with pytest.raises(ValueError, match="direction"):
        b.deform((0.0,), 2.0, 0.3)
    with pytest.raises(TypeError, match="direction"):
        b.deform(("a", 0.0), 2.0, 0.3)
    with pytest.raises(ValueError, match="value"):
        b.deform((0.0, 0.0), -2.0, 0.3)
    with pytest.raises(ValueError, match="epsilon"):
        b.deform((0.0, 0.0), 2.0, 0.0)
    with pytest.raises(ValueError, match="rho0"):
        Bubble.sphere(BubbleGrid(16, -0.5, 0.5, 5), float("inf"))
