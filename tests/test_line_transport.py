"""Event-preserving continuation of auxiliary paths (nlnrc_style.lines.transport, supplemental S1.1, S1.4).

Properties that break if the transport rule is wrong: exact reproduction of the base path at a zero
offset, preservation of the microfacet tilt, the specular limit, Snell's law, the minimal rotation of
diffuse events, the anisotropic frame (S23), and agreement with the parallel-transport ODE (S8).
"""

from __future__ import annotations

import numpy as np
import pytest

from nlnrc_style.kernels.bsdf_kernels import (
    LOBE_DELTA_R,
    LOBE_DELTA_T,
    LOBE_DIFFUSE,
    LOBE_GLOSSY_R,
    LOBE_GLOSSY_T,
    LOBE_NONE,
)
from nlnrc_style.lines.transport import continue_directions

ALL_LOBES = (LOBE_DIFFUSE, LOBE_GLOSSY_R, LOBE_GLOSSY_T, LOBE_DELTA_R, LOBE_DELTA_T)


# -- small helpers (independent of the module under test) --------------------------------------
def dot(a, b):
    return np.sum(a * b, axis=-1)


def unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def reflect(v, h):
    return 2.0 * dot(v, h)[..., None] * h - v


def refract(v, h, eta):
    """Transmitted direction of the ray -v through normal h (v . h > 0); NaN on TIR."""
    ci = dot(v, h)
    s2 = (1.0 - ci * ci) / eta**2
    ct = np.sqrt(np.where(s2 <= 1.0, 1.0 - s2, np.nan))
    return -v / eta[..., None] + (ci / eta - ct)[..., None] * h


