"""BSDF device functions (local frame, one ray) and their batch kernels.

Conventions are those of :mod:`nlnrc_style.bsdfs.base`: ``wo`` toward the viewer, ``wi`` sampled;
``eval`` includes |cos theta_i|; delta lobes return pdf 1 and the flag. Each material is a type
code plus a packed parameter row of ``NPARAM`` floats (row ``row`` of the table ``prm``), laid out per type:

* DIFFUSE: reflectance[0:3]
* CONDUCTOR / ROUGHCONDUCTOR: eta[0:3], k[3:6], specular_reflectance[6:9], alpha_u[9], alpha_v[10]
* DIELECTRIC / ROUGHDIELECTRIC: eta[0], reflectance[1:4], transmittance[4:7], alpha_u[7], alpha_v[8]
* PLASTIC: eta[0], diffuse/(1 - internal reflection)[1:4], specular[4:7], specular sampling weight[7]
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

NPARAM = 12
DIFFUSE, CONDUCTOR, ROUGHCONDUCTOR, DIELECTRIC, ROUGHDIELECTRIC, PLASTIC = range(6)
INV_PI = 1.0 / math.pi
TINY = 1e-300


# -- microfacet and Fresnel helpers ------------------------------------------------------------
@nb.njit(**JIT)
def ggx_D(mx, my, mz, au, av):
    if mz <= 0.0:
        return 0.0
    x = mx / au
    y = my / av
    den = x * x + y * y + mz * mz
    return 1.0 / (math.pi * au * av * den * den)


@nb.njit(**JIT)
def smith_g1(vx, vy, vz, mx, my, mz, au, av):
    if (vx * mx + vy * my + vz * mz) * vz <= 0.0:
        return 0.0
    xy = (au * vx) ** 2 + (av * vy) ** 2
    if xy == 0.0:
        return 1.0
    z2 = vz * vz
    if z2 == 0.0:  # tan(theta) overflows: fully masked
        return 0.0
    return 2.0 / (1.0 + math.sqrt(1.0 + xy / z2))


@nb.njit(**JIT)
def sample_visible(wx, wy, wz, au, av, u1, u2):
    """Heitz 2018 visible-normal sampling; w.z > 0. Returns m."""
    hx, hy, hz = au * wx, av * wy, wz
    ln = math.sqrt(hx * hx + hy * hy + hz * hz)
    hx, hy, hz = hx / ln, hy / ln, hz / ln
    lensq = hx * hx + hy * hy
    if lensq > 0.0:
        inv = 1.0 / math.sqrt(lensq)
        t1x, t1y, t1z = -hy * inv, hx * inv, 0.0
    else:
        t1x, t1y, t1z = 1.0, 0.0, 0.0
    t2x = hy * t1z - hz * t1y
    t2y = hz * t1x - hx * t1z
    t2z = hx * t1y - hy * t1x
    r = math.sqrt(u1)
    phi = 2.0 * math.pi * u2
    p1 = r * math.cos(phi)
    p2 = r * math.sin(phi)
    s = 0.5 * (1.0 + hz)
    p2 = (1.0 - s) * math.sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = math.sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2))
    nx = p1 * t1x + p2 * t2x + p3 * hx
    ny = p1 * t1y + p2 * t2y + p3 * hy
    nz = p1 * t1z + p2 * t2z + p3 * hz
    mx, my, mz = au * nx, av * ny, max(1e-12, nz)
    ln = math.sqrt(mx * mx + my * my + mz * mz)
    return mx / ln, my / ln, mz / ln


@nb.njit(**JIT)
def pdf_visible(wx, wy, wz, mx, my, mz, au, av):
    if wz == 0.0:
        return 0.0
    wm = abs(wx * mx + wy * my + wz * mz)
    return ggx_D(mx, my, mz, au, av) * smith_g1(wx, wy, wz, mx, my, mz, au, av) * wm / abs(wz)


@nb.njit(**JIT)
def fresnel_dielectric(cos_i, eta):
    """(F, cos_t signed, eta_it, eta_ti) for relative IOR eta = int/ext."""
    if cos_i >= 0.0:
        eta_it = eta
    else:
        eta_it = 1.0 / eta
    eta_ti = 1.0 / eta_it
    cos_t_sqr = 1.0 - eta_ti * eta_ti * (1.0 - cos_i * cos_i)
    if eta == 1.0:
        return 0.0, -cos_i, 1.0, 1.0
    if cos_t_sqr <= 0.0:
        return 1.0, 0.0, eta_it, eta_ti
    ci = abs(cos_i)
    ct = math.sqrt(cos_t_sqr)
    a_s = (ci - eta_it * ct) / (ci + eta_it * ct)
    a_p = (eta_it * ci - ct) / (eta_it * ci + ct)
    f = 0.5 * (a_s * a_s + a_p * a_p)
    return f, (-ct if cos_i >= 0.0 else ct), eta_it, eta_ti


@nb.njit(**JIT)
def fresnel_conductor(cos_i, eta, k):
    c = min(max(cos_i, 0.0), 1.0)
    c2 = c * c
    s2 = 1.0 - c2
    eta2 = eta * eta
    k2 = k * k
    t0 = eta2 - k2 - s2
    a2b2 = math.sqrt(max(t0 * t0 + 4.0 * eta2 * k2, 0.0))
    a = math.sqrt(max(0.5 * (a2b2 + t0), 0.0))
    t1 = a2b2 + c2
    t2 = 2.0 * c * a
    rs = (t1 - t2) / max(t1 + t2, TINY)
    t3 = c2 * a2b2 + s2 * s2
    t4 = t2 * s2
    rp = rs * (t3 - t4) / max(t3 + t4, TINY)
    return 0.5 * (rs + rp)


@nb.njit(**JIT)
def sincos_quarter(x):
    """(sin x, cos x) for |x| <= pi/4 from their Taylor series (x^15 / x^16 terms; the first term
    left out is below 5e-17 there), so no libm call and no range reduction."""
    x2 = x * x
    s = x * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362880.0 + x2 * (
        -1.0 / 39916800.0 + x2 * (1.0 / 6227020800.0 + x2 * (-1.0 / 1307674368000.0))))))))
    c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (
        -1.0 / 3628800.0 + x2 * (1.0 / 479001600.0 + x2 * (-1.0 / 87178291200.0 + x2 / 20922789888000.0)))))))
    return s, c


@nb.njit(**JIT)
def concentric_disk_r(u1, u2):
    """Shirley-Chiu concentric map of [0, 1)^2 to the unit disk: (x, y, r) with r the signed radius.

    The angle is pi/4 * (b/a) (or pi/2 minus it, i.e. sine and cosine swapped), always within
    [-pi/4, pi/4], so :func:`sincos_quarter` gives it exactly enough."""
    a = 2.0 * u1 - 1.0
    b = 2.0 * u2 - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0, 0.0
    q = abs(a) > abs(b)
    r = a if q else b
    s, c = sincos_quarter((math.pi / 4.0) * ((b if q else a) / r))
    return (r * c, r * s, r) if q else (r * s, r * c, r)


@nb.njit(**JIT)
def concentric_disk(u1, u2):
    """Shirley-Chiu concentric map of [0, 1)^2 to the unit disk: (x, y)."""
    x, y, _ = concentric_disk_r(u1, u2)
    return x, y


@nb.njit(**JIT)
def square_to_cosine_hemisphere(u1, u2):
    # z from the radius, not from x and y: it need not wait for the sine and cosine.
    x, y, r = concentric_disk_r(u1, u2)
    return x, y, math.sqrt(max(0.0, 1.0 - r * r))


# -- sample -----------------------------------------------------------------------------------
# Inlined into the shading loops, and given the whole parameter table ``prm`` (n_materials, NPARAM)
# with the material's ``row``: a row view would have its reference count updated (atomically, on a
# cache line both worker threads share) on every ray.
@nb.njit(inline="always", **JIT)
def bsdf_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2):
    """Returns (wix, wiy, wiz, wr, wg, wb, pdf, delta, eta); weight 0 marks a failed sample."""
    if code == DIFFUSE:
        x, y, z = square_to_cosine_hemisphere(u1, u2)
        if woz <= 0.0 or z <= 0.0:
            return x, y, z, 0.0, 0.0, 0.0, 0.0, False, 1.0
        return x, y, z, prm[row, 0], prm[row, 1], prm[row, 2], z * INV_PI, False, 1.0
    if code == CONDUCTOR:
        if woz <= 0.0:
            return -wox, -woy, woz, 0.0, 0.0, 0.0, 1.0, True, 1.0
        return (-wox, -woy, woz, fresnel_conductor(woz, prm[row, 0], prm[row, 3]) * prm[row, 6],
                fresnel_conductor(woz, prm[row, 1], prm[row, 4]) * prm[row, 7],
                fresnel_conductor(woz, prm[row, 2], prm[row, 5]) * prm[row, 8], 1.0, True, 1.0)
    if code == ROUGHCONDUCTOR:
        au, av = prm[row, 9], prm[row, 10]
        if woz <= 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
        mx, my, mz = sample_visible(wox, woy, woz, au, av, u1, u2)
        woh = wox * mx + woy * my + woz * mz
        wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
        pdf = pdf_visible(wox, woy, woz, mx, my, mz, au, av) / (4.0 * woh) if woh > 0.0 else 0.0
        if wiz <= 0.0 or woh <= 0.0 or pdf <= 0.0:
            return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
        g = smith_g1(wix, wiy, wiz, mx, my, mz, au, av)
        return (wix, wiy, wiz, fresnel_conductor(woh, prm[row, 0], prm[row, 3]) * prm[row, 6] * g,
                fresnel_conductor(woh, prm[row, 1], prm[row, 4]) * prm[row, 7] * g,
                fresnel_conductor(woh, prm[row, 2], prm[row, 5]) * prm[row, 8] * g, pdf, False, 1.0)
    if code == DIELECTRIC:
        eta = prm[row, 0]
        f, cos_t, eta_it, eta_ti = fresnel_dielectric(woz, eta)
        if woz == 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, True, 1.0
        if u_lobe <= f:
            return -wox, -woy, woz, prm[row, 1], prm[row, 2], prm[row, 3], 1.0, True, 1.0
        s = eta_ti * eta_ti
        return (-eta_ti * wox, -eta_ti * woy, cos_t, prm[row, 4] * s, prm[row, 5] * s, prm[row, 6] * s, 1.0, True,
                eta_it)
    if code == ROUGHDIELECTRIC:
        eta, au, av = prm[row, 0], prm[row, 7], prm[row, 8]
        if woz == 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
        sg = 1.0 if woz >= 0.0 else -1.0
        mx, my, mz = sample_visible(sg * wox, sg * woy, max(sg * woz, 1e-12), au, av, u1, u2)
        p_h = pdf_visible(sg * wox, sg * woy, sg * woz, mx, my, mz, au, av)
        woh = wox * mx + woy * my + woz * mz
        f, cos_t, eta_it, eta_ti = fresnel_dielectric(woh, eta)
        if u_lobe <= f:
            wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
            wih = wix * mx + wiy * my + wiz * mz
            ok = wiz * woz > 0.0 and wih != 0.0
            pdf = abs(p_h * f / (4.0 * wih)) if ok else 0.0
            r, g_, b, e = prm[row, 1], prm[row, 2], prm[row, 3], 1.0
        else:
            c = woh * eta_ti + cos_t
            wix, wiy, wiz = c * mx - eta_ti * wox, c * my - eta_ti * woy, c * mz - eta_ti * woz
            wih = wix * mx + wiy * my + wiz * mz
            den = woh + eta_it * wih
            ok = wiz * woz < 0.0 and wih != 0.0 and den != 0.0
            pdf = abs(p_h * (1.0 - f) * eta_it * eta_it * wih / (den * den)) if ok else 0.0
            s = eta_ti * eta_ti
            r, g_, b, e = prm[row, 4] * s, prm[row, 5] * s, prm[row, 6] * s, eta_it
        g1 = smith_g1(wix, wiy, wiz, mx, my, mz, au, av)
        if not ok or not pdf > 0.0 or not math.isfinite(pdf):
            return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, e
        return wix, wiy, wiz, r * g1, g_ * g1, b * g1, pdf, False, e
    # PLASTIC
    eta = prm[row, 0]
    if woz <= 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    f_o = fresnel_dielectric(min(woz, 1.0), eta)[0]
    sw = prm[row, 7]
    ps = f_o * sw
    pd = (1.0 - f_o) * (1.0 - sw)
    ps = ps / (ps + pd) if ps + pd > 0.0 else 0.0
    pd = 1.0 - ps
    if u_lobe < ps:
        s = f_o / ps
        return -wox, -woy, woz, prm[row, 4] * s, prm[row, 5] * s, prm[row, 6] * s, 1.0, True, 1.0
    x, y, z = square_to_cosine_hemisphere(u1, u2)
    if z <= 0.0 or pd <= 0.0:
        return x, y, z, 0.0, 0.0, 0.0, 0.0, False, 1.0
    f_i = fresnel_dielectric(min(z, 1.0), eta)[0]
    s = (1.0 - f_o) * (1.0 - f_i) / (eta * eta * pd)
    return x, y, z, prm[row, 1] * s, prm[row, 2] * s, prm[row, 3] * s, pd * z * INV_PI, False, 1.0


# -- eval + pdf -------------------------------------------------------------------------------
@nb.njit(inline="always", **JIT)
def bsdf_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz):
    """Non-delta part: returns (fr, fg, fb, pdf) with f including |cos theta_i|."""
    if code == DIFFUSE:
        if woz <= 0.0 or wiz <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        c = wiz * INV_PI
        return prm[row, 0] * c, prm[row, 1] * c, prm[row, 2] * c, c
    if code == CONDUCTOR or code == DIELECTRIC:
        return 0.0, 0.0, 0.0, 0.0
    if code == ROUGHCONDUCTOR:
        if woz <= 0.0 or wiz <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        au, av = prm[row, 9], prm[row, 10]
        hx, hy, hz = wox + wix, woy + wiy, woz + wiz
        ln = math.sqrt(hx * hx + hy * hy + hz * hz)
        if ln <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        hx, hy, hz = hx / ln, hy / ln, hz / ln
        woh = wox * hx + woy * hy + woz * hz
        if woh <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        d = ggx_D(hx, hy, hz, au, av)
        g = smith_g1(wox, woy, woz, hx, hy, hz, au, av) * smith_g1(wix, wiy, wiz, hx, hy, hz, au, av)
        c = d * g / (4.0 * woz)
        pdf = pdf_visible(wox, woy, woz, hx, hy, hz, au, av) / (4.0 * woh)
        return (fresnel_conductor(woh, prm[row, 0], prm[row, 3]) * prm[row, 6] * c,
                fresnel_conductor(woh, prm[row, 1], prm[row, 4]) * prm[row, 7] * c,
                fresnel_conductor(woh, prm[row, 2], prm[row, 5]) * prm[row, 8] * c, pdf)
    if code == ROUGHDIELECTRIC:
        eta, au, av = prm[row, 0], prm[row, 7], prm[row, 8]
        if woz == 0.0 or wiz == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        is_r = woz * wiz > 0.0
        eta_ = eta if woz > 0.0 else 1.0 / eta
        s = 1.0 if is_r else eta_
        hx, hy, hz = wox + wix * s, woy + wiy * s, woz + wiz * s
        ln = math.sqrt(hx * hx + hy * hy + hz * hz)
        if ln <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        if hz < 0.0:
            ln = -ln
        hx, hy, hz = hx / ln, hy / ln, hz / ln
        woh = wox * hx + woy * hy + woz * hz
        wih = wix * hx + wiy * hy + wiz * hz
        if woh * woz <= 0.0 or wih * wiz <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        f = fresnel_dielectric(woh, eta)[0]
        d = ggx_D(hx, hy, hz, au, av)
        g = smith_g1(wox, woy, woz, hx, hy, hz, au, av) * smith_g1(wix, wiy, wiz, hx, hy, hz, au, av)
        sg = 1.0 if woz >= 0.0 else -1.0
        p_h = pdf_visible(sg * wox, sg * woy, sg * woz, hx, hy, hz, au, av)
        if is_r:
            c = f * d * g / (4.0 * abs(woz))
            pdf = abs(p_h * f / (4.0 * wih))
            return prm[row, 1] * c, prm[row, 2] * c, prm[row, 3] * c, pdf
        den = woh + eta_ * wih
        if den == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        c = abs((1.0 - f) * d * g * woh * wih / (abs(woz) * den * den))
        pdf = abs(p_h * (1.0 - f) * eta_ * eta_ * wih / (den * den))
        return prm[row, 4] * c, prm[row, 5] * c, prm[row, 6] * c, pdf
    # PLASTIC: the diffuse lobe only
    if woz <= 0.0 or wiz <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    eta = prm[row, 0]
    f_o = fresnel_dielectric(min(woz, 1.0), eta)[0]
    f_i = fresnel_dielectric(min(wiz, 1.0), eta)[0]
    sw = prm[row, 7]
    ps = f_o * sw
    pd = (1.0 - f_o) * (1.0 - sw)
    pd = pd / (ps + pd) if ps + pd > 0.0 else 0.0
    c = (1.0 - f_o) * (1.0 - f_i) * INV_PI * wiz / (eta * eta)
    return prm[row, 1] * c, prm[row, 2] * c, prm[row, 3] * c, pd * wiz * INV_PI


# -- batch kernels (numpy-facing) ---------------------------------------------------------------
@nb.njit(parallel=True, **JIT)
def sample_batch(codes, prms, wo, u_lobe, u2):
    n = wo.shape[0]
    wi = np.empty((n, 3))
    weight = np.empty((n, 3))
    pdf = np.empty(n)
    delta = np.empty(n, np.bool_)
    eta = np.empty(n)
    for i in nb.prange(n):
        r = bsdf_sample(codes[i], prms, i, wo[i, 0], wo[i, 1], wo[i, 2], u_lobe[i], u2[i, 0], u2[i, 1])
        wi[i, 0], wi[i, 1], wi[i, 2] = r[0], r[1], r[2]
        weight[i, 0], weight[i, 1], weight[i, 2] = r[3], r[4], r[5]
        pdf[i], delta[i], eta[i] = r[6], r[7], r[8]
    return wi, weight, pdf, delta, eta


@nb.njit(parallel=True, **JIT)
def eval_pdf_batch(codes, prms, wo, wi):
    n = wo.shape[0]
    f = np.empty((n, 3))
    pdf = np.empty(n)
    for i in nb.prange(n):
        r = bsdf_eval_pdf(codes[i], prms, i, wo[i, 0], wo[i, 1], wo[i, 2], wi[i, 0], wi[i, 1], wi[i, 2])
        f[i, 0], f[i, 1], f[i, 2], pdf[i] = r[0], r[1], r[2], r[3]
    return f, pdf
