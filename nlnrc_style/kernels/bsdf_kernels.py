"""BSDF device functions (local frame, one ray) and their batch kernels.

Conventions are those of :mod:`nlnrc_style.bsdfs.base`: ``wo`` toward the viewer, ``wi`` sampled;
``eval`` includes |cos theta_i|; delta lobes return pdf 1 and the flag. Each material is a type
code plus a packed parameter row of ``NPARAM`` floats (row ``row`` of the table ``prm``), laid out per type:

* DIFFUSE: reflectance[0:3]
* CONDUCTOR / ROUGHCONDUCTOR: eta[0:3], k[3:6], specular_reflectance[6:9], alpha_u[9], alpha_v[10],
  GGX flag[11] (0: Beckmann, 1: GGX)
* DIELECTRIC / ROUGHDIELECTRIC: eta[0], reflectance[1:4], transmittance[4:7], alpha_u[7], alpha_v[8],
  GGX flag[9]
* PLASTIC: eta[0], diffuse/(1 - internal reflection)[1:4], specular[4:7], specular sampling weight[7]
* ROUGHPLASTIC: eta[0], diffuse/(1 - internal reflection)[1:4], specular[4:7], specular sampling
  weight[7], alpha[8], GGX flag[9], the coating's transmittance at cos theta = i / 63 for
  i = 0..63 [16:80] (linearly interpolated, as Mitsuba's table)
* THINDIELECTRIC: eta[0], reflectance[1:4], transmittance[4:7] (a thin sheet: light leaves it
  reflected or straight through, with the internal reflections summed as Mitsuba's)
* PRINCIPLED: base_color[0:3], roughness[3], metallic[4], eta[5], spec_tint[6], anisotropic[7],
  sheen[8], sheen_tint[9], clearcoat[10], clearcoat_gloss[11], flatness[12], the sampling rates of
  the main specular[13], diffuse[14] and clearcoat[15] lobes, spec_trans[16] (Mitsuba's
  ``principled``: every parameter a texture may drive is read raw, the GGX alphas and the
  clearcoat's GTR1 alpha are derived at the hit)
* PRINCIPLEDTHIN: base_color[0:3], roughness[3], anisotropic[4], eta[5], spec_tint[6], sheen[7],
  sheen_tint[8], flatness[9], spec_trans[10], diff_trans[11] (Mitsuba's 0..2), the sampling
  rates of the specular reflection[12], specular transmission[13], diffuse reflection[14] and
  diffuse transmission[15] lobes (Mitsuba's ``principledthin``, a two-sided thin sheet)
* BLEND: weight[0], then the code[1] and table row[2] of the first nested BSDF and those of the
  second [3], [4] (Mitsuba's ``blendbsdf``: (1 - weight) first + weight second; the nested rows
  are other rows of the same table, never a BLEND or MASKED one)
* any code + MASKED: the same, inside a ``mask`` of opacity [80] (Mitsuba's: eval and pdf times
  the opacity, a null interaction otherwise)
* any code + PERTURBED (with or without MASKED): the same, under a ``normalmap`` or ``bumpmap``
  (Mitsuba's): the perturbed normal in the local frame of the unperturbed shading frame [81:84],
  written at each hit (:func:`nlnrc_style.kernels.texture_kernels.perturb_row`), the flags
  [84] (PFLAG_*) and a tangent hint [85:88] in the same frame. The nested BSDF is evaluated in
  the frame of that normal whose s is the hint made orthogonal to it; a direction must lie on
  the same side in both frames; with PFLAG_SHADOW the value is times Conty Estevez et al.'s
  (2019) terminator-softening shadowing term; with PFLAG_FLIP a normal that faces away from the
  viewer is mirrored about the unperturbed one (x, y negated), as Mitsuba's
  ``flip_invalid_normals``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

NPARAM = 88
(DIFFUSE, CONDUCTOR, ROUGHCONDUCTOR, DIELECTRIC, ROUGHDIELECTRIC, PLASTIC, ROUGHPLASTIC, THINDIELECTRIC,
 PRINCIPLED, BLEND, PRINCIPLEDTHIN) = range(11)
#: A material's code is MASKED + its BSDF's code when a ``mask`` of constant opacity (row slot
#: MASK_SLOT) wraps it: the opacity picks the BSDF, else the path passes straight through.
MASKED, MASK_SLOT = 16, 80
#: A material's code has PERTURBED added when a ``normalmap`` or ``bumpmap`` wraps its BSDF.
PERTURBED, PN_SLOT, PFLAG_SLOT, PTAN_SLOT = 32, 81, 84, 85
#: Perturbation flags (row slot PFLAG_SLOT): flip_invalid_normals, use_shadowing_function, a bump
#: map (the hit writes the height gradient, then the normal), a ``twosided`` inside the map.
PFLAG_FLIP, PFLAG_SHADOW, PFLAG_BUMP, PFLAG_TWOSIDED_IN = 1, 2, 4, 8
BECKMANN, GGX = 0, 1
#: How many leading slots of its row each BSDF reads (a masked one also reads MASK_SLOT).
ROW_USED = {DIFFUSE: 3, CONDUCTOR: 12, ROUGHCONDUCTOR: 12, DIELECTRIC: 10, ROUGHDIELECTRIC: 10, PLASTIC: 8,
            ROUGHPLASTIC: 80, THINDIELECTRIC: 7, PRINCIPLED: 17, BLEND: 5, PRINCIPLEDTHIN: 16}
# Lobes a BSDF sample reports (exported events): none (failed sample), diffuse, glossy reflection
# or transmission (a microfacet normal), delta reflection or transmission.
LOBE_NONE, LOBE_DIFFUSE, LOBE_GLOSSY_R, LOBE_GLOSSY_T, LOBE_DELTA_R, LOBE_DELTA_T = -1, 0, 1, 2, 3, 4
#: Rough plastic: entries of the coating transmittance table and their offset in the row.
TABLE_RES = 64
TABLE_OFF = 16
INV_PI = 1.0 / math.pi
INV_SQRT_PI = 1.0 / math.sqrt(math.pi)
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


# -- Beckmann ---------------------------------------------------------------------------------
@nb.njit(**JIT)
def beckmann_D(mx, my, mz, au, av):
    """Anisotropic Beckmann distribution exp(-tan^2 theta_m (cos^2 phi / au^2 + sin^2 phi / av^2))
    / (pi au av cos^4 theta_m); 0 where it is below 1e-20 / cos theta_m (as Mitsuba)."""
    if mz <= 0.0:
        return 0.0
    z2 = mz * mz
    x = mx / au
    y = my / av
    e = (x * x + y * y) / z2
    if e > 700.0:
        return 0.0
    d = math.exp(-e) / (math.pi * au * av * z2 * z2)
    return d if d * mz > 1e-20 else 0.0


@nb.njit(inline="always", **JIT)
def _beckmann_a(vx, vy, vz, mx, my, mz, au, av):
    """a = 1 / (alpha tan theta) of direction v for Smith's Beckmann G1: -1 where G1 = 0 (v and m
    on opposite sides, or v in the surface), inf where G1 = 1 (v along the normal)."""
    if (vx * mx + vy * my + vz * mz) * vz <= 0.0:
        return -1.0
    xy = (au * vx) ** 2 + (av * vy) ** 2
    if xy == 0.0:
        return np.inf
    z2 = vz * vz
    if z2 == 0.0:
        return -1.0
    return math.sqrt(z2 / xy)


@nb.njit(**JIT)
def beckmann_g1(vx, vy, vz, mx, my, mz, au, av):
    """Smith G1 of Beckmann with the rational approximation of 2 / (1 + erf(a) + exp(-a^2) / (a sqrt pi))
    (a = 1 / (alpha tan theta), 1 from a = 1.6; Mitsuba 3 uses the same, error < 0.35 %)."""
    a = _beckmann_a(vx, vy, vz, mx, my, mz, au, av)
    if a < 0.0:
        return 0.0
    if a >= 1.6:
        return 1.0
    a2 = a * a
    return (3.535 * a + 2.181 * a2) / (1.0 + 2.276 * a + 2.577 * a2)


@nb.njit(**JIT)
def beckmann_g1_exact(vx, vy, vz, mx, my, mz, au, av):
    """Smith G1 of Beckmann, exact: 2 / (1 + erf(a) + exp(-a^2) / (a sqrt pi)). It normalises the
    visible normals, so the sampling density uses it (eval keeps Mitsuba's approximation)."""
    a = _beckmann_a(vx, vy, vz, mx, my, mz, au, av)
    if a < 0.0:
        return 0.0
    if a > 26.0:  # exp(-a^2) / a below 1e-294 (and a = inf)
        return 1.0
    return 2.0 / (1.0 + math.erf(a) + INV_SQRT_PI * math.exp(-a * a) / a)


@nb.njit(**JIT)
def erfinv(z):
    """Inverse error function on (-1, 1) (|z| clamped to 1 - 1e-15): Giles' single-precision
    polynomial, then two Halley steps (double precision)."""
    z = min(max(z, -1.0 + 1e-15), 1.0 - 1e-15)
    w = -math.log((1.0 - z) * (1.0 + z))
    if w < 5.0:
        w = w - 2.5
        p = 2.81022636e-08
        p = 3.43273939e-07 + p * w
        p = -3.5233877e-06 + p * w
        p = -4.39150654e-06 + p * w
        p = 0.00021858087 + p * w
        p = -0.00125372503 + p * w
        p = -0.00417768164 + p * w
        p = 0.246640727 + p * w
        p = 1.50140941 + p * w
    else:
        w = math.sqrt(w) - 3.0
        p = -0.000200214257
        p = 0.000100950558 + p * w
        p = 0.00134934322 + p * w
        p = -0.00367342844 + p * w
        p = 0.00573950773 + p * w
        p = -0.0076224613 + p * w
        p = 0.00943887047 + p * w
        p = 1.00167406 + p * w
        p = 2.83297682 + p * w
    y = p * z
    # Halley steps on erf(y) - z, written as (1 - |z|) - erfc(|y|) for |z| > 1/2 (exact 1 - |z|,
    # no cancellation in the tails)
    az, ay = abs(z), abs(y)
    for _ in range(2):
        e = (1.0 - az) - math.erfc(ay) if az > 0.5 else math.erf(ay) - az
        ay -= e / (2.0 * INV_SQRT_PI * math.exp(-ay * ay) + ay * e)
    return ay if z >= 0.0 else -ay


@nb.njit(**JIT)
def beckmann_slope_x(t, u):
    """Slope x of the visible Beckmann normals (alpha 1) seen from tan theta = t >= 0 along +x:
    the root of C(x) = u C(cot theta), C(x) = erfc(-x) + t exp(-x^2) / sqrt(pi) (the unnormalised
    CDF of (1 - t x) exp(-x^2) on x < cot theta), by Newton's method kept inside a bracket."""
    u = min(max(u, 1e-12), 1.0 - 1e-12)
    c = t * INV_SQRT_PI
    cot = 1.0 / t if t > 0.0 else 1e300
    norm = math.erfc(-cot) + (c * math.exp(-cot * cot) if cot < 30.0 else 0.0)
    target = u * norm
    lo, hi = -6.0, min(cot, 6.0)
    # first guess: the exact root for t -> inf, as in Mitsuba (in the erf domain)
    mx = math.erf(min(cot, 6.0))
    x = erfinv(mx - (mx + 1.0) * math.erf(math.sqrt(-math.log(u))))
    if not lo < x < hi:
        x = 0.5 * (lo + hi)
    for _ in range(40):
        ex = math.exp(-x * x)
        g = math.erfc(-x) + c * ex - target
        if g > 0.0:
            hi = x
        else:
            lo = x
        d = 2.0 * INV_SQRT_PI * ex * (1.0 - t * x)
        xn = x - g / d if d > 0.0 else 0.5 * (lo + hi)
        if abs(xn - x) <= 1e-13 * (1.0 + abs(x)):
            return xn
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        x = xn
    return x


@nb.njit(inline="always", **JIT)
def stretched_azimuth(wx, wy, wz, au, av):
    """The slope samplers' view of w: the direction stretched by (au, av) to unit roughness and
    normalised; returns its z, its length in the xy plane and the cos / sin of its azimuth."""
    sx, sy, sz = au * wx, av * wy, wz
    ln = math.sqrt(sx * sx + sy * sy + sz * sz)
    sx, sy, sz = sx / ln, sy / ln, sz / ln
    st = math.sqrt(sx * sx + sy * sy)
    if st > 0.0:
        return sz, st, sx / st, sy / st
    return sz, st, 1.0, 0.0


@nb.njit(inline="always", **JIT)
def slope_normal(tx, ty, cp, sp, au, av):
    """The microfacet normal of unit-roughness slope (tx, ty) sampled in the frame of azimuth
    (cp, sp): rotated back, unstretched by (au, av)."""
    qx = (cp * tx - sp * ty) * au
    qy = (sp * tx + cp * ty) * av
    ln = math.sqrt(qx * qx + qy * qy + 1.0)
    return -qx / ln, -qy / ln, 1.0 / ln


@nb.njit(**JIT)
def beckmann_sample_visible(wx, wy, wz, au, av, u1, u2):
    """Visible Beckmann normals seen from w (w.z > 0): stretch w, sample the alpha = 1 slopes
    (x by inverting its CDF, y Gaussian), rotate, unstretch. Returns m."""
    sz, st, cp, sp = stretched_azimuth(wx, wy, wz, au, av)
    tx = beckmann_slope_x(st / max(sz, 1e-300), u1)
    ty = erfinv(2.0 * u2 - 1.0)
    return slope_normal(tx, ty, cp, sp, au, av)


# -- distribution dispatch (ggx: bool) ---------------------------------------------------------
@nb.njit(**JIT)
def mf_D(ggx, mx, my, mz, au, av):
    if ggx:
        return ggx_D(mx, my, mz, au, av)
    return beckmann_D(mx, my, mz, au, av)


@nb.njit(**JIT)
def mf_g1(ggx, vx, vy, vz, mx, my, mz, au, av):
    if ggx:
        return smith_g1(vx, vy, vz, mx, my, mz, au, av)
    return beckmann_g1(vx, vy, vz, mx, my, mz, au, av)


@nb.njit(**JIT)
def mf_g1_pdf(ggx, vx, vy, vz, mx, my, mz, au, av):
    """The G1 that normalises the visible normals (exact Smith G1: differs from :func:`mf_g1` for
    Beckmann, where eval uses Mitsuba's rational approximation, by < 0.35 %)."""
    if ggx:
        return smith_g1(vx, vy, vz, mx, my, mz, au, av)
    return beckmann_g1_exact(vx, vy, vz, mx, my, mz, au, av)


@nb.njit(**JIT)
def mf_g1_ratio(ggx, vx, vy, vz, mx, my, mz, au, av):
    """mf_g1 / mf_g1_pdf for w (1 for GGX): the factor a sampled weight keeps of the viewer's G1."""
    if ggx:
        return 1.0
    e = beckmann_g1_exact(vx, vy, vz, mx, my, mz, au, av)
    return beckmann_g1(vx, vy, vz, mx, my, mz, au, av) / e if e > 0.0 else 0.0


@nb.njit(**JIT)
def mf_sample(ggx, wx, wy, wz, au, av, u1, u2):
    if ggx:
        return sample_visible(wx, wy, wz, au, av, u1, u2)
    return beckmann_sample_visible(wx, wy, wz, au, av, u1, u2)


@nb.njit(**JIT)
def mf_pdf_visible(ggx, wx, wy, wz, mx, my, mz, au, av):
    """Density of visible normals D(m) G1(w, m) |w.m| / w.z (G1 exact, :func:`mf_g1_pdf`)."""
    if wz == 0.0:
        return 0.0
    wm = abs(wx * mx + wy * my + wz * mz)
    return mf_D(ggx, mx, my, mz, au, av) * mf_g1_pdf(ggx, wx, wy, wz, mx, my, mz, au, av) * wm / abs(wz)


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


# -- rough conductor and dielectric (out of line: the inlined dispatch stays small) --------------
@nb.njit(**JIT)
def roughconductor_sample(prm, row, wox, woy, woz, u1, u2):
    """Visible-normal sample of the rough conductor (bsdf_sample's tuple)."""
    au, av, ggx = prm[row, 9], prm[row, 10], prm[row, 11] != 0.0
    if woz <= 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    mx, my, mz = mf_sample(ggx, wox, woy, woz, au, av, u1, u2)
    woh = wox * mx + woy * my + woz * mz
    wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
    pdf = mf_pdf_visible(ggx, wox, woy, woz, mx, my, mz, au, av) / (4.0 * woh) if woh > 0.0 else 0.0
    if wiz <= 0.0 or woh <= 0.0 or pdf <= 0.0:
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
    g = mf_g1(ggx, wix, wiy, wiz, mx, my, mz, au, av) * mf_g1_ratio(ggx, wox, woy, woz, mx, my, mz, au, av)
    return (wix, wiy, wiz, fresnel_conductor(woh, prm[row, 0], prm[row, 3]) * prm[row, 6] * g,
            fresnel_conductor(woh, prm[row, 1], prm[row, 4]) * prm[row, 7] * g,
            fresnel_conductor(woh, prm[row, 2], prm[row, 5]) * prm[row, 8] * g, pdf, False, 1.0)


@nb.njit(**JIT)
def roughconductor_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """(fr, fg, fb, pdf) of the rough conductor."""
    if woz <= 0.0 or wiz <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    au, av, ggx = prm[row, 9], prm[row, 10], prm[row, 11] != 0.0
    hx, hy, hz = wox + wix, woy + wiy, woz + wiz
    ln = math.sqrt(hx * hx + hy * hy + hz * hz)
    if ln <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    hx, hy, hz = hx / ln, hy / ln, hz / ln
    woh = wox * hx + woy * hy + woz * hz
    if woh <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    d = mf_D(ggx, hx, hy, hz, au, av)
    g = mf_g1(ggx, wox, woy, woz, hx, hy, hz, au, av) * mf_g1(ggx, wix, wiy, wiz, hx, hy, hz, au, av)
    c = d * g / (4.0 * woz)
    pdf = mf_pdf_visible(ggx, wox, woy, woz, hx, hy, hz, au, av) / (4.0 * woh)
    return (fresnel_conductor(woh, prm[row, 0], prm[row, 3]) * prm[row, 6] * c,
            fresnel_conductor(woh, prm[row, 1], prm[row, 4]) * prm[row, 7] * c,
            fresnel_conductor(woh, prm[row, 2], prm[row, 5]) * prm[row, 8] * c, pdf)


@nb.njit(**JIT)
def roughdielectric_sample(prm, row, wox, woy, woz, u_lobe, u1, u2):
    """Visible-normal sample of the rough dielectric, reflection with probability F (bsdf_sample's tuple)."""
    eta, au, av, ggx = prm[row, 0], prm[row, 7], prm[row, 8], prm[row, 9] != 0.0
    if woz == 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    sg = 1.0 if woz >= 0.0 else -1.0
    mx, my, mz = mf_sample(ggx, sg * wox, sg * woy, max(sg * woz, 1e-12), au, av, u1, u2)
    p_h = mf_pdf_visible(ggx, sg * wox, sg * woy, sg * woz, mx, my, mz, au, av)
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
    g1 = mf_g1(ggx, wix, wiy, wiz, mx, my, mz, au, av) * mf_g1_ratio(ggx, wox, woy, woz, mx, my, mz, au, av)
    if not ok or not pdf > 0.0 or not math.isfinite(pdf):
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, e
    return wix, wiy, wiz, r * g1, g_ * g1, b * g1, pdf, False, e


@nb.njit(inline="always", **JIT)
def generalized_half(wox, woy, woz, wix, wiy, wiz, eta):
    """The microfacet normal h (upper side) taking wo to wi: by reflection when they lie on one
    side, else by refraction through relative IOR eta (int / ext), wo + eta_path wi normalised.
    Returns (ok, hx, hy, hz, wo.h, wi.h, eta_path); ok is False where no microfacet faces wo from
    wo's side and wi from wi's."""
    eta_path = eta if woz > 0.0 else 1.0 / eta
    s = 1.0 if woz * wiz > 0.0 else eta_path
    hx, hy, hz = wox + wix * s, woy + wiy * s, woz + wiz * s
    ln = math.sqrt(hx * hx + hy * hy + hz * hz)
    if ln <= 0.0:
        return False, 0.0, 0.0, 1.0, 0.0, 0.0, eta_path
    if hz < 0.0:
        ln = -ln
    hx, hy, hz = hx / ln, hy / ln, hz / ln
    woh = wox * hx + woy * hy + woz * hz
    wih = wix * hx + wiy * hy + wiz * hz
    return woh * woz > 0.0 and wih * wiz > 0.0, hx, hy, hz, woh, wih, eta_path


@nb.njit(**JIT)
def roughdielectric_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """(fr, fg, fb, pdf) of the rough dielectric (reflection or refraction by the sides of wo, wi)."""
    eta, au, av, ggx = prm[row, 0], prm[row, 7], prm[row, 8], prm[row, 9] != 0.0
    if woz == 0.0 or wiz == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    is_r = woz * wiz > 0.0
    ok, hx, hy, hz, woh, wih, eta_ = generalized_half(wox, woy, woz, wix, wiy, wiz, eta)
    if not ok:
        return 0.0, 0.0, 0.0, 0.0
    f = fresnel_dielectric(woh, eta)[0]
    d = mf_D(ggx, hx, hy, hz, au, av)
    g = mf_g1(ggx, wox, woy, woz, hx, hy, hz, au, av) * mf_g1(ggx, wix, wiy, wiz, hx, hy, hz, au, av)
    sg = 1.0 if woz >= 0.0 else -1.0
    p_h = mf_pdf_visible(ggx, sg * wox, sg * woy, sg * woz, hx, hy, hz, au, av)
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


# -- rough plastic ----------------------------------------------------------------------------
@nb.njit(**JIT)
def coating_transmittance(prm, row, c):
    """The rough coating's tabulated transmittance at cos theta = c in (0, 1], linearly interpolated."""
    x = min(c, 1.0) * (TABLE_RES - 1)
    i = min(int(x), TABLE_RES - 2)
    f = x - i
    return (1.0 - f) * prm[row, TABLE_OFF + i] + f * prm[row, TABLE_OFF + i + 1]


@nb.njit(**JIT)
def roughplastic_specular_prob(prm, row, t_o):
    """Probability of sampling the specular lobe: (1 - T(wo)) w_s against T(wo) (1 - w_s)."""
    sw = prm[row, 7]
    ps = (1.0 - t_o) * sw
    pd = t_o * (1.0 - sw)
    return ps / (ps + pd) if ps + pd > 0.0 else 0.0


@nb.njit(**JIT)
def roughplastic_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """Both lobes: rough dielectric reflection F D G / (4 cos_o) plus the diffuse base
    diff' T(wo) T(wi) cos_i / (pi eta^2); pdf = mixture of visible normals and cosine."""
    if woz <= 0.0 or wiz <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    eta, alpha, ggx = prm[row, 0], prm[row, 8], prm[row, 9] != 0.0
    hx, hy, hz = wox + wix, woy + wiy, woz + wiz
    ln = math.sqrt(hx * hx + hy * hy + hz * hz)
    hx, hy, hz = hx / ln, hy / ln, hz / ln
    woh = wox * hx + woy * hy + woz * hz
    d = mf_D(ggx, hx, hy, hz, alpha, alpha)
    g = mf_g1(ggx, wox, woy, woz, hx, hy, hz, alpha, alpha) * mf_g1(ggx, wix, wiy, wiz, hx, hy, hz, alpha, alpha)
    f = fresnel_dielectric(woh, eta)[0]
    cs = f * d * g / (4.0 * woz)
    t_o = coating_transmittance(prm, row, woz)
    t_i = coating_transmittance(prm, row, wiz)
    cd = INV_PI * wiz * t_o * t_i / (eta * eta)
    ps = roughplastic_specular_prob(prm, row, t_o)
    pdf = ps * d * mf_g1_pdf(ggx, wox, woy, woz, hx, hy, hz, alpha, alpha) / (4.0 * woz) + (1.0 - ps) * wiz * INV_PI
    return (prm[row, 4] * cs + prm[row, 1] * cd, prm[row, 5] * cs + prm[row, 2] * cd,
            prm[row, 6] * cs + prm[row, 3] * cd, pdf)


@nb.njit(**JIT)
def roughplastic_sample(prm, row, wox, woy, woz, u_lobe, u1, u2):
    """Specular lobe (visible normals, reflected) or the cosine lobe; weight = eval / pdf of the
    whole mixture, as Mitsuba."""
    if woz <= 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    ps = roughplastic_specular_prob(prm, row, coating_transmittance(prm, row, woz))
    if u_lobe < ps:
        alpha, ggx = prm[row, 8], prm[row, 9] != 0.0
        mx, my, mz = mf_sample(ggx, wox, woy, woz, alpha, alpha, u1, u2)
        woh = wox * mx + woy * my + woz * mz
        wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
    else:
        wix, wiy, wiz = square_to_cosine_hemisphere(u1, u2)
    r, g, b, pdf = roughplastic_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if not pdf > 0.0 or not math.isfinite(pdf):
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
    return wix, wiy, wiz, r / pdf, g / pdf, b / pdf, pdf, False, 1.0


@nb.njit(**JIT)
def ggx_sample_visible_slopes(wx, wy, wz, au, av, u1, u2):
    """Visible GGX normals by Heitz and d'Eon's 2014 slope construction (a disk sample warped toward
    the visible half, projected, turned into a slope): the same distribution as
    :func:`sample_visible` with Mitsuba's map of the unit square, so quadratures over the square
    (the rough plastic tables) follow Mitsuba's nodes. w.z > 0."""
    sz, st, cp, sp = stretched_azimuth(wx, wy, wz, au, av)
    px, py = concentric_disk(u1, u2)
    s = 0.5 * (1.0 + sz)
    py = (1.0 - s) * math.sqrt(max(0.0, 1.0 - px * px)) + s * py
    pz = math.sqrt(max(0.0, 1.0 - px * px - py * py))
    norm = 1.0 / (st * py + sz * pz)
    tx, ty = (sz * py - st * pz) * norm, px * norm
    return slope_normal(tx, ty, cp, sp, au, av)


@nb.njit(**JIT)
def coating_normals(ggx, alpha, wx, wz, nodes):
    """Visible normals seen from (wx, 0, wz) at the Gauss-Legendre nodes (mapped to [0, 1]) of both
    sample coordinates: (n, n, 3). Beckmann's sampler is separable (slope x from u1 and the
    direction, slope y from u2), so its n^2 normals cost n root solves."""
    n = nodes.size
    out = np.empty((n, n, 3))
    if ggx:
        for a in range(n):
            for b in range(n):
                out[a, b, 0], out[a, b, 1], out[a, b, 2] = ggx_sample_visible_slopes(
                    wx, 0.0, wz, alpha, alpha, 0.5 * nodes[a] + 0.5, 0.5 * nodes[b] + 0.5)
        return out
    # beckmann_sample_visible with w in the xz-plane (cos phi = 1, sin phi = 0)
    sx, sz = alpha * wx, wz
    ln = math.sqrt(sx * sx + sz * sz)
    t = (sx / ln) / max(sz / ln, 1e-300)
    ys = np.empty(n)
    for b in range(n):
        ys[b] = erfinv(2.0 * (0.5 * nodes[b] + 0.5) - 1.0) * alpha
    for a in range(n):
        px = beckmann_slope_x(t, 0.5 * nodes[a] + 0.5) * alpha
        for b in range(n):
            ln = math.sqrt(px * px + ys[b] * ys[b] + 1.0)
            out[a, b, 0], out[a, b, 1], out[a, b, 2] = -px / ln, -ys[b] / ln, 1.0 / ln
    return out


@nb.njit(**JIT)
def rough_coating_tables(ggx, alpha, eta, nodes_t, weights_t, nodes_r, weights_r):
    """Mitsuba's rough-plastic tables, by the same quadrature (Gauss-Legendre over the unit square
    of the visible-normal sampler): transmittance T(mu) = E[(1 - F(wo.m)) G1(wt, m)] at
    mu = max(1e-6, i / 63) (wt the refracted direction), and the internal diffuse reflectance
    2 mean_i(mu_i R(mu_i)) with R(mu) = E[F G1(wr, m)] of the interface seen from inside (1 / eta)."""
    trans = np.zeros(TABLE_RES)
    rsum = 0.0
    for i in range(TABLE_RES):
        mu = max(1e-6, i / (TABLE_RES - 1))
        wx, wz = math.sqrt(1.0 - mu * mu), mu
        ms = coating_normals(ggx, alpha, wx, wz, nodes_t)
        t = 0.0
        for a in range(nodes_t.size):
            for b in range(nodes_t.size):
                mx, my, mz = ms[a, b, 0], ms[a, b, 1], ms[a, b, 2]
                wm = wx * mx + wz * mz
                f, cos_t, eta_it, eta_ti = fresnel_dielectric(wm, eta)
                c = wm * eta_ti + cos_t
                tx, ty, tz = c * mx - eta_ti * wx, c * my, c * mz - eta_ti * wz
                if tz * wz >= 0.0:
                    continue
                t += (1.0 - f) * mf_g1(ggx, tx, ty, tz, mx, my, mz, alpha, alpha) * weights_t[a] * weights_t[b] * 0.25
        trans[i] = t
        ms = coating_normals(ggx, alpha, wx, wz, nodes_r)
        r = 0.0
        for a in range(nodes_r.size):
            for b in range(nodes_r.size):
                mx, my, mz = ms[a, b, 0], ms[a, b, 1], ms[a, b, 2]
                wm = wx * mx + wz * mz
                f = fresnel_dielectric(wm, 1.0 / eta)[0]
                rx, ry, rz = 2.0 * wm * mx - wx, 2.0 * wm * my, 2.0 * wm * mz - wz
                if rz <= 0.0:
                    continue
                r += f * mf_g1(ggx, rx, ry, rz, mx, my, mz, alpha, alpha) * weights_r[a] * weights_r[b] * 0.25
        rsum += r * wz
    return trans, 2.0 * rsum / TABLE_RES


# -- principled (Mitsuba's, its reflection lobes; out of line) ------------------------------------
@nb.njit(inline="always", **JIT)
def schlick_weight(c):
    m = min(max(1.0 - c, 0.0), 1.0)
    return m * m * m * m * m


@nb.njit(**JIT)
def principled_alphas(prm, row):
    """(ax, ay) of the main specular lobe's GGX: roughness^2 stretched by anisotropic (aspect
    sqrt(1 - 0.9 anisotropic)), at least 1e-3 (Mitsuba's calc_dist_params)."""
    r2 = prm[row, 3] * prm[row, 3]
    aspect = math.sqrt(1.0 - 0.9 * prm[row, 7])
    return max(1e-3, r2 / aspect), max(1e-3, r2 * aspect)


@nb.njit(**JIT)
def principled_probs(prm, row):
    """Lobe selection probabilities (diffuse, clearcoat, main specular) of a front-side sample:
    the rates times the lobes' weights (1 - metallic times 1 - spec_trans, clearcoat / 4, 1),
    normalised. The main specular share splits into reflection and transmission by the
    dielectric Fresnel term at the microfacet (:func:`principled_split`)."""
    pd = (1.0 - prm[row, 4]) * (1.0 - prm[row, 16]) * prm[row, 14]
    pc = 0.25 * prm[row, 10] * prm[row, 15] if prm[row, 10] > 0.0 else 0.0
    ps = prm[row, 13]
    tot = pd + pc + ps
    if tot <= 0.0:
        return 0.0, 0.0, 0.0
    return pd / tot, pc / tot, ps / tot


@nb.njit(inline="always", **JIT)
def principled_split(prm, row, front, f):
    """(reflection, transmission) probabilities of the main specular lobe's microfacet sample
    with dielectric Fresnel f: front side, of its share, 1 - t (1 - f) and t (1 - f) with t the
    transmission weight (1 - metallic) spec_trans; from inside, f and 1 - f of everything."""
    t = (1.0 - prm[row, 4]) * prm[row, 16]
    if front:
        return 1.0 - t * (1.0 - f), t * (1.0 - f)
    if t <= 0.0:
        return 0.0, 0.0
    return f, 1.0 - f


@nb.njit(**JIT)
def gtr1_D(mz, a):
    """Burley's GTR1 distribution (clearcoat) at cos theta_m = mz, alpha a; 0 below 1e-20 / mz."""
    a2 = a * a
    d = (a2 - 1.0) / (math.pi * math.log(a2)) / ((a2 - 1.0) * mz * mz + 1.0)
    return d if d * mz > 1e-20 else 0.0


@nb.njit(inline="always", **JIT)
def _clearcoat_g1(vx, vy, vz, hx, hy, hz):
    """Smith G1 of an isotropic GGX of alpha 0.25 (the clearcoat's shadowing, as Mitsuba's)."""
    if (vx * hx + vy * hy + vz * hz) * vz <= 0.0:
        return 0.0
    if vz == 1.0:
        return 1.0
    c2 = vz * vz
    return 2.0 / (1.0 + math.sqrt(1.0 + 0.0625 * (1.0 - c2) / c2))


@nb.njit(**JIT)
def principled_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """(fr, fg, fb, pdf) of the principled BSDF: main specular reflection (GGX, Fresnel mixing
    the dielectric's with metallic and tinted Schlick terms) and transmission (rough dielectric
    of eta, tinted by sqrt(base colour)), diffuse with Burley's retro-reflection and the flatness
    blend, sheen and clearcoat, all as Mitsuba 3.9 evaluates them. Seen from inside (woz < 0)
    only the dielectric's reflection and transmission remain, and only with spec_trans > 0."""
    if woz == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    front = woz > 0.0
    trans_w = (1.0 - prm[row, 4]) * prm[row, 16]
    if not front and trans_w <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    refl = woz * wiz > 0.0
    if not refl and (wiz == 0.0 or trans_w <= 0.0):
        return 0.0, 0.0, 0.0, 0.0
    eta = prm[row, 5]
    ok, hx, hy, hz, c_vh, c_lh, eta_path = generalized_half(wox, woy, woz, wix, wiy, wiz, eta)
    if not ok:
        return 0.0, 0.0, 0.0, 0.0
    sgn = 1.0 if front else -1.0
    br, bg, bb = prm[row, 0], prm[row, 1], prm[row, 2]
    rough, met, tint = prm[row, 3], prm[row, 4], prm[row, 6]
    ax, ay = principled_alphas(prm, row)
    fd = fresnel_dielectric(c_vh, eta)[0]
    d = ggx_D(hx, hy, hz, ax, ay)
    g = smith_g1(wox, woy, woz, hx, hy, hz, ax, ay) * smith_g1(wix, wiy, wiz, hx, hy, hz, ax, ay)
    # visible-normal density of h seen from the view (flipped to the upper side when inside)
    d_vis = d * smith_g1(sgn * wox, sgn * woy, sgn * woz, hx, hy, hz, ax, ay) * abs(c_vh) / abs(woz)
    pd, pc, ps = principled_probs(prm, row)
    if not front:
        pd = pc = 0.0
        ps = 1.0
    p_refl, p_trans = principled_split(prm, row, front, fd)
    if not refl:
        den = c_vh + eta_path * c_lh
        c = abs((1.0 - fd) * d * g * c_vh * c_lh / (woz * den * den)) * trans_w
        pdf = ps * p_trans * d_vis * abs(eta_path * eta_path * c_lh / (den * den))
        return math.sqrt(br) * c, math.sqrt(bg) * c, math.sqrt(bb) * c, pdf
    s = d * g / (4.0 * abs(woz))
    if front:
        lum = 0.212671 * br + 0.715160 * bg + 0.072169 * bb
        tr, tg, tb = (br / lum, bg / lum, bb / lum) if lum > 0.0 else (1.0, 1.0, 1.0)
        w = schlick_weight(c_vh)
        r0 = ((eta - 1.0) / (eta + 1.0)) ** 2
        kd = (1.0 - met) * (1.0 - tint) * fd
        kt = (1.0 - met) * tint
        fr = (kd + met * (br + (1.0 - br) * w) + kt * (tr * r0 + (1.0 - tr * r0) * w)) * s
        fg = (kd + met * (bg + (1.0 - bg) * w) + kt * (tg * r0 + (1.0 - tg * r0) * w)) * s
        fb = (kd + met * (bb + (1.0 - bb) * w) + kt * (tb * r0 + (1.0 - tb * r0) * w)) * s
    else:  # from inside: the dielectric's reflection alone
        fr = fg = fb = trans_w * fd * s
    pdf = ps * p_refl * d_vis / (4.0 * abs(c_lh))
    if not front:
        return fr, fg, fb, pdf
    brdf = (1.0 - met) * (1.0 - prm[row, 16])
    if brdf > 0.0:
        f_o, f_i = schlick_weight(wiz), schlick_weight(woz)
        rr = 2.0 * rough * c_lh * c_lh
        lobe = (1.0 - 0.5 * f_i) * (1.0 - 0.5 * f_o) + rr * (f_o + f_i + f_o * f_i * (rr - 1.0))
        flat = prm[row, 12]
        if flat > 0.0:
            fss = (1.0 + (0.5 * rr - 1.0) * f_o) * (1.0 + (0.5 * rr - 1.0) * f_i)
            lobe = (1.0 - flat) * lobe + flat * 1.25 * (fss * (1.0 / (wiz + woz) - 0.5) + 0.5)
        c = brdf * wiz * INV_PI * lobe
        fr, fg, fb = fr + br * c, fg + bg * c, fb + bb * c
        sheen = prm[row, 8]
        if sheen > 0.0:
            st = prm[row, 9]
            c = sheen * (1.0 - met) * schlick_weight(abs(c_lh)) * wiz
            fr, fg, fb = fr + c * (1.0 - st + st * tr), fg + c * (1.0 - st + st * tg), fb + c * (1.0 - st + st * tb)
    pdf += pd * wiz * INV_PI
    cc = prm[row, 10]
    if cc > 0.0:
        a = 0.1 + (0.001 - 0.1) * prm[row, 11]
        dc = gtr1_D(hz, a)
        fcc = 0.04 + 0.96 * schlick_weight(c_vh)
        c = cc * 0.25 * fcc * dc * _clearcoat_g1(wox, woy, woz, hx, hy, hz) * _clearcoat_g1(wix, wiy, wiz, hx, hy, hz)
        c *= wiz
        fr, fg, fb = fr + c, fg + c, fb + c
        pdf += pc * hz * dc / (4.0 * c_lh)
    return fr, fg, fb, pdf


@nb.njit(**JIT)
def principled_sample(prm, row, wox, woy, woz, u_lobe, u1, u2):
    """A lobe picked by u_lobe (:func:`principled_probs`, then :func:`principled_split`), then
    cosine-weighted (diffuse), GTR1 normals (clearcoat) or GGX visible normals (main specular,
    reflected or refracted); the weight is the whole BSDF's eval over its pdf (bsdf_sample's
    tuple)."""
    front = woz > 0.0
    if woz == 0.0 or (not front and (1.0 - prm[row, 4]) * prm[row, 16] <= 0.0):
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    pd, pc, ps = principled_probs(prm, row)
    if not front:
        pd = pc = 0.0
        ps = 1.0
    eta_out = 1.0
    refracted = False
    if u_lobe < pd:
        wix, wiy, wiz = square_to_cosine_hemisphere(u1, u2)
    elif u_lobe < pd + pc:
        a2 = (0.1 + (0.001 - 0.1) * prm[row, 11]) ** 2
        c2 = (math.exp((1.0 - u2) * math.log(a2)) - 1.0) / (a2 - 1.0)
        st, ct = math.sqrt(max(0.0, 1.0 - c2)), math.sqrt(max(0.0, c2))
        phi = 2.0 * math.pi * u1
        mx, my, mz = math.cos(phi) * st, math.sin(phi) * st, ct
        woh = wox * mx + woy * my + woz * mz
        if woh <= 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
        wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
    else:
        ax, ay = principled_alphas(prm, row)
        sgn = 1.0 if front else -1.0
        mx, my, mz = sample_visible(sgn * wox, sgn * woy, sgn * woz, ax, ay, u1, u2)
        woh = wox * mx + woy * my + woz * mz
        if woh * sgn <= 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
        f, cos_t, eta_it, eta_ti = fresnel_dielectric(woh, prm[row, 5])
        p_refl, p_trans = principled_split(prm, row, front, f)
        if (u_lobe - pd - pc) < ps * p_refl:
            wix, wiy, wiz = 2.0 * woh * mx - wox, 2.0 * woh * my - woy, 2.0 * woh * mz - woz
        else:
            c = woh * eta_ti + cos_t
            wix, wiy, wiz = mx * c - wox * eta_ti, my * c - woy * eta_ti, mz * c - woz * eta_ti
            eta_out = eta_it
            refracted = True
    if (wiz * woz > 0.0) == refracted or wiz == 0.0:
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
    fr, fg, fb, pdf = principled_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if pdf <= 0.0:
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
    return wix, wiy, wiz, fr / pdf, fg / pdf, fb / pdf, pdf, False, eta_out


# -- principledthin (Mitsuba's thin sheet; out of line) --------------------------------------------
@nb.njit(**JIT)
def _thin_alphas(prm, row, rough):
    """GGX (ax, ay) of a principledthin lobe of roughness ``rough`` (Mitsuba's calc_dist_params)."""
    r2 = rough * rough
    aspect = math.sqrt(1.0 - 0.9 * prm[row, 4])
    return max(1e-3, r2 / aspect), max(1e-3, r2 * aspect)


@nb.njit(**JIT)
def principledthin_probs(prm, row):
    """Lobe probabilities (specular reflection, specular transmission, diffuse reflection,
    diffuse transmission) of a principledthin sample: the rates times spec_trans / 2, spec_trans
    / 2, (1 - spec_trans)(1 - d) and (1 - spec_trans) d with d = diff_trans / 2, normalised."""
    st, dt = prm[row, 10], 0.5 * prm[row, 11]
    a = st * prm[row, 12] * 0.5
    b = st * prm[row, 13] * 0.5
    c = prm[row, 14] * (1.0 - st) * (1.0 - dt)
    d = prm[row, 15] * (1.0 - st) * dt
    tot = a + b + c + d
    if not tot > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return a / tot, b / tot, c / tot, d / tot


@nb.njit(inline="always", **JIT)
def _thin_schlick(r0, c, eta):
    """Mitsuba's calc_schlick: R0 + (1 - R0) w with w the Schlick weight of cos theta (of the
    refracted cos theta when the sheet's eta < 1)."""
    if eta > 1.0:
        return r0 + (1.0 - r0) * schlick_weight(abs(c))
    ct2 = 1.0 - (1.0 - c * c) / (eta * eta)  # 0 past the critical angle (Mitsuba's safe_sqrt)
    return r0 + (1.0 - r0) * schlick_weight(math.sqrt(max(ct2, 0.0)))


@nb.njit(**JIT)
def principledthin_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """(fr, fg, fb, pdf) of Mitsuba 3.9's principledthin: both sides alike (the view turned to
    the front), GGX specular reflection and a thin specular transmission (the reflected direction
    mirrored through the sheet, its roughness scaled by 0.65 eta - 0.35), both weighted by
    spec_trans; diffuse reflection with retro-reflection, the flatness blend and sheen; Lambertian
    diffuse transmission (diff_trans)."""
    if woz == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    sg = 1.0 if woz > 0.0 else -1.0
    vx, vy, vz = sg * wox, sg * woy, sg * woz
    lx, ly, lz = sg * wix, sg * wiy, sg * wiz
    refl, refr = lz > 0.0, lz < 0.0
    hx, hy, hz = vx + lx, vy + ly, vz + abs(lz)
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    if not hn > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    hx, hy, hz = hx / hn, hy / hn, hz / hn
    vh = vx * hx + vy * hy + vz * hz
    lh = lx * hx + ly * hy + lz * hz
    compat_r = vh > 0.0 and lh > 0.0
    compat_t = vh > 0.0 and lh < 0.0
    br, bg, bb = prm[row, 0], prm[row, 1], prm[row, 2]
    rough, eta, st, dt = prm[row, 3], prm[row, 5], prm[row, 10], 0.5 * prm[row, 11]
    fr = fg = fb = 0.0
    pr, pt, pdr, pdt = principledthin_probs(prm, row)
    pdf = 0.0
    ax, ay = _thin_alphas(prm, row, rough)
    tx, ty = _thin_alphas(prm, row, (0.65 * eta - 0.35) * rough)
    fd = fresnel_dielectric(vh, eta)[0]
    lum = 0.212671 * br + 0.715160 * bg + 0.072169 * bb
    cr, cg, cb = (br / lum, bg / lum, bb / lum) if lum > 0.0 else (1.0, 1.0, 1.0)
    if st > 0.0 and refl and compat_r:
        d = ggx_D(hx, hy, hz, ax, ay)
        g = smith_g1(vx, vy, vz, hx, hy, hz, ax, ay) * smith_g1(lx, ly, lz, hx, hy, hz, ax, ay)
        tint = prm[row, 6]
        r0 = ((eta - 1.0) / (eta + 1.0)) ** 2
        k = st * d * g / (4.0 * vz)
        fr += k * ((1.0 - tint) * fd + tint * _thin_schlick(cr * r0, vh, eta))
        fg += k * ((1.0 - tint) * fd + tint * _thin_schlick(cg * r0, vh, eta))
        fb += k * ((1.0 - tint) * fd + tint * _thin_schlick(cb * r0, vh, eta))
    if st > 0.0 and refr and compat_t:
        d = ggx_D(hx, hy, hz, tx, ty)
        g = smith_g1(vx, vy, vz, hx, hy, hz, tx, ty) * smith_g1(lx, ly, lz, hx, hy, hz, tx, ty)
        k = st * (1.0 - fd) * d * g / (4.0 * vz)
        fr, fg, fb = fr + k * br, fg + k * bg, fb + k * bb
    if refl and st < 1.0 and dt < 1.0:
        f_o, f_i = schlick_weight(abs(lz)), schlick_weight(vz)
        cd = hx * lx + hy * ly + hz * lz
        rr = 2.0 * rough * cd * cd
        lobe = (1.0 - 0.5 * f_i) * (1.0 - 0.5 * f_o) + rr * (f_o + f_i + f_o * f_i * (rr - 1.0))
        flat = prm[row, 9]
        if flat > 0.0:
            fss = (1.0 + (0.5 * rr - 1.0) * f_o) * (1.0 + (0.5 * rr - 1.0) * f_i)
            lobe = (1.0 - flat) * lobe + flat * 1.25 * (fss * (1.0 / (abs(lz) + vz) - 0.5) + 0.5)
        k = (1.0 - st) * lz * INV_PI * (1.0 - dt) * lobe
        fr, fg, fb = fr + k * br, fg + k * bg, fb + k * bb
        sheen = prm[row, 7]
        if sheen > 0.0:
            s_t = prm[row, 8]
            k = sheen * (1.0 - st) * schlick_weight(abs(cd)) * (1.0 - dt) * abs(lz)
            fr += k * (1.0 - s_t + s_t * cr)
            fg += k * (1.0 - s_t + s_t * cg)
            fb += k * (1.0 - s_t + s_t * cb)
    if refr and st < 1.0 and dt > 0.0:
        k = (1.0 - st) * dt * INV_PI * abs(lz)
        fr, fg, fb = fr + k * br, fg + k * bg, fb + k * bb
    # pdf: the specular lobes through their shared half-vector (|d h / d l| = 1 / (4 |l_r . h|))
    lrh = lx * hx + ly * hy + abs(lz) * hz
    jac = abs(1.0 / (4.0 * lrh)) if lrh != 0.0 else 0.0
    if compat_r and refl and pr > 0.0:
        pdf += pr * pdf_visible(vx, vy, vz, hx, hy, hz, ax, ay) * jac
    if compat_t and refr and pt > 0.0:
        pdf += pt * pdf_visible(vx, vy, vz, hx, hy, hz, tx, ty) * jac
    if refl:
        pdf += pdr * lz * INV_PI
    if refr:
        pdf += pdt * (-lz) * INV_PI
    return fr, fg, fb, pdf


@nb.njit(**JIT)
def principledthin_sample(prm, row, wox, woy, woz, u_lobe, u1, u2):
    """A lobe picked by u_lobe (:func:`principledthin_probs`): GGX visible normals reflected
    (specular reflection) or reflected and mirrored through the sheet (specular transmission),
    or cosine-weighted on either side; the weight is the whole BSDF's eval over its pdf."""
    if woz == 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    sg = 1.0 if woz > 0.0 else -1.0
    vx, vy, vz = sg * wox, sg * woy, sg * woz
    pr, pt, pdr, pdt = principledthin_probs(prm, row)
    if u_lobe < pr + pt:
        rough = prm[row, 3] if u_lobe < pr else (0.65 * prm[row, 5] - 0.35) * prm[row, 3]
        ax, ay = _thin_alphas(prm, row, rough)
        mx, my, mz = sample_visible(vx, vy, vz, ax, ay, u1, u2)
        vm = vx * mx + vy * my + vz * mz
        lx, ly, lz = 2.0 * vm * mx - vx, 2.0 * vm * my - vy, 2.0 * vm * mz - vz
        lm = lx * mx + ly * my + lz * mz
        if u_lobe >= pr:
            lz = -lz
            lm = lx * mx + ly * my + lz * mz
            if not (vm > 0.0 and -lm > 0.0 and lz < 0.0):
                return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
        elif not (vm > 0.0 and lm > 0.0 and lz > 0.0):
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, False, 1.0
    else:
        lx, ly, lz = square_to_cosine_hemisphere(u1, u2)
        if u_lobe >= pr + pt + pdr:
            lx, ly, lz = -lx, -ly, -lz
    wix, wiy, wiz = sg * lx, sg * ly, sg * lz
    fr, fg, fb, pdf = principledthin_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if not pdf > 0.0:
        return wix, wiy, wiz, 0.0, 0.0, 0.0, 0.0, False, 1.0
    return wix, wiy, wiz, fr / pdf, fg / pdf, fb / pdf, pdf, False, 1.0


# -- sample -----------------------------------------------------------------------------------
# Inlined into the shading loops, and given the whole parameter table ``prm`` (n_materials, NPARAM)
# with the material's ``row``: a row view would have its reference count updated (atomically, on a
# cache line both worker threads share) on every ray.
@nb.njit(inline="always", **JIT)
def bsdf_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2):
    """Returns (wix, wiy, wiz, wr, wg, wb, pdf, delta, eta); weight 0 marks a failed sample. A
    masked material (MASKED in code) passes the path straight through (a delta event of weight
    1) with probability 1 - opacity, else samples its BSDF with the pdf times the opacity; a
    perturbed one (PERTURBED) samples its BSDF in the perturbed frame."""
    if code >= MASKED:
        if code & MASKED:
            a = prm[row, MASK_SLOT]
            if u_lobe >= a:
                return -wox, -woy, -woz, 1.0, 1.0, 1.0, 1.0, True, 1.0
            c = code - MASKED
            if c >= PERTURBED:
                r = perturbed_sample(c - PERTURBED, prm, row, wox, woy, woz, u_lobe / a, u1, u2)
            else:
                r = _any_sample(c, prm, row, wox, woy, woz, u_lobe / a, u1, u2)
            return r[0], r[1], r[2], r[3], r[4], r[5], r[6] if r[7] else r[6] * a, r[7], r[8]
        return perturbed_sample(code - PERTURBED, prm, row, wox, woy, woz, u_lobe, u1, u2)
    return _any_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2)


