"""GGX (Trowbridge-Reitz) microfacet distribution, anisotropic, in the local shading frame.

Directions are local (n, 3) unit vectors with +z the macro-surface normal. ``alpha_u, alpha_v``
are (n,) roughnesses along local x and y. Visible-normal sampling follows Heitz 2018
("Sampling the GGX distribution of visible normals"); the Smith masking term is Mitsuba's, which
returns 0 when a microfacet is seen from its back.
"""

from __future__ import annotations

import numpy as np


def ggx_D(m: np.ndarray, au: np.ndarray, av: np.ndarray) -> np.ndarray:
    """Normal distribution D(m) per unit solid angle of m (projected area normalised). (n,)"""
    cz = m[:, 2]
    x = m[:, 0] / au
    y = m[:, 1] / av
    denom = x * x + y * y + cz * cz
    d = 1.0 / (np.pi * au * av * denom * denom)
    return np.where(cz > 0.0, d, 0.0)


def smith_g1(v: np.ndarray, m: np.ndarray, au: np.ndarray, av: np.ndarray) -> np.ndarray:
    """Smith masking G1(v, m) for GGX; 0 where ``v`` sees the back of ``m``. (n,)"""
    xy = (au * v[:, 0]) ** 2 + (av * v[:, 1]) ** 2
    z2 = v[:, 2] ** 2
    tan2 = xy / np.where(z2 > 0.0, z2, 1.0)
    g = 2.0 / (1.0 + np.sqrt(1.0 + tan2))
    g = np.where(xy == 0.0, 1.0, g)
    vm = np.einsum("ij,ij->i", v, m)
    return np.where(vm * v[:, 2] > 0.0, g, 0.0)


def sample_visible(wo: np.ndarray, au: np.ndarray, av: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Sample a microfacet normal from the distribution of normals visible from ``wo``.

    wo : (n, 3) local, wo.z > 0 ; u : (n, 2). Returns m (n, 3) with m.z > 0. Density is
    :func:`pdf_visible`."""
    # Stretch the view vector so the distribution becomes the isotropic unit-roughness one.
    vh = np.stack([au * wo[:, 0], av * wo[:, 1], wo[:, 2]], axis=-1)
    vh /= np.linalg.norm(vh, axis=-1, keepdims=True)
    # Orthonormal basis around the stretched view vector.
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    inv = 1.0 / np.sqrt(np.where(lensq > 0.0, lensq, 1.0))
    t1 = np.where(
        (lensq > 0.0)[:, None],
        np.stack([-vh[:, 1] * inv, vh[:, 0] * inv, np.zeros_like(lensq)], axis=-1),
        np.array([1.0, 0.0, 0.0]),
    )
    t2 = np.cross(vh, t1)
    # Sample the projected half disk.
    r = np.sqrt(u[:, 0])
    phi = 2.0 * np.pi * u[:, 1]
    p1 = r * np.cos(phi)
    p2 = r * np.sin(phi)
    s = 0.5 * (1.0 + vh[:, 2])
    p2 = (1.0 - s) * np.sqrt(np.maximum(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))
    nh = p1[:, None] * t1 + p2[:, None] * t2 + p3[:, None] * vh
    # Unstretch back to the roughness of the surface.
    m = np.stack([au * nh[:, 0], av * nh[:, 1], np.maximum(1e-12, nh[:, 2])], axis=-1)
    return m / np.linalg.norm(m, axis=-1, keepdims=True)


def pdf_visible(wo: np.ndarray, m: np.ndarray, au: np.ndarray, av: np.ndarray) -> np.ndarray:
    """Density of :func:`sample_visible` per unit solid angle of m: G1(wo) |wo.m| D(m) / wo.z. (n,)"""
    cz = wo[:, 2]
    vm = np.abs(np.einsum("ij,ij->i", wo, m))
    d = ggx_D(m, au, av) * smith_g1(wo, m, au, av) * vm / np.where(cz != 0.0, np.abs(cz), 1.0)
    return np.where(cz != 0.0, d, 0.0)


def fresnel_dielectric(cos_i: np.ndarray, eta: np.ndarray):
    """Unpolarised Fresnel reflectance at a dielectric interface of relative IOR ``eta`` (int/ext).

    cos_i : (n,) signed cosine of the incident direction with the normal (negative = inside).
    Returns ``(F, cos_t, eta_it, eta_ti)`` with ``cos_t`` signed opposite to ``cos_i`` (0 under
    total internal reflection, where F = 1)."""
    outside = cos_i >= 0.0
    eta_it = np.where(outside, eta, 1.0 / eta)
    eta_ti = 1.0 / eta_it
    cos_t_sqr = 1.0 - eta_ti * eta_ti * (1.0 - cos_i * cos_i)
    ci = np.abs(cos_i)
    ct = np.sqrt(np.maximum(cos_t_sqr, 0.0))
    a_s = (ci - eta_it * ct) / (ci + eta_it * ct)
    a_p = (eta_it * ci - ct) / (eta_it * ci + ct)
    f = 0.5 * (a_s * a_s + a_p * a_p)
    tir = cos_t_sqr <= 0.0
    f = np.where(tir, 1.0, f)
    f = np.where(eta == 1.0, 0.0, f)
    cos_t = np.where(tir, 0.0, np.where(outside, -ct, ct))
    return f, cos_t, eta_it, eta_ti


def fresnel_conductor(cos_i: np.ndarray, eta: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Exact unpolarised Fresnel reflectance of a conductor, complex IOR ``eta + i k``.

    cos_i : (n,) in [0, 1] ; eta, k : (n, 3). Returns (n, 3)."""
    c = np.clip(cos_i, 0.0, 1.0)[:, None]
    c2 = c * c
    s2 = 1.0 - c2
    eta2 = eta * eta
    k2 = k * k
    t0 = eta2 - k2 - s2
    a2b2 = np.sqrt(np.maximum(t0 * t0 + 4.0 * eta2 * k2, 0.0))
    a = np.sqrt(np.maximum(0.5 * (a2b2 + t0), 0.0))
    t1 = a2b2 + c2
    t2 = 2.0 * c * a
    rs = (t1 - t2) / np.maximum(t1 + t2, 1e-300)
    t3 = c2 * a2b2 + s2 * s2
    t4 = t2 * s2
    rp = rs * (t3 - t4) / np.maximum(t3 + t4, 1e-300)
    return 0.5 * (rs + rp)


def fresnel_diffuse_reflectance(eta: float) -> float:
    """Hemispherical average of the dielectric Fresnel reflectance (cosine-weighted), by quadrature.

    Used by the plastic model's internal-reflection term; ``eta`` relative IOR."""
    n = 4096
    mu = (np.arange(n) + 0.5) / n  # cos(theta) samples
    f, _, _, _ = fresnel_dielectric(mu, np.full(n, eta))
    return float(np.sum(f * 2.0 * mu) / n)


def reflect(w: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Reflect ``w`` (pointing away) about normal ``m``: 2 (w.m) m - w. (n, 3)"""
    wm = np.einsum("ij,ij->i", w, m)
    return 2.0 * wm[:, None] * m - w


def refract(w: np.ndarray, m: np.ndarray, cos_t: np.ndarray, eta_ti: np.ndarray) -> np.ndarray:
    """Refract ``w`` (pointing away) through microfacet ``m`` given signed ``cos_t`` and 1/eta_it."""
    wm = np.einsum("ij,ij->i", w, m)
    return (wm * eta_ti + cos_t)[:, None] * m - eta_ti[:, None] * w
