"""BSDF plugins: chi-square of the samplers, sample/eval/pdf consistency, reciprocity, white-furnace
energy tests against closed forms, and robustness (no NaN/Inf, no exceptions) at grazing angles
and degenerate random numbers.

Conventions (nlnrc_style.bsdfs.base): local frame, +z is the shading normal, ``wo`` toward the
viewer; ``eval`` includes |cos theta_i|; transmitted weights carry 1/eta_it^2 (radiance mode).
"""

from __future__ import annotations

import numpy as np
import pytest
from chi2 import P_MIN, sphere_chi2, sphere_integrate

from nlnrc_style.bsdfs import BSDF_PLUGINS
from nlnrc_style.bsdfs.conductor import METALS
from nlnrc_style.bsdfs.plastic import coating_tables
from nlnrc_style.kernels import bsdf_kernels as K
from nlnrc_style.scene.params import parse_params

N_CHI2 = 1_000_000


# -- helpers ---------------------------------------------------------------------------------
def make(name: str, **params):
    cls = BSDF_PLUGINS[name]
    values = parse_params(cls.params, {"type": name, **params}, "bsdf", name)
    return cls([cls.resolve(values, "bsdf")])


def direction(theta: float, phi: float = 0.3) -> np.ndarray:
    return np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])


def rows(n: int) -> np.ndarray:
    return np.zeros(n, dtype=np.int64)


def sample_fixed(kind, wo, n: int, seed: int):
    """n samples for one fixed wo; uniforms from a fixed seed."""
    rng = np.random.default_rng(seed)
    u_lobe = rng.random(n)
    u2 = rng.random((n, 2))
    wo_n = np.ascontiguousarray(np.broadcast_to(np.asarray(wo, np.float64), (n, 3)))
    return wo_n, kind.sample(rows(n), wo_n, u_lobe, u2)


def random_dirs(n: int, rng, hemisphere: str = "upper") -> np.ndarray:
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    if hemisphere == "upper":
        v[:, 2] = np.abs(v[:, 2])
    elif hemisphere == "lower":
        v[:, 2] = -np.abs(v[:, 2])
    return v


def fresnel_dielectric_ref(cos_i: float, eta: float) -> float:
    """Unpolarised Fresnel reflectance, textbook form; cos_i < 0 means arriving from inside."""
    n1, n2 = (1.0, eta) if cos_i >= 0 else (eta, 1.0)
    ci = abs(cos_i)
    st2 = (n1 / n2) ** 2 * (1.0 - ci * ci)
    if st2 >= 1.0:
        return 1.0
    ct = np.sqrt(1.0 - st2)
    rs = (n1 * ci - n2 * ct) / (n1 * ci + n2 * ct)
    rp = (n2 * ci - n1 * ct) / (n2 * ci + n1 * ct)
    return 0.5 * (rs * rs + rp * rp)