@nb.njit(**JIT)  # not inlined: numba's parfor analysis rejects it inside the shading loops
def perturbed_frame(prm, row, wox, woy, woz):
    """The perturbed shading frame (s, t, n) of a PERTURBED material's row, in the local frame of
    the unperturbed one, for local wo (see the module's docstring)."""
    nx, ny, nz = prm[row, PN_SLOT], prm[row, PN_SLOT + 1], prm[row, PN_SLOT + 2]
    if int(prm[row, PFLAG_SLOT]) & PFLAG_FLIP and woz * (wox * nx + woy * ny + woz * nz) <= 0.0:
        nx, ny = -nx, -ny
    ln = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not ln > 0.0:
        nx, ny, nz, ln = 0.0, 0.0, 1.0, 1.0
    nx, ny, nz = nx / ln, ny / ln, nz / ln
    # The tangent hint (PTAN_SLOT..+3; (1, 0, 0): the unperturbed s) made orthogonal to n.
    hx, hy, hz = prm[row, PTAN_SLOT], prm[row, PTAN_SLOT + 1], prm[row, PTAN_SLOT + 2]
    d = nx * hx + ny * hy + nz * hz
    sx, sy, sz = hx - nx * d, hy - ny * d, hz - nz * d
    ls = math.sqrt(sx * sx + sy * sy + sz * sz)
    if not ls > 1e-12:  # the hint along n (or zero): the unperturbed s, else t, made orthogonal to n
        sx, sy, sz = 1.0 - nx * nx, -nx * ny, -nx * nz
        ls = math.sqrt(sx * sx + sy * sy + sz * sz)
        if not ls > 1e-12:
            sx, sy, sz = -ny * nx, 1.0 - ny * ny, -ny * nz
            ls = math.sqrt(sx * sx + sy * sy + sz * sz)
    sx, sy, sz = sx / ls, sy / ls, sz / ls
    return (sx, sy, sz), (ny * sz - nz * sy, nz * sx - nx * sz, nx * sy - ny * sx), (nx, ny, nz)


