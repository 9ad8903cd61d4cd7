"""Warps of nlnrc_style.warps: chi-square goodness of fit, normalisation and Jacobians.

Every chi-square test uses fixed seeds and a Sidak-corrected significance level shared with
test_bsdfs.py (``chi2.P_MIN``), in the style of Mitsuba's ``test_warp.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from chi2 import P_MIN, planar_chi2, sphere_chi2, sphere_integrate

from nlnrc_style import warps

N_SAMPLES = 1_000_000

# A generic (non-right, non-axis-aligned) triangle for the triangle warp.
TRI = np.array([[0.1, 0.2], [0.9, 0.05], [0.35, 0.95]])
TRI_AREA = 0.5 * abs((TRI[1, 0] - TRI[0, 0]) * (TRI[2, 1] - TRI[0, 1])
                     - (TRI[2, 0] - TRI[0, 0]) * (TRI[1, 1] - TRI[0, 1]))


def uniforms(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 2))


def tri_points(b: np.ndarray) -> np.ndarray:
    b1, b2 = b[:, 0:1], b[:, 1:2]
    return (1.0 - b1 - b2) * TRI[0] + b1 * TRI[1] + b2 * TRI[2]


def tri_pdf(p: np.ndarray) -> np.ndarray:
    """1/area inside TRI (edge functions), 0 outside."""
    def edge(a, b, q):
        return (b[0] - a[0]) * (q[:, 1] - a[1]) - (b[1] - a[1]) * (q[:, 0] - a[0])
    e0, e1, e2 = edge(TRI[0], TRI[1], p), edge(TRI[1], TRI[2], p), edge(TRI[2], TRI[0], p)
    inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    return np.where(inside, 1.0 / TRI_AREA, 0.0)


def _check(res, what: str):
    assert res.p_value > P_MIN, f"{what}: chi-square rejects the sampler: {res}; worst: {res.worst_cells()}"
    assert res.normalisation_ok(), f"{what}: sample mass != integral of the pdf: {res}"


# -- chi-square ------------------------------------------------------------------------------
@pytest.mark.slow
def test_chi2_disk_concentric():
    p = warps.square_to_uniform_disk_concentric(uniforms(N_SAMPLES, 1))
    assert np.all(np.sum(p * p, axis=1) <= 1.0 + 1e-12), "disk samples outside the unit disk"
    res = planar_chi2(p, warps.square_to_uniform_disk_concentric_pdf, (-1.0, 1.0, -1.0, 1.0),
                      res=(40, 40), sub=32)
    _check(res, "disk")


@pytest.mark.slow
def test_chi2_cosine_hemisphere():
    v = warps.square_to_cosine_hemisphere(uniforms(N_SAMPLES, 2))
    assert np.all(v[:, 2] >= 0.0)
    res = sphere_chi2(v, None, warps.square_to_cosine_hemisphere_pdf)
    _check(res, "cosine hemisphere")


@pytest.mark.slow
def test_chi2_uniform_sphere():
    v = warps.square_to_uniform_sphere(uniforms(N_SAMPLES, 3))
    res = sphere_chi2(v, None, warps.square_to_uniform_sphere_pdf)
    _check(res, "uniform sphere")


@pytest.mark.slow
def test_chi2_uniform_triangle():
    b = warps.square_to_uniform_triangle(uniforms(N_SAMPLES, 4))
    assert np.all(b >= 0.0) and np.all(b.sum(axis=1) <= 1.0 + 1e-12), "barycentrics outside the simplex"
    res = planar_chi2(tri_points(b), tri_pdf, (0.0, 1.0, 0.0, 1.0), res=(40, 40), sub=32)
    _check(res, "triangle")


def test_chi2_detects_a_wrong_density():
    """Sanity check of the harness: a cosine sampler tested against the uniform-hemisphere density
    (and a uniform-disk sampler against a tilted density) must be rejected."""
    v = warps.square_to_cosine_hemisphere(uniforms(200_000, 5))
    res = sphere_chi2(v, None, lambda d: np.where(d[:, 2] >= 0, 0.5 / np.pi, 0.0), sub_z=16, sub_phi=4)
    assert res.p_value < 1e-6
    p = warps.square_to_uniform_disk_concentric(uniforms(200_000, 6))
    tilted = lambda q: np.where(np.sum(q * q, 1) <= 1, (1 + 0.05 * q[:, 0]) / np.pi, 0.0)  # noqa: E731
    res = planar_chi2(p, tilted, (-1.0, 1.0, -1.0, 1.0), res=(20, 20), sub=16)
    assert res.p_value < 1e-3


# -- normalisation ---------------------------------------------------------------------------
def test_disk_pdf_integrates_to_one():
    n = 2000
    c = -1.0 + (np.arange(n) + 0.5) * (2.0 / n)
    X, Y = np.meshgrid(c, c, indexing="ij")
    total = warps.square_to_uniform_disk_concentric_pdf(np.stack([X.ravel(), Y.ravel()], -1)).sum() * (2.0 / n) ** 2
    assert abs(total - 1.0) < 2e-4  # midpoint rule on the disk's indicator: O(h^1.5) boundary error
    # zero outside the disk, 1/pi inside
    np.testing.assert_array_equal(
        warps.square_to_uniform_disk_concentric_pdf(np.array([[0.0, 0.0], [0.6, 0.79], [0.8, 0.61], [-1.0, 0.0]])),
        [1 / np.pi, 1 / np.pi, 0.0, 1 / np.pi])


@pytest.mark.parametrize("pdf", [warps.square_to_cosine_hemisphere_pdf, warps.square_to_uniform_sphere_pdf],
                         ids=["cosine_hemisphere", "uniform_sphere"])
def test_spherical_pdf_integrates_to_one(pdf):
    total = sphere_integrate(pdf, 50, 100, 8, 8).sum()
    assert abs(total - 1.0) < 1e-6


def test_cosine_hemisphere_pdf_values():
    v = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(warps.square_to_cosine_hemisphere_pdf(v), [1 / np.pi, 0.0, 0.8 / np.pi, 0.0])


# -- Jacobians: pdf(warp(u)) * |dwarp/du| == 1 (the warp is measure-preserving up to pdf) -------
def _fd_jacobian(f, u, h=1e-6):
    du = np.zeros_like(u)
    du[:, 0] = h
    d0 = (f(u + du) - f(u - du)) / (2 * h)
    du[:, 0], du[:, 1] = 0.0, h
    d1 = (f(u + du) - f(u - du)) / (2 * h)
    return d0, d1


def _interior_uniforms(n=2000, seed=7):
    u = np.random.default_rng(seed).uniform(0.01, 0.99, (n, 2))
    # the concentric map has kinks on the diagonals of the square: stay away from them
    a, b = 2 * u[:, 0] - 1, 2 * u[:, 1] - 1
    return u[np.abs(np.abs(a) - np.abs(b)) > 1e-3]


def test_jacobian_disk():
    u = _interior_uniforms()
    d0, d1 = _fd_jacobian(warps.square_to_uniform_disk_concentric, u)
    det = np.abs(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0])
    p = warps.square_to_uniform_disk_concentric(u)
    np.testing.assert_allclose(warps.square_to_uniform_disk_concentric_pdf(p) * det, 1.0, rtol=1e-5)


@pytest.mark.parametrize("warp,pdf", [
    (warps.square_to_cosine_hemisphere, warps.square_to_cosine_hemisphere_pdf),
    (warps.square_to_uniform_sphere, warps.square_to_uniform_sphere_pdf),
], ids=["cosine_hemisphere", "uniform_sphere"])
def test_jacobian_spherical(warp, pdf):
    u = _interior_uniforms()
    d0, d1 = _fd_jacobian(warp, u)
    area = np.linalg.norm(np.cross(d0, d1), axis=1)  # solid angle per unit square area
    v = warp(u)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(pdf(v) * area, 1.0, rtol=1e-5)


def test_jacobian_triangle():
    u = _interior_uniforms()
    d0, d1 = _fd_jacobian(lambda x: tri_points(warps.square_to_uniform_triangle(x)), u)
    det = np.abs(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0])
    np.testing.assert_allclose(det / TRI_AREA, 1.0, rtol=1e-5)


# -- specific values and degenerate inputs -----------------------------------------------------
def test_disk_concentric_special_points():
    u = np.array([[0.5, 0.5], [1.0, 0.5], [0.5, 1.0], [0.0, 0.5], [0.5, 0.0]])
    np.testing.assert_allclose(warps.square_to_uniform_disk_concentric(u),
                               [[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-15)


@pytest.mark.parametrize("warp", [warps.square_to_uniform_disk_concentric, warps.square_to_cosine_hemisphere,
                                  warps.square_to_uniform_sphere, warps.square_to_uniform_triangle])
def test_warps_finite_on_degenerate_uniforms(warp):
    vals = [0.0, 1.0 - 1e-16, np.nextafter(1.0, 0.0), 0.5, 1e-300]
    u = np.array([[a, b] for a in vals for b in vals])
    out = warp(u)
    assert np.all(np.isfinite(out))
    if out.shape[1] == 3:
        np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)


def test_compiled_concentric_map_and_its_polynomial_sincos_match_numpy():
    """The kernels' concentric map (sine and cosine from a polynomial on [-pi/4, pi/4]) and the
    cosine hemisphere built on it agree with numpy's libm version to rounding."""
    from nlnrc_style.kernels import bsdf_kernels as bk

    x = np.linspace(-np.pi / 4, np.pi / 4, 20001)
    sc = np.array([bk.sincos_quarter(v) for v in x])
    assert np.max(np.abs(sc[:, 0] - np.sin(x))) < 4e-16
    assert np.max(np.abs(sc[:, 1] - np.cos(x))) < 4e-16
    u = np.concatenate([uniforms(20000, 7), [[0.5, 0.5], [0.0, 0.0], [0.5, 0.9], [0.1, 0.5], [0.25, 0.75]]])
    disk = np.array([bk.concentric_disk(a, b) for a, b in u])
    assert np.allclose(disk, warps.square_to_uniform_disk_concentric(u), rtol=0, atol=1e-15)
    hemi = np.array([bk.square_to_cosine_hemisphere(a, b) for a, b in u])
    assert np.allclose(hemi, warps.square_to_cosine_hemisphere(u), rtol=0, atol=1e-7)
    assert np.allclose(np.linalg.norm(hemi, axis=1), 1.0, atol=1e-15)