def fresnel_conductor_ref(cos_i: float, eta: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Unpolarised Fresnel reflectance of a conductor with complex IOR eta + i k (complex arithmetic)."""
    n = eta + 1j * k
    si2 = 1.0 - cos_i * cos_i
    ct = np.sqrt(n * n - si2) / n  # complex cos theta_t
    rs = (cos_i - n * ct) / (cos_i + n * ct)
    rp = (n * cos_i - ct) / (n * cos_i + ct)
    return 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)


def valid_mask(bs) -> np.ndarray:
    """Non-delta samples that the sampler did not reject (weight > 0)."""
    return (~bs.delta) & np.any(bs.weight > 0.0, axis=1)


# -- chi-square of the samplers ----------------------------------------------------------------
GGX = {"distribution": "ggx"}
BECK = {"distribution": "beckmann"}
DIEL = {"int_ior": 1.5, "ext_ior": 1.0}
CHI2_CASES = [
    ("diffuse", {"reflectance": [0.2, 0.5, 0.8]}, 0.5, 0.3),
    ("diffuse", {"reflectance": 0.5}, 1.4, 2.0),
    *[("roughconductor", {"material": "Au", "alpha": a, **GGX}, th, 0.3)
      for a in (0.2, 0.5) for th in (0.0, 0.8, 1.35)],
    *[("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **GGX}, th, 0.7)
      for th in (0.2, 0.9, 1.3)],
    # outside (wo.z > 0) and inside (wo.z < 0; beyond the critical angle 41.8 deg for pi - 1.0)
    *[("roughdielectric", {"alpha": 0.3, **DIEL, **GGX}, th, 0.3) for th in (0.4, 1.2, np.pi - 0.3, np.pi - 1.0)],
    ("plastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "int_ior": 1.5}, 0.3, 0.3),
    ("plastic", {"diffuse_reflectance": 0.5, "int_ior": 1.5}, 1.2, 1.0),
    # Beckmann (9 more tests: 30 in all with test_warps.py, chi2.N_CHI2_TESTS)
    *[("roughconductor", {"material": "Au", "alpha": a, **BECK}, th, 0.3)
      for a, th in ((0.2, 0.0), (0.5, 0.8), (0.2, 1.35))],
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **BECK}, 0.9, 0.7),
    ("roughdielectric", {"alpha": 0.3, **DIEL, **BECK}, 0.4, 0.3),
    ("roughdielectric", {"alpha_u": 0.1, "alpha_v": 0.3, **DIEL, **BECK}, np.pi - 1.0, 0.3),
    ("roughplastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "alpha": 0.2, **DIEL}, 0.3, 0.3),
    ("roughplastic", {"diffuse_reflectance": 0.5, "alpha": 0.05, **DIEL}, 1.2, 1.0),
    ("roughplastic", {"diffuse_reflectance": 0.2, "alpha": 0.3, "int_ior": 1.7, **GGX}, 0.8, 2.0),
]


def _case_id(c):
    name, p, th, _ = c
    keys = "-".join(f"{k}={v}" for k, v in p.items() if k in ("alpha", "alpha_u", "alpha_v"))
    return f"{name}-{p.get('distribution', '')}-{keys}-theta={th:.2f}"


@pytest.mark.slow
@pytest.mark.parametrize("case", CHI2_CASES, ids=[_case_id(c) for c in CHI2_CASES])
def test_chi2_sampler(case):
    """Histogram of sampled wi vs N * integral of kind.pdf per (cos theta, phi) cell (20 x 40).

    Delta samples (plastic's specular lobe) and rejected samples (weight 0) are not histogrammed;
    the expected counts use the total sample count, so kind.pdf must integrate to the fraction of
    accepted non-delta samples (for plastic it includes the diffuse-lobe selection probability)."""
    name, params, theta, phi = case
    kind = make(name, **params)
    wo = direction(theta, phi)
    seed = 1000 + CHI2_CASES.index(case)
    _, bs = sample_fixed(kind, wo, N_CHI2, seed)
    valid = valid_mask(bs)
    assert valid.sum() > 0.3 * N_CHI2

    def pdf(v):
        n = v.shape[0]
        return kind.pdf(rows(n), np.ascontiguousarray(np.broadcast_to(wo, (n, 3))), v)

    res = sphere_chi2(bs.wi, valid, pdf)
    assert res.p_value > P_MIN, f"chi-square rejects the sampler: {res}; worst: {res.worst_cells()}"
    assert res.normalisation_ok(), f"accepted-sample mass != integral of pdf: {res}"


# -- sample / eval / pdf consistency -----------------------------------------------------------
CONSISTENCY_CASES = [
    ("diffuse", {"reflectance": [0.2, 0.5, 0.8]}, "upper"),
    ("roughconductor", {"material": "Au", "alpha": 0.2, **GGX}, "upper"),
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **GGX}, "upper"),
    ("roughconductor", {"material": "none", "alpha": 1.5, **GGX}, "upper"),
    ("roughdielectric", {"alpha": 0.3, **DIEL, **GGX}, "both"),
    ("roughdielectric", {"alpha_u": 0.05, "alpha_v": 0.3, "int_ior": 1.33, "ext_ior": 1.0,
                         "specular_transmittance": [0.9, 0.8, 0.7], **GGX}, "both"),
    ("plastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "int_ior": 1.5}, "upper"),
    ("plastic", {"diffuse_reflectance": 0.8, "int_ior": 1.9, "nonlinear": True}, "upper"),
    ("roughconductor", {"material": "Au", "alpha": 0.2, **BECK}, "upper"),
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **BECK}, "upper"),
    ("roughdielectric", {"alpha_u": 0.05, "alpha_v": 0.3, "int_ior": 1.33, "ext_ior": 1.0,
                         "specular_transmittance": [0.9, 0.8, 0.7], **BECK}, "both"),
    ("roughplastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "alpha": 0.2, **DIEL}, "upper"),
    ("roughplastic", {"diffuse_reflectance": 0.8, "alpha": 0.4, "int_ior": 1.9, "nonlinear": True, **GGX}, "upper"),
]


@pytest.mark.parametrize("name,params,hemi", CONSISTENCY_CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(CONSISTENCY_CASES)])
def test_sample_eval_pdf_consistency(name, params, hemi):
    kind = make(name, **params)
    rng = np.random.default_rng(11)
    n = 100_000
    wo = random_dirs(n, rng, hemi)
    bs = kind.sample(rows(n), wo, rng.random(n), rng.random((n, 2)))
    sel = valid_mask(bs)
    assert sel.mean() > 0.4
    f, pdf = kind.eval_pdf(rows(n), wo, bs.wi)
    assert np.all(pdf[sel] > 0.0), "pdf(wo, sampled wi) == 0 for an accepted sample"
    np.testing.assert_allclose(bs.pdf[sel], pdf[sel], rtol=1e-6, err_msg="sample pdf != kind.pdf")
    np.testing.assert_allclose(bs.weight[sel], f[sel] / pdf[sel, None], rtol=1e-6,
                               err_msg="sample weight != eval / pdf")
    np.testing.assert_allclose(np.linalg.norm(bs.wi[sel], axis=1), 1.0, atol=1e-9)
    # eval and eval_pdf agree, and eval > 0 implies pdf > 0 (needed for MIS / unbiasedness)
    np.testing.assert_array_equal(kind.eval(rows(n), wo, bs.wi), f)
    np.testing.assert_array_equal(kind.pdf(rows(n), wo, bs.wi), pdf)
    wi = random_dirs(n, rng, hemi)
    f2, pdf2 = kind.eval_pdf(rows(n), wo, wi)
    assert np.all(f2 >= 0.0) and np.all(pdf2 >= 0.0)
    assert not np.any(np.any(f2 > 0.0, axis=1) & (pdf2 == 0.0)), "eval > 0 where pdf == 0"
    # delta samples report pdf 1; rejected samples have weight exactly 0
    assert np.all(bs.pdf[bs.delta] == 1.0)
    rejected = (~bs.delta) & ~sel
    assert np.all(bs.weight[rejected] == 0.0)


# -- reciprocity ------------------------------------------------------------------------------
RECIPROCITY_CASES = [
    ("diffuse", {"reflectance": [0.2, 0.5, 0.8]}, "upper"),
    ("roughconductor", {"material": "Au", "alpha": 0.3, **GGX}, "upper"),
    ("roughconductor", {"material": "Cr", "alpha_u": 0.1, "alpha_v": 0.4, **GGX}, "upper"),
    ("plastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "int_ior": 1.5}, "upper"),
    # reflection lobe of the rough dielectric, on both sides of the interface
    ("roughdielectric", {"alpha": 0.3, **DIEL, **GGX}, "upper"),
    ("roughdielectric", {"alpha": 0.3, **DIEL, **GGX}, "lower"),
    ("roughconductor", {"material": "Cr", "alpha_u": 0.1, "alpha_v": 0.4, **BECK}, "upper"),
    ("roughdielectric", {"alpha": 0.3, **DIEL, **BECK}, "lower"),
    ("roughplastic", {"diffuse_reflectance": [0.3, 0.6, 0.9], "alpha": 0.2, **DIEL}, "upper"),
    ("roughplastic", {"diffuse_reflectance": 0.7, "alpha": 0.3, "nonlinear": True, **GGX}, "upper"),
]


@pytest.mark.parametrize("name,params,hemi", RECIPROCITY_CASES,
                         ids=[f"{c[0]}-{c[2]}-{i}" for i, c in enumerate(RECIPROCITY_CASES)])
def test_reciprocity_of_reflection(name, params, hemi):
    """f(wo, wi) == f(wi, wo) with f = eval / |cos theta_i|."""
    kind = make(name, **params)
    rng = np.random.default_rng(12)
    n = 50_000
    wo, wi = random_dirs(n, rng, hemi), random_dirs(n, rng, hemi)
    a = kind.eval(rows(n), wo, wi) / np.abs(wi[:, 2:3])
    b = kind.eval(rows(n), wi, wo) / np.abs(wo[:, 2:3])
    assert np.mean(np.any(a > 0, axis=1)) > 0.5
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-300)


# -- white furnace / closed forms --------------------------------------------------------------
def test_diffuse_white_furnace_weight_is_one():
    kind = make("diffuse", reflectance=1.0)
    for theta in (0.0, 0.7, 1.5):
        _, bs = sample_fixed(kind, direction(theta), 100_000, 21)
        assert np.all(bs.weight == 1.0), "white diffuse weight must be exactly 1 (cos/pi sampling)"
        assert bs.weight.mean() == 1.0
        assert not np.any(bs.delta) and np.all(bs.eta == 1.0)


def test_smooth_conductor_none_weight_is_one():
    kind = make("conductor", material="none")
    for theta in (0.0, 0.5, 1.0, 1.5, 1.57):
        wo = direction(theta)
        _, bs = sample_fixed(kind, wo, 1000, 22)
        assert np.all(bs.delta) and np.all(bs.pdf == 1.0)
        assert np.all(bs.weight == 1.0), f"mirror weight != 1 at theta={theta}"
        np.testing.assert_allclose(bs.wi, np.broadcast_to([-wo[0], -wo[1], wo[2]], bs.wi.shape), atol=0)


def test_smooth_conductor_gold_fresnel():
    eta, k = map(np.array, METALS["Au"])
    kind = make("conductor", material="Au")
    _, bs = sample_fixed(kind, [0.0, 0.0, 1.0], 16, 23)
    normal = ((eta - 1) ** 2 + k**2) / ((eta + 1) ** 2 + k**2)
    np.testing.assert_allclose(bs.weight, np.broadcast_to(normal, (16, 3)), rtol=1e-12)
    # oblique incidence against complex-arithmetic Fresnel equations
    for theta in (0.3, 0.8, 1.2, 1.5):
        _, bs = sample_fixed(kind, direction(theta), 4, 24)
        np.testing.assert_allclose(bs.weight[0], fresnel_conductor_ref(np.cos(theta), eta, k), rtol=1e-9)
    # and an explicit eta / k pair gives the same result
    kind2 = make("conductor", eta=list(eta), k=list(k))
    _, bs2 = sample_fixed(kind2, direction(0.8), 4, 24)
    np.testing.assert_allclose(bs2.weight[0], fresnel_conductor_ref(np.cos(0.8), eta, k), rtol=1e-9)


@pytest.mark.parametrize("theta", [0.0, 0.5, 1.0, 1.4, np.pi - 0.3, np.pi - 0.6, np.pi - 1.0])
def test_smooth_dielectric_energy_and_fresnel(theta):
    eta = 1.5
    kind = make("dielectric", int_ior=eta, ext_ior=1.0)
    n = 200_000
    wo = direction(theta)
    _, bs = sample_fixed(kind, wo, n, 25)
    assert np.all(bs.delta)
    # energy: every sample carries weight * eta^2 == 1 (specular_reflectance = transmittance = 1)
    x = bs.weight * bs.eta[:, None] ** 2
    se = x.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(x.mean(axis=0) - 1.0) <= 3 * se + 1e-12), x.mean(axis=0)
    np.testing.assert_allclose(x, 1.0, rtol=1e-12)
    # reflection probability == Fresnel term (binomial, 4 sigma)
    refl = bs.wi[:, 2] * wo[2] > 0
    F = fresnel_dielectric_ref(wo[2], eta)
    sigma = np.sqrt(max(F * (1 - F), 1e-12) / n)
    assert abs(refl.mean() - F) <= 4 * sigma + 1e-12, (refl.mean(), F)
    if theta == 0.0:
        assert abs(F - ((eta - 1) / (eta + 1)) ** 2) < 1e-15
    np.testing.assert_array_equal(bs.eta[refl], 1.0)
    # geometry: mirror reflection, Snell's law for refraction, unit vectors
    np.testing.assert_allclose(bs.wi[refl], np.broadcast_to([-wo[0], -wo[1], wo[2]], (refl.sum(), 3)), atol=1e-15)
    t = ~refl
    if t.any():
        eta_it = eta if wo[2] > 0 else 1.0 / eta
        np.testing.assert_allclose(bs.eta[t], eta_it)
        wi = bs.wi[t]
        np.testing.assert_allclose(np.linalg.norm(wi, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(wi[:, :2] * eta_it, -np.broadcast_to(wo[:2], (t.sum(), 2)), atol=1e-12)
        assert np.all(np.sign(wi[:, 2]) == -np.sign(wo[2]))


@pytest.mark.parametrize("dist", ["ggx", "beckmann"])
def test_rough_conductor_furnace(dist):
    """Perfect mirror Fresnel: single-scattering albedo <= 1, close to 1 when smooth, and
    decreasing with roughness."""
    n = 400_000 if dist == "ggx" else 200_000
    wo = direction(0.1)
    means = []
    for i, alpha in enumerate((0.05, 0.1, 0.3, 0.6, 1.0)):
        kind = make("roughconductor", material="none", alpha=alpha, distribution=dist)
        _, bs = sample_fixed(kind, wo, n, 30 + i)
        w = bs.weight[:, 0]
        np.testing.assert_array_equal(bs.weight[:, 1], w)
        mean, se = w.mean(), w.std() / np.sqrt(n)
        assert mean <= 1.0 + 3 * se, f"alpha={alpha}: albedo {mean} > 1"
        # Beckmann: F G1(wi) G1(wo) / G1_exact(wo), the approximate G1 exceeds the exact by < 0.35 %
        assert np.all(w <= (1.0 + 1e-12 if dist == "ggx" else 1.0035)), "a single sample weight F*G1 exceeds 1"
        means.append((mean, se))
    assert means[1][0] > 0.9, f"alpha=0.1 albedo {means[1][0]} too low"
    for (m0, s0), (m1, s1) in zip(means[:-1], means[1:], strict=True):
        if s0 == 0.0 and s1 == 0.0:  # Beckmann's short tail: no masking at all yet (G1 = 1 from a = 1.6)
            assert dist == "beckmann" and m0 == m1 == 1.0, means
            continue
        assert m1 < m0 - 3 * np.hypot(s0, s1), f"albedo not decreasing with alpha: {means}"


@pytest.mark.parametrize("dist,theta", [("ggx", 0.1), ("ggx", 0.8), ("ggx", np.pi - 0.1), ("ggx", np.pi - 0.8),
                                        ("beckmann", 0.8), ("beckmann", np.pi - 0.8)])
def test_rough_dielectric_furnace(dist, theta):
    """Energy conservation of the rough dielectric (radiance-scaled weights times eta^2)."""
    n = 400_000 if dist == "ggx" else 200_000
    wo = direction(theta)
    for i, alpha in enumerate((0.1, 0.3, 0.6)):
        kind = make("roughdielectric", alpha=alpha, **DIEL, distribution=dist)
        _, bs = sample_fixed(kind, wo, n, 40 + i)
        x = bs.weight[:, 0] * bs.eta**2
        mean, se = x.mean(), x.std() / np.sqrt(n)
        assert mean <= 1.0 + 3 * se, f"alpha={alpha}: energy {mean} > 1"
        if alpha == 0.1:
            assert mean > 0.85, f"alpha=0.1: energy {mean} too low"


def test_plastic_white_furnace():
    """White plastic (diffuse_reflectance 1): mean weight <= 1, and (the model with exact internal
    reflection fdr) the albedo F + integral(eval) is 1 up to quadrature error."""
    kind = make("plastic", diffuse_reflectance=1.0, int_ior=1.5, ext_ior=1.0)
    n = 400_000
    for i, theta in enumerate((0.0, 0.6, 1.2, 1.5)):
        wo = direction(theta)
        _, bs = sample_fixed(kind, wo, n, 50 + i)
        w = bs.weight[:, 0]
        mean, se = w.mean(), w.std() / np.sqrt(n)
        assert mean <= 1.0 + 3 * se, f"theta={theta}: plastic albedo {mean} > 1"
        spec = bs.delta
        assert spec.any() and (~spec).any()
        # the specular lobe's expected contribution is the Fresnel term
        F = fresnel_dielectric_ref(wo[2], 1.5)
        np.testing.assert_allclose(w[spec].sum() / n, F, rtol=0.05)

        def ev(v, wo=wo):
            m = v.shape[0]
            return kind.eval(rows(m), np.ascontiguousarray(np.broadcast_to(wo, (m, 3))), v)[:, 0]

        albedo = F + sphere_integrate(ev, 20, 40, 16, 8).sum()
        assert 0.995 < albedo <= 1.0 + 1e-6, f"theta={theta}: deterministic albedo {albedo}"


# -- Beckmann and roughplastic: defaults, limits, energy ----------------------------------------
def _eval_fixed(kind, wo):
    def ev(v):
        m = v.shape[0]
        return kind.eval(rows(m), np.ascontiguousarray(np.broadcast_to(wo, (m, 3))), v)[:, 0]
    return ev


def test_distribution_defaults_to_beckmann():
    """Mitsuba's default microfacet distribution is beckmann for all three rough plugins."""
    rng = np.random.default_rng(70)
    n = 2000
    wo, wi = random_dirs(n, rng, "upper"), random_dirs(n, rng, "upper")
    for name, extra in (("roughconductor", {"material": "Au"}), ("roughdielectric", DIEL), ("roughplastic", {})):
        assert BSDF_PLUGINS[name].params["distribution"].default == "beckmann"
        a = make(name, alpha=0.3, **extra).eval(rows(n), wo, wi)
        b = make(name, alpha=0.3, **extra, **BECK).eval(rows(n), wo, wi)
        c = make(name, alpha=0.3, **extra, **GGX).eval(rows(n), wo, wi)
        np.testing.assert_array_equal(a, b)
        assert np.max(np.abs(a - c)) > 1e-2, name


def test_beckmann_g1_forms():
    """Smith G1 of Beckmann: the exact form 2 / (1 + erf(a) + exp(-a^2) / (a sqrt(pi))) (used by the
    sampling density), and Mitsuba's rational approximation (used by eval) within 0.35 % of it."""
    from scipy.special import erf

    m = (0.0, 0.0, 1.0)
    for alpha in (0.05, 0.3, 1.0, 2.5):
        for theta in np.linspace(0.0, np.pi / 2 - 1e-4, 200):
            v = direction(theta, 0.4)
            exact = K.beckmann_g1_exact(*v, *m, alpha, alpha)
            approx = K.beckmann_g1(*v, *m, alpha, alpha)
            if theta == 0.0:
                assert exact == approx == 1.0
                continue
            a = 1.0 / (alpha * np.tan(theta))
            ref = 2.0 / (1.0 + erf(a) + np.exp(-a * a) / (a * np.sqrt(np.pi)))
            assert abs(exact - ref) <= 1e-12 * ref
            assert abs(approx - exact) <= 0.0035 * exact, (alpha, theta, approx, exact)
    # anisotropic: the projected roughness sqrt(au^2 cos^2 phi + av^2 sin^2 phi) enters
    v = direction(1.2, 0.9)
    a_proj = np.hypot(0.1 * np.cos(0.9), 0.5 * np.sin(0.9))
    np.testing.assert_allclose(K.beckmann_g1_exact(*v, *m, 0.1, 0.5), K.beckmann_g1_exact(*v, *m, a_proj, a_proj),
                               rtol=1e-12)
    # back-facing microfacets are masked
    assert K.beckmann_g1(*v, -v[0], -v[1], -v[2], 0.3, 0.3) == 0.0


def test_roughplastic_black_base_is_the_rough_dielectric_reflection():
    """With a black base only the coating's reflection is left: roughplastic's eval equals the
    rough dielectric's reflection (same eta, alpha, distribution), and every sample is specular."""
    rng = np.random.default_rng(71)
    n = 20_000
    wo, wi = random_dirs(n, rng, "upper"), random_dirs(n, rng, "upper")
    for dist in ("beckmann", "ggx"):
        a = make("roughplastic", diffuse_reflectance=0.0, alpha=0.25, distribution=dist, **DIEL)
        b = make("roughdielectric", alpha=0.25, distribution=dist, **DIEL)
        np.testing.assert_allclose(a.eval(rows(n), wo, wi), b.eval(rows(n), wo, wi), rtol=1e-12, atol=1e-300)
        _, bs = sample_fixed(a, direction(0.7), 20_000, 72)
        ok = valid_mask(bs)
        wo_k = np.tile(direction(0.7), (ok.sum(), 1))
        spec_pdf = b.pdf(rows(ok.sum()), wo_k, bs.wi[ok]) / _dielectric_fresnel_at(b, direction(0.7), bs.wi[ok])
        np.testing.assert_allclose(bs.pdf[ok], spec_pdf, rtol=1e-9)


def _dielectric_fresnel_at(kind, wo, wi):
    """F(wo . h) of the rough dielectric's reflection lobe (its pdf carries F as the lobe choice)."""
    h = wi + wo
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    return np.array([fresnel_dielectric_ref(c, 1.5) for c in h @ wo])


@pytest.mark.parametrize("nonlinear", [False, True])
def test_roughplastic_smooth_limit_is_plastic(nonlinear):
    """As alpha -> 0 the coating transmittance tends to 1 - F(cos) and the internal reflectance to
    Mitsuba's 2 mean(mu R(mu)) over the table's 64 cosines (a coarse sum, ~1e-2 below the smooth
    plastic's fdr_int at eta 1.6), so roughplastic's diffuse part is plastic's times
    (1 - fdr_int) / (1 - r_int), or (1 - d fdr_int) / (1 - d r_int) with ``nonlinear``."""
    from nlnrc_style.microfacet import fresnel_diffuse_reflectance

    rng = np.random.default_rng(73)
    n = 20_000
    wo, wi = random_dirs(n, rng, "upper"), random_dirs(n, rng, "upper")
    keep = (wo[:, 2] > 0.2) & (wi[:, 2] > 0.2)
    d = np.array([0.2, 0.5, 0.9])
    p = {"diffuse_reflectance": d.tolist(), "specular_reflectance": 0.0, "int_ior": 1.6, "ext_ior": 1.0,
         "nonlinear": nonlinear}
    rough = make("roughplastic", alpha=0.002, **p)
    smooth = make("plastic", **p)
    trans, r_int = coating_tables(False, 0.002, 1.6)
    mu = np.maximum(1e-6, np.arange(K.TABLE_RES) / (K.TABLE_RES - 1))
    F = np.array([fresnel_dielectric_ref(c, 1.6) for c in mu])
    np.testing.assert_allclose(trans[mu > 0.1], 1.0 - F[mu > 0.1], rtol=3e-4)
    R_int = np.array([fresnel_dielectric_ref(-c, 1.6) for c in mu])
    assert abs(r_int - 2.0 * np.mean(R_int * mu)) < 1e-4
    fdr = fresnel_diffuse_reflectance(1.0 / 1.6)
    ratio = (1.0 - d * fdr) / (1.0 - d * r_int) if nonlinear else np.full(3, (1.0 - fdr) / (1.0 - r_int))
    np.testing.assert_allclose(rough.eval(rows(n), wo, wi)[keep], smooth.eval(rows(n), wo, wi)[keep] * ratio,
                               rtol=2e-3)


def test_coating_table_normals_are_the_samplers():
    """The tables' normals at the quadrature nodes are the visible-normal samplers' (Beckmann: the
    run-time sampler, evaluated separably; GGX: the same distribution by Mitsuba's map of the square)."""
    nodes = np.polynomial.legendre.leggauss(8)[0]
    u = 0.5 * nodes + 0.5
    for mu in (1e-6, 0.3, 0.9, 1.0):
        wx, wz = np.sqrt(1.0 - mu * mu), mu
        ms = K.coating_normals(False, 0.3, wx, wz, nodes)
        ref = np.array([[K.beckmann_sample_visible(wx, 0.0, wz, 0.3, 0.3, a, b) for b in u] for a in u])
        np.testing.assert_allclose(ms, ref, rtol=0, atol=1e-14)
        g = K.coating_normals(True, 0.3, wx, wz, nodes).reshape(-1, 3)
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
        assert np.all(g @ np.array([wx, 0.0, wz]) > 0.0)


@pytest.mark.parametrize("dist", ["beckmann", "ggx"])
def test_roughplastic_white_furnace(dist):
    """White base: with an index-matched coating (eta = 1.0001: no Fresnel, transmittance ~1) the
    albedo is ~1 (only masking of the refracted light is lost); with eta = 1.5 it stays <= 1 and
    sampled and deterministic albedos agree."""
    n = 200_000
    matched = make("roughplastic", diffuse_reflectance=1.0, alpha=0.05, int_ior=1.0001, ext_ior=1.0, distribution=dist)
    coated = make("roughplastic", diffuse_reflectance=1.0, alpha=0.3, distribution=dist, **DIEL)
    for i, theta in enumerate((0.0, 0.6, 1.2)):
        wo = direction(theta)
        # (GGX's long tail masks more of the light leaving the layer: 0.69 at normal incidence)
        for kind, lo in ((matched, 0.985), (coated, 0.8 if dist == "beckmann" else 0.6)):
            _, bs = sample_fixed(kind, wo, n, 80 + i)
            w = bs.weight[:, 0]
            mean, se = w.mean(), w.std() / np.sqrt(n)
            det = sphere_integrate(_eval_fixed(kind, wo), 20, 40, 32, 8).sum()
            assert lo < mean <= 1.0 + 3 * se, f"theta={theta}: albedo {mean}"
            assert abs(det - mean) < 4 * se + 2e-3, f"theta={theta}: sampled {mean} vs quadrature {det}"


def test_roughplastic_rejects_anisotropy_and_invisible_coating():
    from nlnrc_style.errors import ConfigError

    with pytest.raises(ConfigError, match="isotropic"):
        make("roughplastic", alpha_u=0.1, alpha_v=0.3)
    with pytest.raises(ConfigError, match="invisible"):
        make("roughplastic", int_ior=1.3, ext_ior=1.3)
    a = make("roughplastic", alpha_u=0.2, alpha_v=0.2)
    b = make("roughplastic", alpha=0.2)
    np.testing.assert_array_equal(a.packed, b.packed)


# -- Mitsuba 3 as referee: eval and pdf at random direction pairs ---------------------------------
MITSUBA_CASES = [
    ("roughconductor", {"material": "Au", "alpha": 0.3}, "upper"),
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4}, "upper"),
    ("roughconductor", {"material": "Al", "alpha": 0.2, **GGX}, "upper"),
    ("roughdielectric", {"alpha": 0.3, **DIEL}, "both"),
    ("roughdielectric", {"alpha_u": 0.05, "alpha_v": 0.3, "int_ior": 1.33, "ext_ior": 1.0,
                         "specular_transmittance": [0.9, 0.8, 0.7]}, "both"),
    ("roughplastic", {"diffuse_reflectance": [0.2, 0.5, 0.8], "alpha": 0.2}, "upper"),
    ("roughplastic", {"diffuse_reflectance": [0.9, 0.5, 0.1], "alpha": 0.05, "int_ior": 1.7,
                      "nonlinear": True}, "upper"),
    ("roughplastic", {"diffuse_reflectance": 0.6, "specular_reflectance": [1.0, 0.5, 0.2], "alpha": 0.4,
                      "int_ior": "bk7", **GGX}, "upper"),
]