def tangent_basis(n):
    """Any orthonormal (t1, t2) with t2 = n x t1."""
    a = np.where(np.abs(n[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    t1 = unit(np.cross(a, n))
    return t1, np.cross(n, t1)


def tilted(n, rng, max_angle):
    """Unit vectors within ``max_angle`` (radians) of n, random azimuth."""
    t1, t2 = tangent_basis(n)
    th = rng.uniform(0.0, max_angle, n.shape[:-1])
    ph = rng.uniform(0.0, 2 * np.pi, n.shape[:-1])
    return (np.cos(th)[..., None] * n + np.sin(th)[..., None]
            * (np.cos(ph)[..., None] * t1 + np.sin(ph)[..., None] * t2))


def oriented(n, v):
    return np.where((dot(v, n) < 0.0)[..., None], -n, n)


def half_vector(v, wo, eta, transmit, n):
    """Half-vector of a (v, wo) pair, oriented to the viewer's side of n (the module's convention)."""
    h = unit(v + np.where(transmit, eta, 1.0)[..., None] * wo)
    return np.where((dot(h, oriented(n, v)) < 0.0)[..., None], -h, h)


def base_events(lobe, m, rng, eta_value=1.5, flip_normals=True):
    """m valid base events of one lobe: (v, wo, n, eta), n passed with a random sign if flip_normals."""
    n = unit(rng.normal(size=(4 * m, 3)))
    v = tilted(n, rng, 1.2)
    eta = np.full(4 * m, eta_value)
    if lobe == LOBE_DIFFUSE:
        wo = tilted(n, rng, 1.4)
    elif lobe == LOBE_DELTA_R:
        wo = reflect(v, n)
    elif lobe == LOBE_DELTA_T:
        wo = refract(v, n, eta)
    else:
        h = tilted(n, rng, 0.5)
        wo = reflect(v, h) if lobe == LOBE_GLOSSY_R else refract(v, h, eta)
        good = dot(v, h) > 0.0
        good &= (dot(wo, n) > 0.0) if lobe == LOBE_GLOSSY_R else (dot(wo, n) < 0.0)
        wo = np.where(good[:, None], wo, np.nan)
    keep = np.flatnonzero(np.all(np.isfinite(wo), axis=1))[:m]
    assert keep.size == m
    v, wo, n, eta = v[keep], unit(wo[keep]), n[keep], eta[keep]
    if flip_normals:
        n = n * rng.choice([-1.0, 1.0], size=(m, 1))
    return v, wo, n, eta


def perturb(x, rng, k, scale):
    """(m, k, 3) unit vectors near each row of x (m, 3)."""
    return unit(x[:, None, :] + scale * rng.normal(size=(x.shape[0], k, 3)))


def run(v, wo, n, lobe, eta, va, na, **kw):
    return continue_directions(v, wo, n, np.full(v.shape[0], lobe, dtype=np.int8), eta, va, na, **kw)


# -- zero offset -------------------------------------------------------------------------------
@pytest.mark.parametrize("lobe", ALL_LOBES)
@pytest.mark.parametrize("with_tangent", [False, True])
def test_zero_offset_is_bit_exact(lobe, with_tangent, rng):
    m, k = 200, 3
    v, wo, n, eta = base_events(lobe, m, rng, eta_value=rng.choice([1.5, 1 / 1.33]))
    va, na = np.repeat(v[:, None], k, 1), np.repeat(n[:, None], k, 1)
    kw = {}
    if with_tangent:
        s = unit(rng.normal(size=(m, 3)))
        kw = dict(s_base=s, s_aux=np.repeat(s[:, None], k, 1))
    wo_aux, ok = run(v, wo, n, lobe, eta, va, na, **kw)
    assert ok.all()
    assert np.array_equal(wo_aux, np.repeat(wo[:, None], k, 1))  # bit for bit


def test_zero_offset_diffuse_ignores_view_and_lobe_none_fails(rng):
    m, k = 50, 4
    v, wo, n, eta = base_events(LOBE_DIFFUSE, m, rng, flip_normals=False)
    va = tilted(np.repeat(n[:, None], k, 1), rng, 1.2)  # other viewers on the same side
    wo_aux, ok = run(v, wo, n, LOBE_DIFFUSE, eta, va, np.repeat(n[:, None], k, 1))
    assert ok.all() and np.array_equal(wo_aux, np.repeat(wo[:, None], k, 1))
    wo_aux, ok = run(v, wo, n, LOBE_NONE, eta, va, np.repeat(n[:, None], k, 1))
    assert not ok.any() and not wo_aux.any()


# -- glossy: tilt, specular limit, anisotropic frame -------------------------------------------
@pytest.mark.parametrize("lobe,eta_value", [(LOBE_GLOSSY_R, 1.0), (LOBE_GLOSSY_T, 1.5), (LOBE_GLOSSY_T, 1 / 1.5)])
@pytest.mark.parametrize("with_tangent", [False, True])
def test_glossy_keeps_the_tilt(lobe, eta_value, with_tangent, rng):
    m, k = 400, 5
    v, wo, n, eta = base_events(lobe, m, rng, eta_value=eta_value)
    va, na = perturb(v, rng, k, 0.05), perturb(n, rng, k, 0.05)
    kw = {}
    if with_tangent:
        s = unit(rng.normal(size=(m, 3)))
        kw = dict(s_base=s, s_aux=perturb(s, rng, k, 0.05))
    wo_aux, ok = run(v, wo, n, lobe, eta, va, na, **kw)
    assert ok.mean() > 0.9
    transmit = lobe == LOBE_GLOSSY_T
    h = half_vector(v, wo, eta, transmit, n)
    c_base = dot(h, oriented(n, v))
    h_aux = half_vector(va, wo_aux, eta[:, None], transmit, na)
    c_aux = dot(h_aux, oriented(na, va))
    np.testing.assert_allclose(c_aux[ok], np.broadcast_to(c_base[:, None], ok.shape)[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(wo_aux[ok], axis=-1), 1.0, atol=1e-14)
    side = dot(wo_aux, oriented(na, va))
    assert np.all(side[ok] < 0.0) if transmit else np.all(side[ok] > 0.0)


def test_glossy_with_h_equal_n_is_specular(rng):
    """Zero-roughness limit: a glossy event whose half-vector is the normal continues as the delta event."""
    m, k = 300, 6
    for glossy, delta, eta_value in ((LOBE_GLOSSY_R, LOBE_DELTA_R, 1.0), (LOBE_GLOSSY_T, LOBE_DELTA_T, 1.5)):
        v, wo, n, eta = base_events(delta, m, rng, eta_value=eta_value)
        va, na = perturb(v, rng, k, 0.2), perturb(n, rng, k, 0.2)
        wo_g, ok_g = run(v, wo, n, glossy, eta, va, na)
        wo_d, ok_d = run(v, wo, n, delta, eta, va, na)
        both = ok_g & ok_d
        assert both.mean() > 0.9
        nv = oriented(na, va)
        expect = reflect(va, nv) if delta == LOBE_DELTA_R else refract(va, nv, np.broadcast_to(eta[:, None], (m, k)))
        np.testing.assert_allclose(wo_g[both], expect[both], atol=1e-12)
        np.testing.assert_allclose(wo_d[both], expect[both], atol=1e-12)


def test_glossy_reflection_below_the_surface_fails():
    """A steeply tilted facet that still reflects at the base reflects below the surface at a grazing aux viewer."""
    n = np.array([[0.0, 0.0, 1.0]])
    v = np.array([[0.0, 0.0, 1.0]]) * np.cos(0.1) + np.array([[1.0, 0.0, 0.0]]) * np.sin(0.1)
    h = unit(np.array([[-np.sin(0.6), 0.0, np.cos(0.6)]]))
    wo = reflect(v, h)
    assert dot(wo, n)[0] > 0
    va = unit(np.array([[[1.0, 0.0, 0.15]]]))
    wo_aux, ok = run(v, wo, n, LOBE_GLOSSY_R, np.ones(1), va, n[:, None])
    assert not ok[0, 0] and not wo_aux.any()


def test_anisotropic_frame_keeps_c_s_alpha(rng):
    """S23: with shading tangents the half-vector keeps (c, s cos alpha, s sin alpha) in (n, s_perp, n x s_perp)."""
    m, k = 300, 4
    v, wo, n, eta = base_events(LOBE_GLOSSY_R, m, rng)
    s = unit(rng.normal(size=(m, 3)))
    va, na, sa = perturb(v, rng, k, 0.1), perturb(n, rng, k, 0.1), perturb(s, rng, k, 0.3)
    wo_aux, ok = run(v, wo, n, LOBE_GLOSSY_R, eta, va, na, s_base=s, s_aux=sa)
    assert ok.mean() > 0.9

    def coefficients(v, wo, n, s):
        nv = oriented(n, v)
        t1 = unit(s - dot(s, nv)[..., None] * nv)
        h = half_vector(v, wo, np.ones(v.shape[:-1]), False, n)
        return dot(h, nv), np.arctan2(dot(h, np.cross(nv, t1)), dot(h, t1))

    c0, a0 = coefficients(v, wo, n, s)
    c1, a1 = coefficients(va, wo_aux, na, sa)
    np.testing.assert_allclose(c1[ok], np.broadcast_to(c0[:, None], ok.shape)[ok], atol=1e-12)
    d_alpha = np.angle(np.exp(1j * (a1 - a0[:, None])))
    assert np.abs(d_alpha[ok]).max() < 1e-9
    # The tangent frame is really used: the isotropic (view-oriented) rule gives other directions.
    wo_iso, ok_iso = run(v, wo, n, LOBE_GLOSSY_R, eta, va, na)
    assert np.abs(wo_iso - wo_aux)[ok & ok_iso].max() > 1e-2


# -- delta -------------------------------------------------------------------------------------
def test_delta_transmission_obeys_snell_and_tir_fails(rng):
    m, k = 300, 4
    for eta_value in (1.5, 1 / 1.5):
        v, wo, n, eta = base_events(LOBE_DELTA_T, m, rng, eta_value=eta_value)
        va, na = perturb(v, rng, k, 0.1), perturb(n, rng, k, 0.1)
        wo_aux, ok = run(v, wo, n, LOBE_DELTA_T, eta, va, na)
        nv = oriented(na, va)
        sin_i = np.linalg.norm(np.cross(va, nv), axis=-1)
        sin_t = np.linalg.norm(np.cross(wo_aux, nv), axis=-1)
        e = np.broadcast_to(eta[:, None], ok.shape)
        np.testing.assert_allclose((e * sin_t)[ok], sin_i[ok], atol=1e-12)
        coplanar = dot(np.cross(va, nv), wo_aux)
        assert np.abs(coplanar[ok]).max() < 1e-12 and np.all(dot(wo_aux, nv)[ok] < 0.0)
        if eta_value > 1.0:
            assert ok.all()
        else:  # from glass to air: exactly the aux viewers beyond the critical angle fail
            np.testing.assert_array_equal(ok, sin_i < e)
            assert (~ok).any() and not wo_aux[~ok].any()


def test_glossy_transmission_tir_fails():
    n = np.array([[0.0, 0.0, 1.0]])
    v = unit(np.array([[0.3, 0.0, 1.0]]))
    eta = np.array([1 / 1.5])
    wo = refract(v, n, eta)
    va = unit(np.array([[[1.0, 0.0, 0.5]]]))  # sin_i = 0.89 > 1 / 1.5
    wo_aux, ok = run(v, wo, n, LOBE_GLOSSY_T, eta, va, n[:, None])
    assert not ok[0, 0] and not wo_aux.any()


def test_delta_reflection_mirrors_about_the_aux_normal(rng):
    m, k = 100, 3
    v, wo, n, eta = base_events(LOBE_DELTA_R, m, rng)
    va, na = perturb(v, rng, k, 0.1), perturb(n, rng, k, 0.1)
    wo_aux, ok = run(v, wo, n, LOBE_DELTA_R, eta, va, na)
    assert ok.all()
    np.testing.assert_allclose(wo_aux, reflect(va, oriented(na, va)), atol=1e-14)


# -- diffuse -----------------------------------------------------------------------------------
def test_diffuse_minimal_rotation(rng):
    m, k = 300, 5
    v, wo, n, eta = base_events(LOBE_DIFFUSE, m, rng)
    va, na = perturb(v, rng, k, 0.05), perturb(n, rng, k, 0.3)
    wo_aux, ok = run(v, wo, n, LOBE_DIFFUSE, eta, va, na)
    assert ok.all()
    nbv, nav = oriented(n, v)[:, None], oriented(na, va)
    np.testing.assert_allclose(dot(wo_aux, nav), np.broadcast_to(dot(wo[:, None], nbv), ok.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(wo_aux, axis=-1), 1.0, atol=1e-14)
    # Minimal rotation: the component along the rotation axis n_base x n_aux is unchanged.
    axis = unit(np.cross(np.broadcast_to(nbv, nav.shape), nav))
    np.testing.assert_allclose(dot(wo_aux, axis), dot(wo[:, None], axis), atol=1e-13)
    # and it takes n_base to n_aux (rotation applied to n_base itself).
    rot_n, ok_n = run(v, nbv[:, 0], n, LOBE_DIFFUSE, eta, va, na)
    np.testing.assert_allclose(rot_n[ok_n], nav[ok_n], atol=1e-14)


def test_diffuse_antiparallel_and_tangent_fail():
    n = np.array([[0.0, 0.0, 1.0]])
    v = unit(np.array([[0.0, 0.6, 0.8]]))
    wo = unit(np.array([[0.3, 0.1, 0.9]]))
    # Viewer on the other side of a flipped normal: the viewer-side normals are antiparallel.
    va = unit(np.array([[[0.0, 0.6, -0.8]]]))
    wo_aux, ok = run(v, wo, n, LOBE_DIFFUSE, np.ones(1), va, -n[:, None])
    assert not ok[0, 0] and not wo_aux.any()
    # wo_base in the tangent plane: no side to keep.
    wo_aux, ok = run(v, np.array([[1.0, 0.0, 0.0]]), n, LOBE_DIFFUSE, np.ones(1), v[:, None], unit(n + 0.1)[:, None])
    assert not ok[0, 0]


# -- parallel-transport ODE on a sphere (S1.1, eq. S8) -----------------------------------------
E = np.array([0.3, 0.2, 4.0])  # fixed eye point; the surface is the unit sphere at the origin (n = x)


def half_vector_ode(h0, x0, u, d, steps=400, c=None):
    """Integrate dh/ds = c dn/ds - (dn/ds . h) n (S8) along the great circle x(s) = cos s x0 + sin s u.

    h0, x0, u : (3,) with u a unit tangent at x0; d : arc length (radians). c = h0 . x0 unless given
    (c = 0 transports a tangent vector). Classical RK4 with ``steps`` steps. Returns h(d) (3,).
    """
    c = float(h0 @ x0) if c is None else c

    def f(s, h):
        n, dn = np.cos(s) * x0 + np.sin(s) * u, -np.sin(s) * x0 + np.cos(s) * u
        return c * dn - (dn @ h) * n

    h, ds = h0.copy(), d / steps
    for i in range(steps):
        s = i * ds
        k1 = f(s, h)
        k2 = f(s + ds / 2, h + ds / 2 * k1)
        k3 = f(s + ds / 2, h + ds / 2 * k2)
        k4 = f(s + ds, h + ds * k3)
        h = h + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return h


def sphere_case(transmit):
    """A base vertex on the sphere with a tilted half-vector; returns x0, v0, h0, wo0, eta, t1 (view tangent)."""
    x0 = unit(np.array([0.2, -0.3, 1.0]))
    v0 = unit(E - x0)
    t1 = unit(v0 - (v0 @ x0) * x0)
    t2 = np.cross(x0, t1)
    c, az = np.cos(0.35), 2.1
    h0 = c * x0 + np.sqrt(1 - c * c) * (np.cos(az) * t1 + np.sin(az) * t2)
    eta = np.array([1.5 if transmit else 1.0])
    wo0 = refract(v0[None], h0[None], eta)[0] if transmit else reflect(v0, h0)
    return x0, v0, h0, wo0, eta, t1, t2


def discrete_h(x0, v0, wo0, eta, x1, transmit):
    """h' at aux point x1 rebuilt from the transported direction (module under test)."""
    v1 = unit(E - x1)
    lobe = LOBE_GLOSSY_T if transmit else LOBE_GLOSSY_R
    wo1, ok = run(v0[None], wo0[None], x0[None], lobe, eta, v1[None, None], x1[None, None])
    assert ok[0, 0]
    return half_vector(v1, wo1[0, 0], eta[0], transmit, x1)


@pytest.mark.parametrize("transmit", [False, True])
def test_transport_matches_ode_where_the_view_tangent_is_parallel(transmit):
    """Along the great circle in the plane of (E, x0, centre) the projected view direction *is* the
    geodesic's tangent, hence parallel-transported: the view-oriented discrete rule and the ODE (S8)
    must then agree for every arc length (to the RK4 error), not just to first order."""
    x0, v0, h0, wo0, eta, t1, _ = sphere_case(transmit)
    for d in (0.01, 0.05, 0.2, -0.1):
        x1 = np.cos(d) * x0 + np.sin(d) * t1
        h_ode = half_vector_ode(h0, x0, t1, d)
        h_disc = discrete_h(x0, v0, wo0, eta, x1, transmit)
        assert np.abs(h_disc - h_ode).max() < 1e-10, d


def test_transport_vs_ode_in_general_directions():
    """Honest comparison off that plane. The ODE carries the tangential part of h parallel; the discrete
    rule keeps its azimuth relative to the *view-projected* tangent t1, which itself turns against the
    parallel frame by an angle dphi = O(d) as the aux point moves a distance d (the eye is at a finite
    distance). So, exactly (to the RK4 error): h_disc = R(n', dphi) h_ode, with the same tilt c; and the
    two agree as the offset goes to 0, but only to first order in d: the error ~ sin(theta_h) |dphi|
    halves with d (it is not O(d^2)). Here (v . n = 0.89, sin theta_h = 0.34) t1 turns by 1.5 to 2.7 rad
    per rad of arc, so |h_disc - h_ode| is 5e-3 to 1e-2 at d = 0.01 rad.
    """
    x0, v0, h0, wo0, eta, t1, t2 = sphere_case(False)
    c = h0 @ x0
    for beta in (0.7, np.pi / 2, 2.5):
        u = np.cos(beta) * t1 + np.sin(beta) * t2
        errors, rates = [], []
        for d in (0.02, 0.01, 0.005):
            x1 = np.cos(d) * x0 + np.sin(d) * u
            h_ode = half_vector_ode(h0, x0, u, d)
            t1_ode = half_vector_ode(t1, x0, u, d, c=0.0)  # parallel-transported view tangent
            h_disc = discrete_h(x0, v0, wo0, eta, x1, False)
            v1 = unit(E - x1)
            t1_aux = unit(v1 - (v1 @ x1) * x1)
            dphi = np.arctan2(np.cross(t1_ode, t1_aux) @ x1, t1_ode @ t1_aux)
            # Rotate h_ode about n' = x1 by dphi (Rodrigues).
            rot = (np.cos(dphi) * h_ode + np.sin(dphi) * np.cross(x1, h_ode)
                   + (1 - np.cos(dphi)) * (x1 @ h_ode) * x1)
            assert np.abs(h_disc - rot).max() < 1e-10
            assert abs(h_disc @ x1 - c) < 1e-12 and abs(h_ode @ x1 - c) < 1e-10
            assert 0.5 * d < abs(dphi) < 3.0 * d
            rates.append(dphi / d)
            errors.append(np.linalg.norm(h_disc - h_ode))
        assert errors[1] < 1.2e-2 and abs(rates[1] - rates[2]) < 0.05 * abs(rates[2])  # dphi / d converges
        assert 1.7 < errors[0] / errors[1] < 2.3 and 1.7 < errors[1] / errors[2] < 2.3


# -- input checks ------------------------------------------------------------------------------
def test_bad_shapes_raise():
    v = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="n_aux"):
        continue_directions(v, v, v, np.zeros(1, np.int8), np.ones(1), v[:, None], v)
    with pytest.raises(ValueError, match="s_aux"):
        continue_directions(v, v, v, np.zeros(1, np.int8), np.ones(1), v[:, None], v[:, None], s_base=v)
