"""Numpy-side helpers of the microfacet / Fresnel models (the per-ray versions live in
:mod:`.kernels.bsdf_kernels`)."""

from __future__ import annotations

import numpy as np


def fresnel_dielectric_reflectance(cos_i: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarised Fresnel reflectance for cos_i in [0, 1] entering a medium of relative IOR eta."""
    ci = np.asarray(cos_i, dtype=np.float64)
    ct2 = 1.0 - (1.0 - ci * ci) / (eta * eta)
    ct = np.sqrt(np.maximum(ct2, 0.0))
    a_s = (ci - eta * ct) / (ci + eta * ct)
    a_p = (eta * ci - ct) / (eta * ci + ct)
    return np.where(ct2 <= 0.0, 1.0, 0.5 * (a_s * a_s + a_p * a_p))


def fresnel_diffuse_reflectance(eta: float) -> float:
    """Cosine-weighted hemispherical average of the Fresnel reflectance at relative IOR ``eta``
    (midpoint quadrature, 4096 cosines); used by the smooth plastic's internal-reflection term.

    Mitsuba 3 evaluates polynomial fits instead (:func:`fresnel_diffuse_reflectance_mitsuba`),
    0.05 % off at eta 1 / 1.5: there a plastic of white diffuse reflectance reflects 1.0011 of
    the light it receives (tests/test_bsdfs.py's white furnace), so ours keeps the integral and
    its eval is Mitsuba's times (1 - fit) / (1 - integral), 0.9988 at eta 1.5 (tested)."""
    n = 4096
    mu = (np.arange(n) + 0.5) / n
    return float(np.sum(fresnel_dielectric_reflectance(mu, eta) * 2.0 * mu) / n)


def fresnel_diffuse_reflectance_mitsuba(eta: float) -> float:
    """Mitsuba 3's fits of the same average (d'Eon and Irving's for eta < 1, Egan and Hilgeman's
    otherwise), for comparing with Mitsuba."""
    eta = float(eta)
    if eta < 1.0:
        return -1.4399 * eta * eta + 0.7099 * eta + 0.6681 + 0.0636 / eta
    x = 1.0 / eta
    return 0.919317 + x * (-3.4793 + x * (6.75335 + x * (-7.80989 + x * (4.98554 - 1.36881 * x))))
