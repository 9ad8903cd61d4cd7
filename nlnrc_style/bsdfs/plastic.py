"""``plastic``: smooth dielectric coating over a diffuse base (Mitsuba's smooth plastic model).

Specular reflection with the coating's Fresnel term plus a diffuse lobe attenuated by the
transmission in and out of the coating and by internal reflection (``fdr_int``, the cosine-
weighted average of the internal Fresnel reflectance). ``nonlinear`` enables the colour shift
of repeated internal bounces.
"""

from __future__ import annotations

import numpy as np

from ..microfacet import fresnel_diffuse_reflectance, fresnel_dielectric
from ..params import ParamSpec
from ..warps import INV_PI, square_to_cosine_hemisphere
from .base import BSDFKind, BSDFSample


class Plastic(BSDFKind):
    name = "plastic"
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

    def _probs(self, m, cos_o):
        f_o = fresnel_dielectric(np.clip(cos_o, 0.0, 1.0), self._t("eta", m))[0]
        sw = self._t("spec_weight", m)
        ps = f_o * sw
        pd = (1.0 - f_o) * (1.0 - sw)
        tot = ps + pd
        ps = np.where(tot > 0.0, ps / np.where(tot > 0.0, tot, 1.0), 0.0)
        return f_o, ps, 1.0 - ps

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        eta = self._t("eta", m)
        ok = wo[:, 2] > 0.0
        f_o, ps, pd = self._probs(m, wo[:, 2])
        is_s = u_lobe < ps
        wi_d = square_to_cosine_hemisphere(u2)
        wi_s = np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=-1)
        wi = np.where(is_s[:, None], wi_s, wi_d)
        f_i = fresnel_dielectric(np.clip(wi_d[:, 2], 0.0, 1.0), eta)[0]
        w_s = self._t("spec", m) * (f_o / np.where(ps > 0.0, ps, 1.0))[:, None]
        w_d = self._t("diff", m) * ((1.0 - f_o) * (1.0 - f_i) / (eta * eta * np.where(pd > 0.0, pd, 1.0)))[:, None]
        weight = np.where(is_s[:, None], w_s, w_d)
        pdf = np.where(is_s, 1.0, pd * wi_d[:, 2] * INV_PI)
        ok &= np.where(is_s, ps > 0.0, (pd > 0.0) & (wi_d[:, 2] > 0.0))
        return BSDFSample(wi, np.where(ok[:, None], weight, 0.0), np.where(ok, pdf, 0.0), is_s, np.ones(n))

    def eval(self, m, wo, wi):
        eta = self._t("eta", m)
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        f_o = fresnel_dielectric(np.clip(wo[:, 2], 0.0, 1.0), eta)[0]
        f_i = fresnel_dielectric(np.clip(wi[:, 2], 0.0, 1.0), eta)[0]
        val = self._t("diff", m) * ((1.0 - f_o) * (1.0 - f_i) * INV_PI * wi[:, 2] / (eta * eta))[:, None]
        return np.where(ok[:, None], val, 0.0)

    def pdf(self, m, wo, wi):
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        _, _, pd = self._probs(m, wo[:, 2])
        return np.where(ok, pd * wi[:, 2] * INV_PI, 0.0)
