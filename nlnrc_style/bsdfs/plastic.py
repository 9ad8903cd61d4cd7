"""``plastic`` and ``roughplastic``: a dielectric coating over a diffuse base (Mitsuba's models).

``plastic`` (smooth coating): specular reflection with the coating's Fresnel term plus a diffuse
lobe attenuated by the transmission in and out of the coating and by internal reflection
(``fdr_int``, the cosine-weighted average of the internal Fresnel reflectance). ``nonlinear``
enables the colour shift of repeated internal bounces.

``roughplastic`` (rough coating, Beckmann or GGX, isotropic): the coating's microfacet reflection
F D G / (4 cos theta_o) plus the diffuse base scaled by T(wo) T(wi) / eta^2, where T is the rough
interface's transmittance (the energy that enters through it, masking of the refracted direction
included) and the internal reflectance replaces ``fdr_int``. Both are computed when the material
is loaded, with Mitsuba's quadrature: T on 64 cosines (interpolated linearly at run time), the
internal reflectance as 2 x the mean of mu R(mu) over the same cosines. The specular lobe is
sampled with probability (1 - T(wo)) w_s / ((1 - T(wo)) w_s + T(wo) (1 - w_s)), w_s the
specular sampling weight mean(specular) / (mean(diffuse) + mean(specular)).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import ConfigError
from ..kernels import bsdf_kernels as K
from ..kernels import texture_kernels as TK
from ..microfacet import fresnel_diffuse_reflectance
from ..scene.params import ParamSpec
from .base import BSDFKind, _row, microfacet_params, resolve_alpha

_COATING = {
    "diffuse_reflectance": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0),
    "specular_reflectance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=1.0),
    "int_ior": ParamSpec("ior", 1.49, lo=1.0, hi=10.0, doc="polypropylene"),
    "ext_ior": ParamSpec("ior", 1.000277, lo=1.0, hi=10.0, doc="air"),
    "nonlinear": ParamSpec("bool", False),
}


def _base(values, fdr_int):
    """Diffuse base divided by the internal-reflection series and the specular sampling weight."""
    d = np.asarray(values["diffuse_reflectance"])
    s = np.asarray(values["specular_reflectance"])
    denom = 1.0 - (d * fdr_int if values["nonlinear"] else fdr_int)
    return d, d / denom, s, np.float64(s.mean() / (d.mean() + s.mean()))


class _Coated(BSDFKind):
    """What plastic and roughplastic share: textures drive the diffuse and specular reflectances;
    the packed diffuse is d / (1 - F_dr) (or d / (1 - d F_dr) when ``nonlinear``) of the texture's
    value, the specular sampling weight stays that of the texture's mean (as in Mitsuba)."""

    textured = {"diffuse_reflectance": ((1, 3),), "specular_reflectance": ((4, 3),)}
    albedo_param = "diffuse_reflectance"

    @classmethod
    def bindings(cls, name, texture, row):
        out = super().bindings(name, texture, row)
        if name == "diffuse_reflectance":
            for b in out:
                b.mode, b.k = ((TK.MODE_NONLINEAR, row["fdr"]) if row["nonlinear"]
                               else (TK.MODE_SCALED, 1.0 / (1.0 - row["fdr"])))
        return out


class Plastic(_Coated):
    name = "plastic"
    delta_coat = True
    code = K.PLASTIC
    params = dict(_COATING)

    @classmethod
    def resolve(cls, values, key):
        eta = values["int_ior"] / values["ext_ior"]
        fdr = float(fresnel_diffuse_reflectance(1.0 / eta))
        d, diff, s, sw = _base(values, fdr)
        return {"eta": np.float64(eta), "diff": diff, "spec": s, "spec_weight": sw, "albedo_aov": d, "fdr": fdr,
                "nonlinear": bool(values["nonlinear"])}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["diff"], row["spec"], row["spec_weight"])


@lru_cache(maxsize=64)
def coating_tables(ggx: bool, alpha: float, eta: float) -> tuple[np.ndarray, float]:
    """(transmittance at cos theta = i / 63, internal diffuse reflectance) of a rough interface of
    relative IOR eta; Gauss-Legendre orders as Mitsuba (32 when the index ratio is > 1, else 128)."""
    def gl(e):
        x, w = np.polynomial.legendre.leggauss(32 if e > 1.0 else 128)
        return np.ascontiguousarray(x), np.ascontiguousarray(w)

    trans, r_int = K.rough_coating_tables(bool(ggx), float(alpha), float(eta), *gl(eta), *gl(1.0 / eta))
    trans.setflags(write=False)
    return trans, float(r_int)


class RoughPlastic(_Coated):
    name = "roughplastic"
    code = K.ROUGHPLASTIC
    params = dict(_COATING) | {
        **microfacet_params("roughness (default 0.1; alpha_u must equal alpha_v)"),
    }

    @classmethod
    def resolve(cls, values, key):
        alpha, av = resolve_alpha(values, key)
        if alpha != av:
            raise ConfigError("roughplastic is isotropic (as in Mitsuba): alpha_u must equal alpha_v", key)
        eta = values["int_ior"] / values["ext_ior"]
        if eta == 1.0:
            raise ConfigError("int_ior equals ext_ior: the coating is invisible (use diffuse)", key)
        ggx = values["distribution"] == "ggx"
        trans, r_int = coating_tables(ggx, alpha, float(eta))
        d, diff, s, sw = _base(values, r_int)
        return {"eta": np.float64(eta), "diff": diff, "spec": s, "spec_weight": sw, "fdr": r_int,
                "nonlinear": bool(values["nonlinear"]),
                "alpha": np.float64(alpha), "ggx": np.float64(ggx), "trans": trans, "albedo_aov": d}

    @classmethod
    def pack(cls, row):
        head = _row(row["eta"], row["diff"], row["spec"], row["spec_weight"], row["alpha"], row["ggx"])
        head[K.TABLE_OFF:K.TABLE_OFF + K.TABLE_RES] = row["trans"]
        return head