def test_fresnel_diffuse_reflectance_is_mitsubas_fit():
    """Mitsuba's fit, as we write it, equals Mitsuba's fresnel_diffuse_reflectance (float32), and
    it stays within 3 % of the integral we use (0.3 % for eta in [0.5, 2.5])."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    from nlnrc_style.microfacet import fresnel_diffuse_reflectance, fresnel_diffuse_reflectance_mitsuba

    for eta in np.concatenate([np.linspace(0.3, 0.99, 12), np.linspace(1.01, 3.0, 12)]):
        f = fresnel_diffuse_reflectance_mitsuba(eta)
        assert f == pytest.approx(mi.fresnel_diffuse_reflectance(float(eta)), rel=2e-6, abs=1e-6)  # float32 sums
        tol = 0.003 if 0.5 <= eta <= 2.5 else 0.03
        assert f == pytest.approx(fresnel_diffuse_reflectance(eta), abs=tol)


@pytest.mark.parametrize("eta", [1.5, 1.9, 1.2])
def test_plastic_eval_is_mitsubas_up_to_the_diffuse_fresnel_integral(eta):
    """The smooth plastic's eval is Mitsuba's times (1 - fit) / (1 - integral) of its internal
    diffuse reflectance, to float32 rounding: nothing else differs (we keep the exact integral,
    which conserves energy in the white furnace where Mitsuba's fit gains 0.11 %)."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    from nlnrc_style.microfacet import fresnel_diffuse_reflectance, fresnel_diffuse_reflectance_mitsuba

    d = [0.5, 0.3, 0.2]
    bsdf = mi.load_dict({"type": "plastic", "int_ior": eta, "diffuse_reflectance": {"type": "rgb", "value": d}})
    kind = make("plastic", diffuse_reflectance=d, int_ior=eta)
    rng = np.random.default_rng(5)
    n = 200
    wo, wi = random_dirs(n, rng, "upper"), random_dirs(n, rng, "upper")
    f = kind.eval(rows(n), wo, wi)
    mf = np.zeros((n, 3))
    for j in range(n):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wo[j])
        mf[j] = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*wi[j])))
    k = (1.0 - fresnel_diffuse_reflectance_mitsuba(1.0 / eta)) / (1.0 - fresnel_diffuse_reflectance(1.0 / eta))
    assert abs(k - 1.0) > 1e-4  # the two do differ
    np.testing.assert_allclose(f, mf * k, rtol=2e-5, atol=1e-7)