@nb.njit(inline="always", **JIT)
def terminator_shadowing(nz, wz):
    """Conty Estevez et al.'s (2019) shadowing of direction w (cos theta wz) on a surface whose
    normal is tilted by cos theta nz from the unperturbed one (Mitsuba's bump / normal maps)."""
    n2 = nz * nz
    if wz == 0.0:
        return 0.0
    a2 = min(0.125 * (1.0 - n2) / n2, 1.0) if n2 > 0.0 else 1.0
    w2 = wz * wz
    return 2.0 / (1.0 + math.sqrt(1.0 + a2 * max(1.0 - w2, 0.0) / w2))


@nb.njit(**JIT)
def perturbed_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2):
    """:func:`bsdf_sample` of an unmasked BSDF under a bump or normal map: sampled in the
    perturbed frame, the direction brought back and kept only where it lies on the same side of
    both frames."""
    s, t, n = perturbed_frame(prm, row, wox, woy, woz)
    px = wox * s[0] + woy * s[1] + woz * s[2]
    py = wox * t[0] + woy * t[1] + woz * t[2]
    pz = wox * n[0] + woy * n[1] + woz * n[2]
    r = _any_sample(code, prm, row, px, py, pz, u_lobe, u1, u2)
    if r[3] == 0.0 and r[4] == 0.0 and r[5] == 0.0:
        return r
    wx = r[0] * s[0] + r[1] * t[0] + r[2] * n[0]
    wy = r[0] * s[1] + r[1] * t[1] + r[2] * n[1]
    wz = r[0] * s[2] + r[1] * t[2] + r[2] * n[2]
    if not r[2] * wz > 0.0:
        return wx, wy, wz, 0.0, 0.0, 0.0, 0.0, r[7], r[8]
    g = terminator_shadowing(n[2], wz) if int(prm[row, PFLAG_SLOT]) & PFLAG_SHADOW else 1.0
    return wx, wy, wz, r[3] * g, r[4] * g, r[5] * g, r[6], r[7], r[8]


