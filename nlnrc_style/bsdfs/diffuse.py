"""``diffuse``: one-sided Lambertian reflector (Mitsuba's ``diffuse``)."""

from __future__ import annotations

import numpy as np

from ..kernels import bsdf_kernels as K
from ..scene.params import ParamSpec
from .base import BSDFKind, _row


class Diffuse(BSDFKind):
    name = "diffuse"
    code = K.DIFFUSE
    params = {"reflectance": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0, doc="albedo")}
    textured = {"reflectance": ((0, 3),)}
    albedo_param = "reflectance"

    @classmethod
    def resolve(cls, values, key):
        r = np.asarray(values["reflectance"], dtype=np.float64)
        return {"reflectance": r, "albedo_aov": r}

    @classmethod
    def pack(cls, row):
        return _row(row["reflectance"])
