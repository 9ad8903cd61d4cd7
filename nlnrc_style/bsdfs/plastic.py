"""``plastic``: smooth dielectric coating over a diffuse base (Mitsuba's smooth plastic model).

Specular reflection with the coating's Fresnel term plus a diffuse lobe attenuated by the
transmission in and out of the coating and by internal reflection (``fdr_int``, the cosine-
weighted average of the internal Fresnel reflectance). ``nonlinear`` enables the colour shift
of repeated internal bounces.
"""

from __future__ import annotations

import numpy as np

from ..kernels import bsdf_kernels as K
from ..microfacet import fresnel_diffuse_reflectance
from ..params import ParamSpec
from .base import BSDFKind, _row


class Plastic(BSDFKind):
    name = "plastic"
    code = K.PLASTIC
    params = {
        "diffuse_reflectance": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0),
        "specular_reflectance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=1.0),
        "int_ior": ParamSpec("ior", 1.49, lo=1.0, hi=10.0, doc="polypropylene"),
        "ext_ior": ParamSpec("ior", 1.000277, lo=1.0, hi=10.0, doc="air"),
        "nonlinear": ParamSpec("bool", False),
    }

    @classmethod
    def resolve(cls, values, key):
        eta = values["int_ior"] / values["ext_ior"]
        d = np.asarray(values["diffuse_reflectance"])
        s = np.asarray(values["specular_reflectance"])
        fdr_int = fresnel_diffuse_reflectance(1.0 / eta)
        denom = 1.0 - (d * fdr_int if values["nonlinear"] else fdr_int)
        return {"eta": np.float64(eta), "diff": d / denom, "spec": s,
                "spec_weight": np.float64(s.mean() / (d.mean() + s.mean())), "albedo_aov": d}

    @classmethod
    def pack(cls, row):
        return _row(row["eta"], row["diff"], row["spec"], row["spec_weight"])
