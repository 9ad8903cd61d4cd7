"""``dielectric`` (smooth), ``roughdielectric`` (Beckmann or GGX, Walter et al. 2007) and
``thindielectric`` (a thin sheet, e.g. a window pane), Mitsuba's models.

The relative index is ``eta = int_ior / ext_ior``; the interior is on the side opposite the
shading normal. Radiance crossing the interface is scaled by ``1 / eta_it**2``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..kernels import bsdf_kernels as K
from ..scene.params import ParamSpec
from .base import BSDFKind, _row, microfacet_params, resolve_alpha

_IOR = {
    "int_ior": ParamSpec("ior", 1.5046, lo=1.0, hi=10.0, doc="interior IOR (float or name); bk7"),
    "ext_ior": ParamSpec("ior", 1.000277, lo=1.0, hi=10.0, doc="exterior IOR; air"),
    "specular_reflectance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=1.0),
    "specular_transmittance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=1.0),
}


def _eta(values, key):
    eta = values["int_ior"] / values["ext_ior"]
    if eta == 1.0:
        raise ConfigError("int_ior equals ext_ior: the interface is invisible (use a null BSDF)", key)
    return np.float64(eta)


class Dielectric(BSDFKind):
    name = "dielectric"
    code = K.DIELECTRIC
    params = dict(_IOR)
    has_smooth = False
    textured = {"specular_reflectance": ((1, 3),), "specular_transmittance": ((4, 3),)}

    @classmethod
    def resolve(cls, values, key):
        return {"eta": _eta(values, key), "refl": np.asarray(values["specular_reflectance"]),
                "trans": np.asarray(values["specular_transmittance"]),
                "albedo_aov": np.asarray(values["specular_transmittance"])}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["refl"], row["trans"])

    @classmethod
    def roughness_of(cls, row):
        return 0.0


class RoughDielectric(BSDFKind):
    name = "roughdielectric"
    code = K.ROUGHDIELECTRIC
    params = dict(_IOR) | {
        **microfacet_params(),
    }
    textured = {"specular_reflectance": ((1, 3),), "specular_transmittance": ((4, 3),), "alpha": ((7, 1), (8, 1)),
                "alpha_u": ((7, 1),), "alpha_v": ((8, 1),)}

    @classmethod
    def resolve(cls, values, key):
        au, av = resolve_alpha(values, key)
        return {"eta": _eta(values, key), "refl": np.asarray(values["specular_reflectance"]),
                "trans": np.asarray(values["specular_transmittance"]),
                "au": np.float64(au), "av": np.float64(av),
                "ggx": np.float64(values["distribution"] == "ggx"),
                "albedo_aov": np.asarray(values["specular_transmittance"])}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["refl"], row["trans"], row["au"], row["av"], row["ggx"])

    @classmethod
    def roughness_of(cls, row):
        return min(float(np.sqrt(row["au"] * row["av"])), 1.0)


class ThinDielectric(Dielectric):
    """A thin dielectric sheet: each path is reflected (with the Fresnel reflectance of both faces
    and the internal reflections between them) or passes straight through, as Mitsuba's
    ``thindielectric``; the path stays in the medium it came from. Parameters and packed row are
    the smooth dielectric's; only the kernel's sampling differs."""

    name = "thindielectric"
    code = K.THINDIELECTRIC