@nb.njit(inline="always", **JIT)
def _any_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2):
    """:func:`bsdf_sample` of an unmasked BSDF, a blend included."""
    if code == BLEND:
        return blend_sample(prm, row, wox, woy, woz, u_lobe, u1, u2)
    return _bsdf_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2)


@nb.njit(inline="always", **JIT)
def blend_pick(prm, row, u_lobe):
    """The nested BSDF a blend's lobe number u_lobe picks (the second when u_lobe < weight, as
    Mitsuba's) and u_lobe rescaled to it: (code, row, u)."""
    w = min(max(prm[row, 0], 0.0), 1.0)  # a texture's value, clamped as Mitsuba's
    if u_lobe < w:
        return int(prm[row, 3]), int(prm[row, 4]), u_lobe / w
    return int(prm[row, 1]), int(prm[row, 2]), (u_lobe - w) / (1.0 - w)


@nb.njit(**JIT)
def blend_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz):
    """(fr, fg, fb, pdf) of a blend: its nested BSDFs' mixed by the weight."""
    w = min(max(prm[row, 0], 0.0), 1.0)
    a = _bsdf_eval_pdf(int(prm[row, 1]), prm, int(prm[row, 2]), wox, woy, woz, wix, wiy, wiz)
    b = _bsdf_eval_pdf(int(prm[row, 3]), prm, int(prm[row, 4]), wox, woy, woz, wix, wiy, wiz)
    v = 1.0 - w
    return v * a[0] + w * b[0], v * a[1] + w * b[1], v * a[2] + w * b[2], v * a[3] + w * b[3]