def test_compiled_erfinv_and_beckmann_slope_inversion():
    """The kernels' erfinv (polynomial start, two Halley steps) matches scipy to ~1e-15, and the
    visible Beckmann slope is the root of its CDF C(x) = erfc(-x) + t exp(-x^2) / sqrt(pi) at
    u C(cot theta), from normal incidence (t = 0) to grazing (t = 1e6)."""
    from scipy.special import erfc, erfinv

    from nlnrc_style.kernels import bsdf_kernels as bk

    z = np.concatenate([np.linspace(-0.999999, 0.999999, 4001), [0.0, 1e-300, -1e-8, 0.9999999999]])
    ours = np.array([bk.erfinv(v) for v in z])
    np.testing.assert_allclose(ours, erfinv(z), rtol=1e-13, atol=1e-15)
    assert np.isfinite(bk.erfinv(1.0)) and np.isfinite(bk.erfinv(-1.0))
    u = np.concatenate([uniforms(400, 8)[:, 0], [0.0, 1e-12, 0.5, 1.0 - 1e-12, 1.0]])
    for t in (0.0, 1e-3, 0.1, 1.0, 3.0, 30.0, 1e6):
        cot = 1.0 / t if t > 0 else np.inf
        norm = erfc(-cot) + (t / np.sqrt(np.pi) * np.exp(-cot * cot) if t > 0 else 0.0)
        for ui in u:
            x = bk.beckmann_slope_x(t, ui)
            assert np.isfinite(x) and x <= min(cot, 6.0)
            uc = min(max(ui, 1e-12), 1.0 - 1e-12)
            c = erfc(-x) + t / np.sqrt(np.pi) * np.exp(-x * x)
            assert abs(c - uc * norm) <= 1e-11 * norm, (t, ui, x, c, uc * norm)
