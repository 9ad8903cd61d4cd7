"""``dielectric`` (smooth) and ``roughdielectric`` (GGX, Walter et al. 2007), Mitsuba's models.

The relative index is ``eta = int_ior / ext_ior``; the interior is on the side opposite the
shading normal. Radiance crossing the interface is scaled by ``1 / eta_it**2``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..microfacet import fresnel_dielectric, ggx_D, pdf_visible, reflect, refract, sample_visible, smith_g1
from ..params import ParamSpec
from .base import BSDFKind, BSDFSample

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
    params = dict(_IOR)
    has_smooth = False

    @classmethod
    def resolve(cls, values, key):
        return {"eta": _eta(values, key), "refl": np.asarray(values["specular_reflectance"]),
                "trans": np.asarray(values["specular_transmittance"]),
                "albedo_aov": np.asarray(values["specular_transmittance"])}

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        eta = self._t("eta", m)
        cos_o = wo[:, 2]
        f, cos_t, eta_it, eta_ti = fresnel_dielectric(cos_o, eta)
        # Choose reflection with probability F, refraction otherwise.
        is_r = u_lobe <= f
        wi_r = np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=-1)
        wi_t = np.stack([-eta_ti * wo[:, 0], -eta_ti * wo[:, 1], cos_t], axis=-1)
        wi = np.where(is_r[:, None], wi_r, wi_t)
        weight = np.where(is_r[:, None], self._t("refl", m), self._t("trans", m) * (eta_ti * eta_ti)[:, None])
        weight = np.where((cos_o != 0.0)[:, None], weight, 0.0)
        return BSDFSample(wi, weight, np.ones(n), np.ones(n, bool), np.where(is_r, 1.0, eta_it))

    def eval(self, m, wo, wi):
        return np.zeros((len(m), 3))

    def pdf(self, m, wo, wi):
        return np.zeros(len(m))

    def roughness(self, m):
        return np.zeros(len(m))


class RoughDielectric(BSDFKind):
    name = "roughdielectric"
    params = dict(_IOR) | {
        "alpha": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "alpha_u": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "alpha_v": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "distribution": ParamSpec("str", "ggx", choices=("ggx",)),
        "sample_visible": ParamSpec("bool", True),
    }

    @classmethod
    def resolve(cls, values, key):
        if "alpha" in values and ("alpha_u" in values or "alpha_v" in values):
            raise ConfigError("give either 'alpha' or 'alpha_u'/'alpha_v', not both", key)
        au = values.get("alpha_u", values.get("alpha", 0.1))
        av = values.get("alpha_v", values.get("alpha", 0.1))
        return {"eta": _eta(values, key), "refl": np.asarray(values["specular_reflectance"]),
                "trans": np.asarray(values["specular_transmittance"]),
                "au": np.float64(au), "av": np.float64(av),
                "albedo_aov": np.asarray(values["specular_transmittance"])}

    def sample(self, m, wo, u_lobe, u2):
        n = len(m)
        eta, au, av = self._t("eta", m), self._t("au", m), self._t("av", m)
        cos_o = wo[:, 2]
        sign = np.where(cos_o >= 0.0, 1.0, -1.0)
        wo_up = wo * sign[:, None]
        wo_up[:, 2] = np.maximum(wo_up[:, 2], 1e-12)
        h = sample_visible(wo_up, au, av, u2)
        p_h = pdf_visible(wo_up, h, au, av)
        woh = np.einsum("ij,ij->i", wo, h)
        f, cos_t, eta_it, eta_ti = fresnel_dielectric(woh, eta)
        is_r = u_lobe <= f
        wi = np.where(is_r[:, None], reflect(wo, h), refract(wo, h, cos_t, eta_ti))
        wih = np.einsum("ij,ij->i", wi, h)
        denom_t = woh + eta_it * wih
        dh_dwi = np.where(is_r, 1.0 / np.where(wih != 0.0, 4.0 * wih, 1.0),
                          eta_it * eta_it * wih / np.where(denom_t != 0.0, denom_t * denom_t, 1.0))
        pdf = np.abs(p_h * np.where(is_r, f, 1.0 - f) * dh_dwi)
        g1 = smith_g1(wi, h, au, av)
        weight = np.where(is_r[:, None], self._t("refl", m), self._t("trans", m) * (eta_ti * eta_ti)[:, None])
        weight = weight * g1[:, None]
        ok = (cos_o != 0.0) & (pdf > 0.0) & np.isfinite(pdf) & (wih != 0.0) & (np.where(is_r, 1, -1) * wi[:, 2] * cos_o > 0)
        return BSDFSample(wi, np.where(ok[:, None], weight, 0.0), np.where(ok, pdf, 0.0),
                          np.zeros(n, bool), np.where(is_r, 1.0, eta_it))

    def _half(self, m, wo, wi):
        eta = self._t("eta", m)
        cos_o, cos_i = wo[:, 2], wi[:, 2]
        is_r = cos_o * cos_i > 0.0
        eta_ = np.where(cos_o > 0.0, eta, 1.0 / eta)
        h = wo + wi * np.where(is_r, 1.0, eta_)[:, None]
        h /= np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        h *= np.where(h[:, 2] >= 0.0, 1.0, -1.0)[:, None]
        woh = np.einsum("ij,ij->i", wo, h)
        wih = np.einsum("ij,ij->i", wi, h)
        f = fresnel_dielectric(woh, eta)[0]
        ok = (cos_o != 0.0) & (cos_i != 0.0) & (woh * cos_o > 0.0) & (wih * cos_i > 0.0)
        return is_r, eta_, h, woh, wih, f, ok

    def eval(self, m, wo, wi):
        au, av = self._t("au", m), self._t("av", m)
        is_r, eta_, h, woh, wih, f, ok = self._half(m, wo, wi)
        d = ggx_D(h, au, av)
        g = smith_g1(wo, h, au, av) * smith_g1(wi, h, au, av)
        cos_o = np.where(wo[:, 2] != 0.0, np.abs(wo[:, 2]), 1.0)
        val_r = f * d * g / (4.0 * cos_o)
        den = woh + eta_ * wih
        val_t = np.abs((1.0 - f) * d * g * woh * wih / (cos_o * np.where(den != 0.0, den * den, 1.0)))
        val = np.where(is_r[:, None], val_r[:, None] * self._t("refl", m), val_t[:, None] * self._t("trans", m))
        return np.where(ok[:, None], val, 0.0)

    def pdf(self, m, wo, wi):
        au, av = self._t("au", m), self._t("av", m)
        is_r, eta_, h, woh, wih, f, ok = self._half(m, wo, wi)
        sign = np.where(wo[:, 2] >= 0.0, 1.0, -1.0)
        p_h = pdf_visible(wo * sign[:, None], h, au, av)
        den = woh + eta_ * wih
        dh = np.where(is_r, 1.0 / np.where(wih != 0.0, 4.0 * wih, 1.0),
                      eta_ * eta_ * wih / np.where(den != 0.0, den * den, 1.0))
        p = np.abs(p_h * np.where(is_r, f, 1.0 - f) * dh)
        return np.where(ok, p, 0.0)

    def roughness(self, m):
        return np.minimum(np.sqrt(self._t("au", m) * self._t("av", m)), 1.0)