@nb.njit(**JIT)
def blend_sample(prm, row, wox, woy, woz, u_lobe, u1, u2):
    """A blend's sample: the picked BSDF's direction; a delta lobe keeps its weight (the blend's
    delta part is the picked BSDF's times its probability), a non-delta one gets the blend's
    whole eval over its whole pdf (unlike Mitsuba, which returns the picked BSDF's own weight and
    pdf: with MIS against light sampling that is biased where the nested pdfs differ)."""
    c, r, u = blend_pick(prm, row, u_lobe)
    s = _bsdf_sample(c, prm, r, wox, woy, woz, u, u1, u2)
    if s[7] or s[6] <= 0.0 or (s[3] == 0.0 and s[4] == 0.0 and s[5] == 0.0):
        return s
    fr, fg, fb, pdf = blend_eval_pdf(prm, row, wox, woy, woz, s[0], s[1], s[2])
    if pdf <= 0.0:
        return s[0], s[1], s[2], 0.0, 0.0, 0.0, 0.0, False, 1.0
    return s[0], s[1], s[2], fr / pdf, fg / pdf, fb / pdf, pdf, False, s[8]


@nb.njit(inline="always", **JIT)
def _bsdf_sample(code, prm, row, wox, woy, woz, u_lobe, u1, u2):
    """:func:`bsdf_sample` of an unmasked BSDF."""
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
        return roughconductor_sample(prm, row, wox, woy, woz, u1, u2)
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
        return roughdielectric_sample(prm, row, wox, woy, woz, u_lobe, u1, u2)
    if code == THINDIELECTRIC:
        if woz == 0.0:
            return 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, True, 1.0
        r = fresnel_dielectric(abs(woz), prm[row, 0])[0]
        if r < 1.0:  # r + t r t + t r r r t + ... with t = 1 - r
            r += (1.0 - r) * (1.0 - r) * r / (1.0 - r * r)
        if u_lobe <= r:
            return -wox, -woy, woz, prm[row, 1], prm[row, 2], prm[row, 3], 1.0, True, 1.0
        return -wox, -woy, -woz, prm[row, 4], prm[row, 5], prm[row, 6], 1.0, True, 1.0
    if code == PLASTIC:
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
    if code == PRINCIPLED:
        return principled_sample(prm, row, wox, woy, woz, u_lobe, u1, u2)
    if code == PRINCIPLEDTHIN:
        return principledthin_sample(prm, row, wox, woy, woz, u_lobe, u1, u2)
    # ROUGHPLASTIC
    return roughplastic_sample(prm, row, wox, woy, woz, u_lobe, u1, u2)