def _mitsuba_dict(name, params):
    d = {"type": name}
    for k, v in params.items():
        if k in ("diffuse_reflectance", "specular_reflectance", "specular_transmittance"):
            v = {"type": "rgb", "value": v if isinstance(v, list) else [v] * 3}
        d[k] = v
    return d


@pytest.mark.parametrize("name,params,hemi", MITSUBA_CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(MITSUBA_CASES)])
def test_eval_and_pdf_match_mitsuba(name, params, hemi):
    """eval (f cos) matches Mitsuba 3 scalar_rgb to float32 rounding (the roughplastic tables
    included). pdf matches it to rounding for GGX; for Beckmann ours uses the exact Smith G1 (the
    true density of the visible-normal sampler), Mitsuba the rational approximation, < 0.35 % apart."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    bsdf = mi.load_dict(_mitsuba_dict(name, params))
    ctx = mi.BSDFContext()
    kind = make(name, **params)
    rng = np.random.default_rng(74)
    n = 300
    wo = random_dirs(n, rng, "both" if hemi == "both" else "upper")
    wi = random_dirs(n, rng, hemi)
    # half of the partners sampled from our BSDF, so that narrow lobes are compared where they matter
    bs = kind.sample(rows(n), wo, rng.random(n), rng.random((n, 2)))
    pick = valid_mask(bs) & (np.arange(n) % 2 == 0)
    wi[pick] = bs.wi[pick]
    f, pdf = kind.eval_pdf(rows(n), wo, wi)
    mf, mpdf = np.zeros((n, 3)), np.zeros(n)
    for j in range(n):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wo[j])
        mf[j] = np.array(bsdf.eval(ctx, si, mi.Vector3f(*wi[j])))
        mpdf[j] = bsdf.pdf(ctx, si, mi.Vector3f(*wi[j]))
    assert np.mean(np.any(mf > 0, axis=1)) > 0.4
    scale = np.max(mf)
    np.testing.assert_allclose(f, mf, rtol=2e-5, atol=1e-6 * scale)
    beckmann = params.get("distribution", "beckmann") == "beckmann"
    np.testing.assert_allclose(pdf, mpdf, rtol=3.6e-3 if beckmann else 2e-5, atol=1e-6 * np.max(mpdf))
    if beckmann:
        assert np.max(np.abs(pdf - mpdf) / np.maximum(mpdf, 1e-3)) > 1e-4  # the G1 forms do differ


# -- robustness: grazing directions and degenerate random numbers ------------------------------
ALL_CASES = [
    ("diffuse", {"reflectance": [0.2, 0.5, 0.8]}),
    ("conductor", {"material": "Au"}),
    ("conductor", {"material": "none"}),
    ("roughconductor", {"material": "Al", "alpha": 0.2, **GGX}),
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **GGX}),
    ("roughconductor", {"material": "none", "alpha": 0.001, **GGX}),
    ("dielectric", {**DIEL}),
    ("thindielectric", {**DIEL}),
    ("roughdielectric", {"alpha": 0.3, **DIEL, **GGX}),
    ("roughdielectric", {"alpha": 0.01, **DIEL, **GGX}),
    ("roughdielectric", {"alpha": 4.0, **DIEL, **GGX}),
    ("plastic", {"diffuse_reflectance": 0.5, "int_ior": 1.5}),
    ("roughconductor", {"material": "Cu", "alpha_u": 0.1, "alpha_v": 0.4, **BECK}),
    ("roughconductor", {"material": "none", "alpha": 0.001, **BECK}),
    ("roughdielectric", {"alpha": 0.01, **DIEL, **BECK}),
    ("roughdielectric", {"alpha": 4.0, **DIEL, **BECK}),
    ("roughplastic", {"diffuse_reflectance": 0.5, "alpha": 0.1}),
    ("roughplastic", {"diffuse_reflectance": 0.5, "alpha": 4.0, **GGX}),
]
ALL_IDS = [f"{c[0]}-{i}" for i, c in enumerate(ALL_CASES)]
U_DEGENERATE = [0.0, 1.0 - 1e-16, np.nextafter(1.0, 0.0), 0.5, 1e-300]


def _root_cause(e: BaseException) -> str:
    """numba wraps exceptions raised in parallel kernels into SystemError: report the innermost."""
    while e.__cause__ is not None:
        e = e.__cause__
    return f"{type(e).__name__}: {e}"


def _ring(z: float, k: int = 8) -> np.ndarray:
    r = np.sqrt(max(0.0, 1.0 - z * z))
    phi = np.arange(k) * (2 * np.pi / k) + 0.1
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.full(k, z)], axis=-1)


def _assert_finite_outputs(kind, wo, u):
    n = wo.shape[0]
    bs = kind.sample(rows(n), wo, u[:, 0].copy(), u[:, 1:].copy())
    for field in ("wi", "weight", "pdf", "eta"):
        val = getattr(bs, field)
        bad = ~np.isfinite(val) if val.ndim == 1 else ~np.all(np.isfinite(val), axis=1)
        assert not bad.any(), (f"non-finite {field} from sample(), e.g. wo={wo[bad][0].tolist()}, "
                               f"u={u[bad][0].tolist()}: {val[bad][0]}")
    assert np.all(bs.weight >= 0.0) and np.all(bs.pdf >= 0.0) and np.all(bs.eta > 0.0)
    ok = np.any(bs.weight > 0.0, axis=1)
    np.testing.assert_allclose(np.linalg.norm(bs.wi[ok], axis=1), 1.0, atol=1e-9)
    f, pdf = kind.eval_pdf(rows(n), wo, bs.wi)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(pdf)), "non-finite eval/pdf at sampled wi"
    assert np.all(f >= 0.0) and np.all(pdf >= 0.0)


@pytest.mark.parametrize("name,params", ALL_CASES, ids=ALL_IDS)
def test_no_nan_grazing_and_degenerate_uniforms(name, params):
    kind = make(name, **params)
    wos = np.concatenate([_ring(z) for z in (1e-8, 0.0, -1e-8, 1e-17, -1e-17, 1.0, -1.0)])
    wos = np.concatenate([wos, [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]])
    us = np.array([(a, b, c) for a in U_DEGENERATE for b in U_DEGENERATE for c in U_DEGENERATE])
    rng = np.random.default_rng(60)
    us = np.concatenate([us, rng.random((64, 3))])
    wo = np.repeat(wos, len(us), axis=0)
    u = np.tile(us, (len(wos), 1))
    _assert_finite_outputs(kind, wo, u)
    # eval/pdf with grazing wi (and grazing wo) for ordinary and grazing partners
    partners = np.concatenate([random_dirs(64, rng, "both"), wos])
    a = np.repeat(wos, len(partners), axis=0)
    b = np.tile(partners, (len(wos), 1))
    for x, y in ((a, b), (b, a)):
        f, pdf = kind.eval_pdf(rows(len(x)), x, y)
        assert np.all(np.isfinite(f)) and np.all(np.isfinite(pdf)), "non-finite eval/pdf at grazing angles"
        assert np.all(f >= 0.0) and np.all(pdf >= 0.0)


@pytest.mark.parametrize("name,params", ALL_CASES, ids=ALL_IDS)
def test_no_exception_for_tiny_cosines(name, params):
    """Cosines of magnitude ~1e-200 (nonzero, but whose square underflows to 0) must not crash.

    KNOWN BUG (fails for roughconductor / roughdielectric): ``smith_g1`` in
    nlnrc_style/kernels/bsdf_kernels.py computes ``xy / (vz * vz)``; for 0 < |vz| < ~1.5e-162,
    ``vz * vz`` underflows to 0.0 and numba (error_model='python') raises ZeroDivisionError, which
    aborts the whole ``sample_batch`` / ``eval_pdf_batch`` call (SystemError). Expected: G1 -> 0
    (or any finite value) and finite outputs."""
    kind = make(name, **params)
    tiny = np.concatenate([_ring(z) for z in (1e-200, -1e-200, 1e-170)])
    rng = np.random.default_rng(61)
    n = len(tiny)
    failures = []
    try:
        _assert_finite_outputs(kind, tiny, rng.random((n, 3)))
    except (ZeroDivisionError, SystemError) as e:
        failures.append(f"sample(wo.z ~ 1e-200) raised {_root_cause(e)}")
    normal = random_dirs(n, rng, "upper")
    for label, (x, y) in (("wo", (tiny, normal)), ("wi", (normal, tiny))):
        try:
            f, pdf = kind.eval_pdf(rows(n), x, y)
            assert np.all(np.isfinite(f)) and np.all(np.isfinite(pdf))
        except (ZeroDivisionError, SystemError) as e:
            failures.append(f"eval_pdf({label}.z ~ 1e-200) raised {_root_cause(e)}")
    assert not failures, f"{name}: " + "; ".join(failures)


@pytest.mark.parametrize("theta", [0.0, 0.7, 1.3, np.pi - 0.7])
def test_thindielectric_reflects_both_faces_and_passes_straight_through(theta):
    """A thin sheet reflects with R = r + t^2 r / (1 - r^2) (r: one interface's Fresnel
    reflectance, t = 1 - r), from either side, and otherwise transmits along -wo, unrefracted;
    at normal incidence R = 2 r0 / (1 + r0) with r0 = ((eta - 1) / (eta + 1))^2."""
    kind = make("thindielectric", int_ior=1.5, ext_ior=1.0, specular_transmittance=[0.9, 0.7, 0.5])
    n = 200_000
    wo = np.tile(direction(theta), (n, 1))
    rng = np.random.default_rng(5)
    bs = kind.sample(rows(n), wo, rng.random(n), rng.random((n, 2)))
    refl = bs.wi[:, 2] * wo[:, 2] > 0
    assert np.all(bs.delta) and np.all(bs.eta == 1.0)
    np.testing.assert_allclose(bs.wi[refl], wo[refl] * [-1, -1, 1], atol=1e-12)
    np.testing.assert_allclose(bs.wi[~refl], -wo[~refl], atol=1e-12)
    np.testing.assert_allclose(bs.weight[refl], 1.0)
    np.testing.assert_allclose(bs.weight[~refl], np.tile([0.9, 0.7, 0.5], ((~refl).sum(), 1)))
    r = float(K.fresnel_dielectric(abs(np.cos(theta)), 1.5)[0])
    want = r + (1 - r) ** 2 * r / (1 - r * r)
    assert refl.mean() == pytest.approx(want, abs=4 * np.sqrt(want * (1 - want) / n))
    if theta == 0.0:
        r0 = (0.5 / 2.5) ** 2
        assert want == pytest.approx(2 * r0 / (1 + r0), rel=1e-9)
    f, pdf = kind.eval_pdf(rows(8), wo[:8], -wo[:8])
    assert np.all(f == 0.0) and np.all(pdf == 0.0)  # all delta: nothing for light sampling


def test_a_mask_passes_paths_through_with_one_minus_its_opacity_and_scales_eval_and_pdf():
    """A material with code MASKED + its BSDF's code (Mitsuba's mask of constant opacity a):
    sample passes straight through (delta, weight 1) with probability 1 - a, else samples the BSDF
    with its pdf times a; eval and pdf are the BSDF's times a."""
    kind = make("roughconductor", material="Cu", alpha=0.3, distribution="ggx")
    a = 0.3
    prm = kind.packed.copy()
    prm[0, K.MASK_SLOT] = a
    n = 200_000
    wo = np.tile(direction(0.6), (n, 1))
    rng = np.random.default_rng(9)
    ul, u2 = rng.random(n), rng.random((n, 2))
    codes = np.full(n, K.MASKED + kind.code, np.int64)
    wi, weight, pdf, delta, eta = K.sample_batch(codes, np.repeat(prm, n, axis=0), wo, ul, u2)
    through = delta & (wi[:, 2] < 0)
    assert through.mean() == pytest.approx(1 - a, abs=4 * np.sqrt(a * (1 - a) / n))
    np.testing.assert_allclose(wi[through], -wo[through])
    np.testing.assert_allclose(weight[through], 1.0)
    plain = K.sample_batch(np.full(n, kind.code, np.int64), np.repeat(kind.packed, n, axis=0), wo, ul / a, u2)
    kept = ~through
    np.testing.assert_allclose(weight[kept], plain[1][kept])
    np.testing.assert_allclose(pdf[kept], a * plain[2][kept])
    f, p = kind.eval_pdf(rows(8), wo[:8], wi[kept][:8])
    fm, pm = K.eval_pdf_batch(codes[:8], np.repeat(prm, 8, axis=0), wo[:8], wi[kept][:8])
    np.testing.assert_allclose(fm, a * f)
    np.testing.assert_allclose(pm, a * p)
