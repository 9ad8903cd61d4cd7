"""``diffuse``: one-sided Lambertian reflector (Mitsuba's ``diffuse``)."""

from __future__ import annotations

import numpy as np

from ..params import ParamSpec
from ..warps import INV_PI, square_to_cosine_hemisphere
from .base import BSDFKind, BSDFSample


class Diffuse(BSDFKind):
    name = "diffuse"
    params = {"reflectance": ParamSpec("rgb", np.full(3, 0.5), lo=0.0, hi=1.0, doc="albedo")}

    @classmethod
    def resolve(cls, values, key):
        r = np.asarray(values["reflectance"], dtype=np.float64)
        return {"reflectance": r, "albedo_aov": r}

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        wi = square_to_cosine_hemisphere(u2)
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        weight = np.where(ok[:, None], self._t("reflectance", m), 0.0)
        return BSDFSample(wi, weight, np.where(ok, wi[:, 2] * INV_PI, 0.0), np.zeros(n, bool), np.ones(n))

    def eval(self, m, wo, wi):
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        return np.where(ok[:, None], self._t("reflectance", m) * (INV_PI * wi[:, 2])[:, None], 0.0)

    def pdf(self, m, wo, wi):
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        return np.where(ok, wi[:, 2] * INV_PI, 0.0)
