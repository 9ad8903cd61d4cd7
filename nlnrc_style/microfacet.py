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
    """Cosine-weighted hemispherical average of the Fresnel reflectance (midpoint quadrature).

    Used by the plastic model's internal-reflection term; ``eta`` is the relative IOR."""
    n = 4096
    mu = (np.arange(n) + 0.5) / n
    return float(np.sum(fresnel_dielectric_reflectance(mu, eta) * 2.0 * mu) / n)