# -- eval + pdf -------------------------------------------------------------------------------
@nb.njit(inline="always", **JIT)
def bsdf_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz):
    """Non-delta part: returns (fr, fg, fb, pdf) with f including |cos theta_i| (a masked
    material's, times its opacity; a perturbed one's, in its perturbed frame)."""
    if code >= MASKED:
        if code & MASKED:
            a = prm[row, MASK_SLOT]
            c = code - MASKED
            if c >= PERTURBED:
                fr, fg, fb, pdf = perturbed_eval_pdf(c - PERTURBED, prm, row, wox, woy, woz, wix, wiy, wiz)
            else:
                fr, fg, fb, pdf = _any_eval_pdf(c, prm, row, wox, woy, woz, wix, wiy, wiz)
            return fr * a, fg * a, fb * a, pdf * a
        return perturbed_eval_pdf(code - PERTURBED, prm, row, wox, woy, woz, wix, wiy, wiz)
    return _any_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz)


@nb.njit(**JIT)
def perturbed_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz):
    """:func:`bsdf_eval_pdf` of an unmasked BSDF under a bump or normal map."""
    s, t, n = perturbed_frame(prm, row, wox, woy, woz)
    qz = wix * n[0] + wiy * n[1] + wiz * n[2]
    if not wiz * qz > 0.0:
        return 0.0, 0.0, 0.0, 0.0
    fr, fg, fb, pdf = _any_eval_pdf(code, prm, row, wox * s[0] + woy * s[1] + woz * s[2],
                                    wox * t[0] + woy * t[1] + woz * t[2], wox * n[0] + woy * n[1] + woz * n[2],
                                    wix * s[0] + wiy * s[1] + wiz * s[2], wix * t[0] + wiy * t[1] + wiz * t[2], qz)
    if int(prm[row, PFLAG_SLOT]) & PFLAG_SHADOW:
        g = terminator_shadowing(n[2], wiz)
        fr, fg, fb = fr * g, fg * g, fb * g
    return fr, fg, fb, pdf


