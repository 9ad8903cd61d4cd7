"""``principled``: Mitsuba 3's Disney-style principled BSDF (Burley 2012, 2015): the main
specular lobe (anisotropic GGX; its Fresnel mixes the dielectric's of ``eta`` with a metallic
Schlick term of the base colour and a tinted one), its transmission (``spec_trans``: a rough
dielectric of ``eta`` tinted by the square root of the base colour), the diffuse lobe with
retro-reflection and the ``flatness`` blend toward a fake subsurface term, sheen and the
clearcoat (GTR1). The eval matches Mitsuba 3.9's to float32 rounding on both sides
(tests/test_principled.py). Like Mitsuba's, without transmission the BSDF is one-sided: seen
from behind it is black unless wrapped in ``twosided``; from inside a transmissive one only the
dielectric's reflection and refraction remain.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..kernels import bsdf_kernels as K
from ..scene.params import ParamSpec
from .base import BSDFKind, _row


def _unit(doc: str, default: float = 0.0) -> ParamSpec:
    return ParamSpec("float", default, lo=0.0, hi=1.0, doc=doc)


class Principled(BSDFKind):
    name = "principled"
    code = K.PRINCIPLED
    params = {
        "base_color": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0, doc="albedo"),
        "roughness": _unit("of the main specular lobe (alpha = roughness^2)", 0.5),
        "metallic": _unit("0: dielectric, 1: metal"),
        "specular": ParamSpec("float", None, lo=0.0, hi=1.0, doc="sets eta = 2 / (1 - sqrt(0.08 specular)) - 1"),
        "eta": ParamSpec("float", None, lo=1.0, hi=10.0, doc="interior / exterior IOR (or give specular)"),
        "spec_tint": _unit("tint of the dielectric reflection toward the base colour"),
        "anisotropic": _unit("aspect of the specular lobe"),
        "sheen": _unit("weight of the sheen lobe"),
        "sheen_tint": _unit("tint of the sheen toward the base colour"),
        "clearcoat": _unit("weight of the clearcoat lobe"),
        "clearcoat_gloss": _unit("clearcoat alpha from 0.1 (0) to 0.001 (1)"),
        "flatness": _unit("blend of the diffuse lobe toward the fake subsurface term"),
        "spec_trans": _unit("weight of the (rough dielectric) transmission lobe"),
        "main_specular_sampling_rate": ParamSpec("float", 1.0, lo=0.0, doc="relative rate of the specular lobe"),
        "diffuse_reflectance_sampling_rate": ParamSpec("float", 1.0, lo=0.0, doc="relative rate of the diffuse lobe"),
        "clearcoat_sampling_rate": ParamSpec("float", 1.0, lo=0.0, doc="relative rate of the clearcoat lobe"),
    }
    #: Each parameter a texture may drive in Mitsuba's principled, and its slot.
    textured = {"base_color": ((0, 3),), "roughness": ((3, 1),), "metallic": ((4, 1),), "spec_tint": ((6, 1),),
                "anisotropic": ((7, 1),), "sheen": ((8, 1),), "sheen_tint": ((9, 1),), "clearcoat": ((10, 1),),
                "clearcoat_gloss": ((11, 1),), "flatness": ((12, 1),), "spec_trans": ((16, 1),)}
    albedo_param = "base_color"
    aniso_textures = ("anisotropic",)

    @classmethod
    def resolve(cls, values, key):
        if "eta" in values and "specular" in values:
            raise ConfigError("give either 'eta' or 'specular', not both (one sets the other)", key)
        trans = values["spec_trans"] > 0.0
        if "eta" in values:
            eta = float(values["eta"])
            if trans and eta == 1.0:
                eta = 1.001  # as Mitsuba: no refraction at eta 1
        else:
            spec = float(values.get("specular", 0.5))
            if trans and spec == 0.0:
                spec = 1e-3
            eta = 2.0 / (1.0 - np.sqrt(0.08 * spec)) - 1.0
        rates = [float(values[k]) for k in ("main_specular_sampling_rate", "diffuse_reflectance_sampling_rate",
                                             "clearcoat_sampling_rate")]
        if rates[0] + rates[1] * (1.0 - values["metallic"]) + rates[2] * values["clearcoat"] <= 0.0:
            raise ConfigError("the sampling rates leave no lobe to sample", key)
        bc = np.asarray(values["base_color"], np.float64)
        r2 = values["roughness"] ** 2
        aspect = np.sqrt(1.0 - 0.9 * values["anisotropic"])
        return {"base_color": bc, "roughness": np.float64(values["roughness"]),
                "metallic": np.float64(values["metallic"]), "eta": np.float64(eta),
                "spec_tint": np.float64(values["spec_tint"]), "anisotropic": np.float64(values["anisotropic"]),
                "sheen": np.float64(values["sheen"]), "sheen_tint": np.float64(values["sheen_tint"]),
                "clearcoat": np.float64(values["clearcoat"]), "clearcoat_gloss": np.float64(values["clearcoat_gloss"]),
                "flatness": np.float64(values["flatness"]), "rates": np.array(rates),
                "spec_trans": np.float64(values["spec_trans"]),
                "au": np.float64(max(1e-3, r2 / aspect)), "av": np.float64(max(1e-3, r2 * aspect)),
                "albedo_aov": bc}

    @classmethod
    def pack(cls, row):
        return _row(row["base_color"], row["roughness"], row["metallic"], row["eta"], row["spec_tint"],
                    row["anisotropic"], row["sheen"], row["sheen_tint"], row["clearcoat"], row["clearcoat_gloss"],
                    row["flatness"], row["rates"], row["spec_trans"])

    @classmethod
    def roughness_of(cls, row):
        """The diffuse part counts as 1, the metallic part as its alpha: (1 - m) + m min(1, r^2)."""
        m = float(row["metallic"])
        return (1.0 - m) + m * min(1.0, float(row["roughness"]) ** 2)


class PrincipledThin(BSDFKind):
    """``principledthin``: Mitsuba 3's thin-sheet principled BSDF, the same on both sides: GGX
    specular reflection and a thin specular transmission (the reflected ray mirrored through
    the sheet, roughness scaled by 0.65 eta - 0.35, tinted by the base colour), both weighted by
    ``spec_trans`` (as Mitsuba's, without transmission there is no specular lobe); the diffuse
    lobe with retro-reflection, flatness and sheen; Lambertian diffuse transmission
    (``diff_trans`` in [0, 2], 2: all of the diffuse energy transmitted)."""

    name = "principledthin"
    code = K.PRINCIPLEDTHIN
    params = {
        "base_color": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0, doc="albedo"),
        "roughness": _unit("of the specular lobes (alpha = roughness^2)", 0.5),
        "anisotropic": _unit("aspect of the specular lobes"),
        "spec_trans": _unit("weight of the specular lobes against the diffuse ones"),
        "eta": ParamSpec("float", 1.5, lo=0.0, hi=10.0, lo_open=True, doc="the sheet's relative IOR"),
        "spec_tint": _unit("tint of the specular reflection toward the base colour"),
        "sheen": _unit("weight of the sheen lobe"),
        "sheen_tint": _unit("tint of the sheen toward the base colour"),
        "flatness": _unit("blend of the diffuse lobe toward the fake subsurface term"),
        "diff_trans": ParamSpec("float", 0.0, lo=0.0, hi=2.0, doc="diffuse transmission (0: none, 2: all)"),
        "specular_reflectance_sampling_rate": ParamSpec("float", 1.0, lo=0.0, doc="rate of the specular reflection"),
        "specular_transmittance_sampling_rate": ParamSpec("float", 1.0, lo=0.0,
                                                          doc="rate of the specular transmission"),
        "diffuse_reflectance_sampling_rate": ParamSpec("float", 1.0, lo=0.0, doc="rate of the diffuse reflection"),
        "diffuse_transmittance_sampling_rate": ParamSpec("float", 1.0, lo=0.0,
                                                         doc="rate of the diffuse transmission"),
    }
    textured = {"base_color": ((0, 3),), "roughness": ((3, 1),), "anisotropic": ((4, 1),), "eta": ((5, 1),),
                "spec_tint": ((6, 1),), "sheen": ((7, 1),), "sheen_tint": ((8, 1),), "flatness": ((9, 1),),
                "spec_trans": ((10, 1),), "diff_trans": ((11, 1),)}
    albedo_param = "base_color"
    aniso_textures = ("anisotropic",)
    _RATES = ("specular_reflectance_sampling_rate", "specular_transmittance_sampling_rate",
              "diffuse_reflectance_sampling_rate", "diffuse_transmittance_sampling_rate")
    _SCALARS = ("roughness", "anisotropic", "eta", "spec_tint", "sheen", "sheen_tint", "flatness", "spec_trans",
                "diff_trans")

    @classmethod
    def resolve(cls, values, key):
        rates = np.array([float(values[k]) for k in cls._RATES])
        st, dt = values["spec_trans"], values["diff_trans"] / 2.0
        if (st * (rates[0] + rates[1]) / 2.0 + (1.0 - st) * ((1.0 - dt) * rates[2] + dt * rates[3])) <= 0.0:
            raise ConfigError("the sampling rates leave no lobe to sample", key)
        bc = np.asarray(values["base_color"], np.float64)
        r2 = values["roughness"] ** 2
        aspect = np.sqrt(1.0 - 0.9 * values["anisotropic"])
        return {"base_color": bc, **{k: np.float64(values[k]) for k in cls._SCALARS}, "rates": rates,
                "au": np.float64(max(1e-3, r2 / aspect)), "av": np.float64(max(1e-3, r2 * aspect)),
                "albedo_aov": bc}

    @classmethod
    def pack(cls, row):
        return _row(row["base_color"], *(row[k] for k in cls._SCALARS), row["rates"])

    @classmethod
    def roughness_of(cls, row):
        """The diffuse part counts as 1, the specular part as its alpha."""
        s = float(row["spec_trans"])
        return (1.0 - s) + s * min(1.0, float(row["roughness"]) ** 2)
