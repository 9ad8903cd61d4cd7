"""``conductor`` (smooth) and ``roughconductor`` (Beckmann or GGX microfacets, Walter et al. 2007)
with exact Fresnel.

Named metals carry RGB ``eta`` / ``k`` read off Mitsuba 3.9 ``scalar_rgb`` (its spectral data
reduced to RGB); ``none`` is the ideal mirror (eta 0, k 1), Mitsuba's default.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..kernels import bsdf_kernels as K
from ..scene.params import ParamSpec
from .base import BSDFKind, _row, microfacet_params, resolve_alpha

# RGB complex IOR of named metals (eta, k), as Mitsuba 3 scalar_rgb uses them.
METALS = {
    "none": ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),
    "Al": ((1.6575009, 0.8804047, 0.52124447), (9.223811, 6.269502, 4.837004)),
    "Cu": ((0.20100547, 0.9237495, 1.1022154), (3.9132621, 2.4530451, 2.1420898)),
    "Au": ((0.14303598, 0.37530708, 1.4420453), (3.982997, 2.3855565, 1.6033592)),
    "Ag": ((0.1552762, 0.116727956, 0.13838764), (4.8283544, 3.1222224, 2.1469011)),
    "Cr": ((4.3696675, 2.9165053, 1.6549046), (5.206547, 4.231306, 3.7546988)),
}

_COMMON = {
    "material": ParamSpec("str", None, choices=tuple(METALS), doc="named metal"),
    "eta": ParamSpec("rgb", None, lo=0.0, doc="real part of the IOR"),
    "k": ParamSpec("rgb", None, lo=0.0, doc="imaginary part of the IOR"),
    "specular_reflectance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=1.0),
}


def _resolve_ior(values, key):
    has_eta = "eta" in values or "k" in values
    if has_eta and "material" in values:
        raise ConfigError("give either 'material' or 'eta'/'k', not both", key)
    if has_eta:
        if "eta" not in values or "k" not in values:
            raise ConfigError("'eta' and 'k' must be given together", key)
        return np.asarray(values["eta"]), np.asarray(values["k"])
    eta, k = METALS[values.get("material", "none")]
    return np.array(eta), np.array(k)


def _normal_reflectance(eta, k, spec):
    return spec * ((eta - 1) ** 2 + k**2) / ((eta + 1) ** 2 + k**2)


class Conductor(BSDFKind):
    name = "conductor"
    code = K.CONDUCTOR
    params = dict(_COMMON)
    has_smooth = False
    textured = {"specular_reflectance": ((6, 3),)}

    @classmethod
    def resolve(cls, values, key):
        eta, k = _resolve_ior(values, key)
        spec = np.asarray(values["specular_reflectance"])
        return {"eta": eta, "k": k, "spec": spec, "albedo_aov": _normal_reflectance(eta, k, spec)}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["k"], row["spec"])

    @classmethod
    def roughness_of(cls, row):
        return 0.0


class RoughConductor(BSDFKind):
    name = "roughconductor"
    code = K.ROUGHCONDUCTOR
    params = dict(_COMMON) | {
        **microfacet_params(),
    }
    textured = {"specular_reflectance": ((6, 3),), "alpha": ((9, 1), (10, 1)), "alpha_u": ((9, 1),),
                "alpha_v": ((10, 1),)}

    @classmethod
    def resolve(cls, values, key):
        eta, k = _resolve_ior(values, key)
        spec = np.asarray(values["specular_reflectance"])
        au, av = resolve_alpha(values, key)
        return {"eta": eta, "k": k, "spec": spec, "au": np.float64(au), "av": np.float64(av),
                "ggx": np.float64(values["distribution"] == "ggx"),
                "albedo_aov": _normal_reflectance(eta, k, spec)}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["k"], row["spec"], row["au"], row["av"], row["ggx"])

    @classmethod
    def roughness_of(cls, row):
        return min(float(np.sqrt(row["au"] * row["av"])), 1.0)
