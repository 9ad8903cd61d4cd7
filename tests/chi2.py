"""Chi-square goodness-of-fit test for samplers, in the style of Mitsuba's ``ChiSquareTest``.

A sampler is compared with the density it claims: the domain is cut into a grid of cells, the
density is integrated over each cell with a fine midpoint rule (expected counts), samples are
histogrammed (observed counts), cells with an expected count below ``MIN_EXPECTED`` are pooled,
and Pearson's statistic gives a p-value (``scipy.stats.chi2.sf``).

Two domains:

* :func:`sphere_chi2`: unit directions binned in (cos theta, phi), equal-area cells. Samples that
  are *invalid* (rejected by the sampler, e.g. a BSDF weight of 0) are simply not histogrammed and
  the expected counts are scaled by the *total* sample count, so the pdf must integrate to the
  fraction of valid samples (as with Mitsuba's BSDF adapter).
* :func:`planar_chi2`: points in a rectangle, binned on a Cartesian grid.

Besides the p-value, both return the total expected / observed counts so tests can check the
normalisation directly (``normalisation_ok``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

MIN_EXPECTED = 5.0
#: Upper bound on the number of chi-square tests in test_warps.py + test_bsdfs.py; each test uses
#: the Sidak-corrected level P_MIN so that the family-wise false-alarm rate stays below 1%.
N_CHI2_TESTS = 30


def sidak(alpha: float, n_tests: int) -> float:
    """Per-test significance level so that n_tests independent tests have family-wise level alpha."""
    return 1.0 - (1.0 - alpha) ** (1.0 / n_tests)


P_MIN = sidak(0.01, N_CHI2_TESTS)


@dataclass
class Chi2Result:
    stat: float
    dof: int
    p_value: float
    n_samples: int
    observed_total: float  # samples that landed in the grid
    expected_total: float  # n_samples * integral of the pdf over the grid
    observed: np.ndarray
    expected: np.ndarray

    def __str__(self) -> str:
        return (f"chi2={self.stat:.1f} dof={self.dof} p={self.p_value:.3g} "
                f"observed={self.observed_total:.0f} expected={self.expected_total:.1f} "
                f"(n={self.n_samples})")

    def worst_cells(self, k: int = 5) -> str:
        o, e = self.observed.ravel(), self.expected.ravel()
        r = (o - e) ** 2 / np.maximum(e, 1e-12)
        idx = np.argsort(r)[::-1][:k]
        return ", ".join(f"cell {np.unravel_index(i, self.observed.shape)}: O={o[i]:.0f} E={e[i]:.1f}"
                         for i in idx)

    def normalisation_ok(self, rel_tol: float = 2e-4, n_sigma: float = 5.0) -> bool:
        """Total valid samples vs n * integral(pdf): binomial noise plus integration tolerance."""
        p = min(max(self.expected_total / self.n_samples, 0.0), 1.0)
        sigma = np.sqrt(self.n_samples * p * (1.0 - p))
        return abs(self.observed_total - self.expected_total) <= n_sigma * sigma + rel_tol * self.n_samples


def chi2_statistic(observed: np.ndarray, expected: np.ndarray,
                   min_expected: float = MIN_EXPECTED) -> tuple[float, int, float]:
    """Pearson chi^2 with Mitsuba-style pooling of low-expectation cells.

    Cells are visited in increasing order of expected count; cells below ``min_expected`` are
    accumulated into a pool that becomes one bin once it reaches ``min_expected``. A leftover pool
    is merged into the last complete bin. Raises AssertionError if samples fall where the
    expected count is exactly zero and cannot be pooled with anything. Returns (stat, dof, p)."""
    o = np.asarray(observed, dtype=np.float64).ravel()
    e = np.asarray(expected, dtype=np.float64).ravel()
    assert np.all(e >= 0.0), "negative expected counts"
    order = np.argsort(e, kind="stable")
    o, e = o[order], e[order]
    bins_o: list[float] = []
    bins_e: list[float] = []
    pool_o = pool_e = 0.0
    for oi, ei in zip(o, e, strict=True):
        if ei < min_expected:
            pool_o += oi
            pool_e += ei
            if pool_e >= min_expected:
                bins_o.append(pool_o)
                bins_e.append(pool_e)
                pool_o = pool_e = 0.0
        else:
            bins_o.append(oi)
            bins_e.append(ei)
    if pool_e > 0.0 or pool_o > 0.0:
        if bins_e:
            # merge the leftover pool into the smallest complete bin
            j = int(np.argmin(bins_e))
            bins_o[j] += pool_o
            bins_e[j] += pool_e
        else:
            bins_o.append(pool_o)
            bins_e.append(pool_e)
    bo, be = np.array(bins_o), np.array(bins_e)
    bad = (be == 0.0) & (bo > 0.0)
    assert not np.any(bad), f"{bo[bad].sum():.0f} samples in cells of expected count 0"
    keep = be > 0.0
    stat = float(np.sum((bo[keep] - be[keep]) ** 2 / be[keep]))
    dof = int(keep.sum()) - 1
    assert dof >= 1, "too few cells for a chi-square test"
    return stat, dof, float(stats.chi2.sf(stat, dof))


# -- spherical domain -------------------------------------------------------------------------
def sphere_directions(z: np.ndarray, phi: np.ndarray) -> np.ndarray:
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def sphere_histogram(v: np.ndarray, res_z: int, res_phi: int) -> np.ndarray:
    z = np.clip(v[:, 2], -1.0, 1.0)
    phi = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2.0 * np.pi)
    iz = np.clip(((z + 1.0) * 0.5 * res_z).astype(np.int64), 0, res_z - 1)
    ip = np.clip((phi / (2.0 * np.pi) * res_phi).astype(np.int64), 0, res_phi - 1)
    return np.bincount(iz * res_phi + ip, minlength=res_z * res_phi).reshape(res_z, res_phi).astype(float)


def sphere_integrate(pdf, res_z: int, res_phi: int, sub_z: int, sub_phi: int,
                     chunk: int = 1 << 19) -> np.ndarray:
    """Integral of pdf(directions (k,3)) -> (k,) over each (cos theta, phi) cell (midpoint rule)."""
    nz, nphi = res_z * sub_z, res_phi * sub_phi
    dz, dphi = 2.0 / nz, 2.0 * np.pi / nphi
    zc = -1.0 + (np.arange(nz) + 0.5) * dz
    pc = (np.arange(nphi) + 0.5) * dphi
    Z, P = np.meshgrid(zc, pc, indexing="ij")
    dirs = sphere_directions(Z.ravel(), P.ravel())
    vals = np.empty(dirs.shape[0])
    for s in range(0, dirs.shape[0], chunk):
        vals[s:s + chunk] = pdf(dirs[s:s + chunk])
    assert np.all(np.isfinite(vals)), "pdf returned NaN/Inf"
    assert np.all(vals >= 0.0), "pdf returned negative values"
    vals = vals.reshape(res_z, sub_z, res_phi, sub_phi) * (dz * dphi)
    return vals.sum(axis=(1, 3))


def sphere_chi2(samples: np.ndarray, valid: np.ndarray | None, pdf, res_z: int = 20, res_phi: int = 40,
                sub_z: int = 128, sub_phi: int = 16) -> Chi2Result:
    """Chi-square test of directions ``samples`` (n, 3) against the solid-angle density ``pdf``.

    ``valid`` (n,) bool selects the samples that are histogrammed (None: all); expected counts are
    n * integral(pdf) per cell with n = len(samples)."""
    n = samples.shape[0]
    v = samples if valid is None else samples[valid]
    assert np.all(np.isfinite(v)), "non-finite sample directions"
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-6, err_msg="non-unit samples")
    obs = sphere_histogram(v, res_z, res_phi)
    exp = n * sphere_integrate(pdf, res_z, res_phi, sub_z, sub_phi)
    stat, dof, p = chi2_statistic(obs, exp)
    return Chi2Result(stat, dof, p, n, float(obs.sum()), float(exp.sum()), obs, exp)


# -- planar domain ----------------------------------------------------------------------------
def planar_chi2(samples: np.ndarray, pdf, bounds: tuple[float, float, float, float],
                res: tuple[int, int] = (40, 40), sub: int = 32) -> Chi2Result:
    """Chi-square test of points (n, 2) against an area density pdf((k,2)) -> (k,) over the
    rectangle bounds = (x0, x1, y0, y1). Samples outside the rectangle count as not observed."""
    x0, x1, y0, y1 = bounds
    nx, ny = res
    n = samples.shape[0]
    assert np.all(np.isfinite(samples)), "non-finite samples"
    inside = ((samples[:, 0] >= x0) & (samples[:, 0] <= x1) & (samples[:, 1] >= y0) & (samples[:, 1] <= y1))
    s = samples[inside]
    ix = np.clip(((s[:, 0] - x0) / (x1 - x0) * nx).astype(np.int64), 0, nx - 1)
    iy = np.clip(((s[:, 1] - y0) / (y1 - y0) * ny).astype(np.int64), 0, ny - 1)
    obs = np.bincount(ix * ny + iy, minlength=nx * ny).reshape(nx, ny).astype(float)
    hx, hy = (x1 - x0) / (nx * sub), (y1 - y0) / (ny * sub)
    xc = x0 + (np.arange(nx * sub) + 0.5) * hx
    yc = y0 + (np.arange(ny * sub) + 0.5) * hy
    X, Y = np.meshgrid(xc, yc, indexing="ij")
    vals = pdf(np.stack([X.ravel(), Y.ravel()], axis=-1))
    assert np.all(np.isfinite(vals)) and np.all(vals >= 0.0)
    exp = n * vals.reshape(nx, sub, ny, sub).sum(axis=(1, 3)) * (hx * hy)
    stat, dof, p = chi2_statistic(obs, exp)
    return Chi2Result(stat, dof, p, n, float(obs.sum()), float(exp.sum()), obs, exp)
