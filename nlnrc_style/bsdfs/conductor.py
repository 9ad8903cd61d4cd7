"""``conductor`` (smooth) and ``roughconductor`` (GGX, Walter et al. 2007) with exact Fresnel.

Named metals carry RGB ``eta`` / ``k`` read off Mitsuba 3.9 ``scalar_rgb`` (its spectral data
reduced to RGB); ``none`` is the ideal mirror (eta 0, k 1), Mitsuba's default.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..microfacet import fresnel_conductor, ggx_D, pdf_visible, reflect, sample_visible, smith_g1
from ..params import ParamSpec
from .base import BSDFKind, BSDFSample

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
    params = dict(_COMMON)
    has_smooth = False

    @classmethod
    def resolve(cls, values, key):
        eta, k = _resolve_ior(values, key)
        spec = np.asarray(values["specular_reflectance"])
        return {"eta": eta, "k": k, "spec": spec, "albedo_aov": _normal_reflectance(eta, k, spec)}

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        wi = np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=-1)
        f = fresnel_conductor(wo[:, 2], self._t("eta", m), self._t("k", m)) * self._t("spec", m)
        weight = np.where((wo[:, 2] > 0.0)[:, None], f, 0.0)
        return BSDFSample(wi, weight, np.ones(n), np.ones(n, bool), np.ones(n))

    def eval(self, m, wo, wi):
        return np.zeros((len(m), 3))

    def pdf(self, m, wo, wi):
        return np.zeros(len(m))

    def roughness(self, m):
        return np.zeros(len(m))


class RoughConductor(BSDFKind):
    name = "roughconductor"
    params = dict(_COMMON) | {
        "alpha": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True, doc="isotropic GGX roughness"),
        "alpha_u": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "alpha_v": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "distribution": ParamSpec("str", "ggx", choices=("ggx",),
                                  doc="only GGX (Mitsuba's default is beckmann: set ggx explicitly)"),
        "sample_visible": ParamSpec("bool", True),
    }

    @classmethod
    def resolve(cls, values, key):
        eta, k = _resolve_ior(values, key)
        spec = np.asarray(values["specular_reflectance"])
        if "alpha" in values and ("alpha_u" in values or "alpha_v" in values):
            raise ConfigError("give either 'alpha' or 'alpha_u'/'alpha_v', not both", key)
        if ("alpha_u" in values) != ("alpha_v" in values):
            raise ConfigError("'alpha_u' and 'alpha_v' must be given together", key)
        au = values.get("alpha_u", values.get("alpha", 0.1))
        av = values.get("alpha_v", values.get("alpha", 0.1))
        return {"eta": eta, "k": k, "spec": spec, "au": np.float64(au), "av": np.float64(av),
                "albedo_aov": _normal_reflectance(eta, k, spec)}

    def _alpha(self, m):
        return self._t("au", m), self._t("av", m)

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        au, av = self._alpha(m)
        ok = wo[:, 2] > 0.0
        wo_up = np.where(ok[:, None], wo, np.array([0.0, 0.0, 1.0]))
        h = sample_visible(wo_up, au, av, u2)
        wi = reflect(wo_up, h)
        woh = np.einsum("ij,ij->i", wo_up, h)
        ok &= (wi[:, 2] > 0.0) & (woh > 0.0)
        f = fresnel_conductor(woh, self._t("eta", m), self._t("k", m)) * self._t("spec", m)
        weight = f * smith_g1(wi, h, au, av)[:, None]
        pdf = pdf_visible(wo_up, h, au, av) / (4.0 * np.where(woh > 0.0, woh, 1.0))
        ok &= pdf > 0.0
        return BSDFSample(wi, np.where(ok[:, None], weight, 0.0), np.where(ok, pdf, 0.0),
                          np.zeros(n, bool), np.ones(n))

    def eval(self, m, wo, wi):
        au, av = self._alpha(m)
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        h = wo + wi
        h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        woh = np.einsum("ij,ij->i", wo, h)
        d = ggx_D(h, au, av)
        g = smith_g1(wo, h, au, av) * smith_g1(wi, h, au, av)
        f = fresnel_conductor(woh, self._t("eta", m), self._t("k", m)) * self._t("spec", m)
        val = f * (d * g / (4.0 * np.where(ok, wo[:, 2], 1.0)))[:, None]
        return np.where(ok[:, None], val, 0.0)

    def pdf(self, m, wo, wi):
        au, av = self._alpha(m)
        ok = (wo[:, 2] > 0.0) & (wi[:, 2] > 0.0)
        h = wo + wi
        h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        woh = np.einsum("ij,ij->i", wo, h)
        ok &= woh > 0.0
        p = pdf_visible(wo, h, au, av) / (4.0 * np.where(ok, woh, 1.0))
        return np.where(ok, p, 0.0)

    def roughness(self, m):
        au, av = self._alpha(m)
        return np.minimum(np.sqrt(au * av), 1.0)