@nb.njit(inline="always", **JIT)
def _any_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz):
    """:func:`bsdf_eval_pdf` of an unmasked BSDF, a blend included."""
    if code == BLEND:
        return blend_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    return _bsdf_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz)


@nb.njit(inline="always", **JIT)
def _bsdf_eval_pdf(code, prm, row, wox, woy, woz, wix, wiy, wiz):
    """:func:`bsdf_eval_pdf` of an unmasked BSDF."""
    if code == DIFFUSE:
        if woz <= 0.0 or wiz <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        c = wiz * INV_PI
        return prm[row, 0] * c, prm[row, 1] * c, prm[row, 2] * c, c
    if code == CONDUCTOR or code == DIELECTRIC or code == THINDIELECTRIC:
        return 0.0, 0.0, 0.0, 0.0
    if code == ROUGHCONDUCTOR:
        return roughconductor_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if code == ROUGHDIELECTRIC:
        return roughdielectric_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if code == PLASTIC:  # the diffuse lobe only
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
    if code == PRINCIPLED:
        return principled_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    if code == PRINCIPLEDTHIN:
        return principledthin_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)
    # ROUGHPLASTIC
    return roughplastic_eval_pdf(prm, row, wox, woy, woz, wix, wiy, wiz)


@nb.njit(inline="always", **JIT)
def sampled_lobe(code, prm, row, wox, woy, woz, wix, wiy, wiz, u_lobe, delta, ok):
    """The lobe (LOBE_*) that :func:`bsdf_sample` picked for local wo, wi with lobe number
    ``u_lobe``; ``ok``: the sample has a non-zero weight. Reflection or transmission is the side
    of wi; of roughplastic's two non-delta lobes, the specular one is picked when u_lobe < its
    probability (as in :func:`roughplastic_sample`)."""
    if not ok:
        return LOBE_NONE
    refl = wiz * woz > 0.0
    if delta:  # a mask's null interaction included
        return LOBE_DELTA_R if refl else LOBE_DELTA_T
    if code >= MASKED and code & MASKED:
        code -= MASKED
        u_lobe = u_lobe / prm[row, MASK_SLOT]
    if code >= PERTURBED:  # the nested BSDF saw wo in the perturbed frame
        code -= PERTURBED
        _, _, pn = perturbed_frame(prm, row, wox, woy, woz)
        pnx, pny, pnz = pn
        woz = wox * pnx + woy * pny + woz * pnz
        wiz = wix * pnx + wiy * pny + wiz * pnz
        refl = wiz * woz > 0.0
    if code == BLEND:
        code, row, u_lobe = blend_pick(prm, row, u_lobe)
    if code == ROUGHCONDUCTOR:
        return LOBE_GLOSSY_R
    if code == ROUGHDIELECTRIC:
        return LOBE_GLOSSY_R if refl else LOBE_GLOSSY_T
    if code == ROUGHPLASTIC:
        if u_lobe < roughplastic_specular_prob(prm, row, coating_transmittance(prm, row, woz)):
            return LOBE_GLOSSY_R
        return LOBE_DIFFUSE
    if code == PRINCIPLED:
        if not refl:
            return LOBE_GLOSSY_T
        return LOBE_DIFFUSE if woz > 0.0 and u_lobe < principled_probs(prm, row)[0] else LOBE_GLOSSY_R
    if code == PRINCIPLEDTHIN:
        pr, pt, _, _ = principledthin_probs(prm, row)
        return LOBE_GLOSSY_R if u_lobe < pr else LOBE_GLOSSY_T if u_lobe < pr + pt else LOBE_DIFFUSE
    return LOBE_DIFFUSE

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
