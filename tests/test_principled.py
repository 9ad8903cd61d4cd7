"""The principled BSDF: its eval against Mitsuba 3's (direction by direction), its sampling
against its own pdf and eval, and its parameters. Images: tests/test_mitsuba_parity.py
(``principled*`` cases)."""

import numpy as np
import pytest

from nlnrc_style.bsdfs import BSDF_PLUGINS
from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.params import parse_params

P = BSDF_PLUGINS["principled"]
CASES = {
    "default": {},
    "dielectric": {"base_color": [0.8, 0.3, 0.2], "roughness": 0.3},
    "metallic": {"base_color": [0.9, 0.6, 0.2], "metallic": 0.8, "roughness": 0.25},
    "tinted": {"base_color": [0.2, 0.6, 0.3], "spec_tint": 0.6, "specular": 0.8, "roughness": 0.2},
    "sheen": {"base_color": [0.5, 0.5, 0.9], "sheen": 0.7, "sheen_tint": 0.4, "roughness": 0.7},
    "clearcoat": {"base_color": [0.5, 0.5, 0.9], "clearcoat": 0.8, "clearcoat_gloss": 0.6},
    "flat": {"base_color": [0.5, 0.4, 0.3], "flatness": 0.6, "roughness": 0.8},
    "aniso": {"base_color": [0.7, 0.7, 0.2], "anisotropic": 0.6, "roughness": 0.4, "metallic": 0.5},
    "eta": {"base_color": [0.7, 0.7, 0.2], "eta": 1.33, "roughness": 0.1},
    "glossy_metal": {"base_color": [0.95, 0.9, 0.85], "metallic": 1.0, "roughness": 0.05},
    "glass": {"base_color": [0.9, 0.95, 1.0], "spec_trans": 1.0, "roughness": 0.2, "eta": 1.5},
    "frosted_tinted": {"base_color": [0.6, 0.9, 0.7], "spec_trans": 0.7, "roughness": 0.5, "specular": 0.6,
                       "spec_tint": 0.3, "sheen": 0.4, "clearcoat": 0.5},
    "metal_glass": {"base_color": [0.8, 0.6, 0.4], "spec_trans": 0.8, "metallic": 0.4, "roughness": 0.3,
                    "anisotropic": 0.5},
    "everything": {"base_color": [0.3, 0.5, 0.7], "metallic": 0.3, "roughness": 0.45, "spec_tint": 0.5,
                   "anisotropic": 0.3, "sheen": 0.5, "sheen_tint": 0.5, "clearcoat": 0.5, "clearcoat_gloss": 0.3,
                   "flatness": 0.3, "specular": 0.3},
}


def _kind(p):
    row = P.resolve(parse_params(P.params, p, "b", "principled"), "b")
    return P([row])


def _dirs(n, rng, lower=False):
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) * (-1 if lower else 1)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("name", sorted(CASES))
def test_eval_is_mitsubas(name):
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    p = CASES[name]
    d = {"type": "principled", **{k: ({"type": "rgb", "value": v} if k == "base_color" else v) for k, v in p.items()}}
    ref = mi.load_dict(d)
    rng = np.random.default_rng(len(name))
    wo, wi = _dirs(400, rng), _dirs(400, rng)
    wi[:100] = _dirs(100, rng, lower=True)  # below the surface: black, or refracted
    wo[50:150] = _dirs(100, rng, lower=True)  # from behind: black (one-sided), or from inside
    ours, pdf = _kind(p).eval_pdf(np.zeros(400, np.int64), wo, wi)
    ctx = mi.BSDFContext()
    want = np.zeros((400, 3))
    for j in range(400):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wo[j])
        si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
        want[j] = np.array(ref.eval(ctx, si, mi.Vector3f(*wi[j])))
    assert np.allclose(ours, want, rtol=2e-4, atol=1e-6), np.abs(ours - want).max()
    side = (wo[:, 2] > 0) & (wi[:, 2] > 0)  # both above: every lobe
    if not p.get("spec_trans"):
        assert np.all(ours[~side] == 0.0) and np.all(pdf[~side] == 0.0)
    else:  # refraction both ways, and reflection inside
        assert np.count_nonzero(ours[~side].max(1) > 0) > 0.2 * np.count_nonzero(~side)
    assert np.all(pdf[side] > 0.0) and np.all(pdf[ours.max(1) > 0] > 0.0)


@pytest.mark.parametrize("name", sorted(CASES))
def test_sampling_matches_its_pdf_and_eval(name):
    """Samples: weight = eval / pdf at the sampled direction; the pdf integrates to the fraction
    of samples that succeed (so it is the sampling density), and the mean weight is the albedo
    (the integral of eval)."""
    k = _kind(CASES[name])
    rng = np.random.default_rng(3)
    n = 400_000
    wo = np.tile(_dirs(1, rng, lower=bool(CASES[name].get("spec_trans")) and name != "glass"), (n, 1))
    s = k.sample(np.zeros(n, np.int64), wo, rng.random(n), rng.random((n, 2)))
    ok = s.pdf > 0
    f, pdf = k.eval_pdf(np.zeros(n, np.int64)[ok], wo[ok], s.wi[ok])
    assert np.allclose(pdf, s.pdf[ok], rtol=1e-9) and np.allclose(f / pdf[:, None], s.weight[ok], rtol=1e-9)
    assert not s.delta.any() and np.all(s.weight[~ok] == 0.0)
    # The integrals of pdf and eval, estimated with directions drawn half uniformly on the
    # sphere, half from the sampler (a failed sample adds 0): density q = 1 / (8 pi) + pdf / 2,
    # bounded weights even for a sharp lobe.
    sphere = rng.normal(size=(n, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    u = np.where(np.arange(n)[:, None] % 2 == 0, sphere, s.wi)
    valid = (np.arange(n) % 2 == 0) | ok
    fu, pu = k.eval_pdf(np.zeros(n, np.int64), wo, u)
    q = 1.0 / (8.0 * np.pi) + 0.5 * pu
    integral_pdf = np.mean(np.where(valid, pu / q, 0.0))
    assert abs(integral_pdf - ok.mean()) < 0.01, (integral_pdf, ok.mean())
    albedo_mix = np.mean(np.where(valid[:, None], fu / q[:, None], 0.0), 0)
    albedo_s = s.weight.mean(0)
    assert np.allclose(albedo_s, albedo_mix, rtol=0.02, atol=2e-3), (albedo_s, albedo_mix)


@pytest.mark.parametrize("p,match", [
    ({"eta": 1.5, "specular": 0.5}, "either 'eta' or 'specular'"),
    ({"spec_trans": 1.5}, r"b\.spec_trans"),
    ({"roughness": 1.5}, r"b\.roughness"),
    ({"eta": 0.8}, r"b\.eta"),
    ({"main_specular_sampling_rate": 0.0, "diffuse_reflectance_sampling_rate": 0.0}, "no lobe to sample"),
    ({"subsurface": 0.5}, r"unknown parameter 'subsurface' of plugin 'principled'"),
])
def test_bad_parameters_fail_in_one_line(p, match):
    with pytest.raises(ConfigError, match=match) as e:
        P.resolve(parse_params(P.params, p, "b", "principled"), "b")
    assert "\n" not in str(e.value)


def test_specular_sets_eta_as_mitsuba():
    k = _kind({"specular": 0.5})
    assert np.isclose(k.packed[0, 5], 2.0 / (1.0 - np.sqrt(0.04)) - 1.0)
    assert np.isclose(_kind({"eta": 1.7}).packed[0, 5], 1.7)


@pytest.mark.parametrize("p", [
    {"roughness": 0.0, "metallic": 1.0},  # alpha at its floor 1e-3: a near mirror
    {"roughness": 0.0, "spec_trans": 1.0, "eta": 1.001},  # near-index-matched glass
    {"roughness": 1.0, "spec_trans": 1.0, "eta": 9.0, "anisotropic": 1.0},
    {"roughness": 0.02, "clearcoat": 1.0, "clearcoat_gloss": 1.0, "sheen": 1.0, "flatness": 1.0},
    {"base_color": [0.0, 0.0, 0.0], "spec_tint": 1.0, "sheen": 1.0, "sheen_tint": 1.0},
], ids=["mirror", "matched_glass", "rough_dense_glass", "gloss_everything", "black_tinted"])
def test_hard_parameters_stay_finite_and_bounded(p):
    """Extreme parameters and grazing directions (cos theta down to 1e-9, both sides): eval, pdf
    and sample weights stay finite and non-negative, and bounded: by 1 for the metal (its
    Schlick Fresnel times G1), by eta^2 (radiance leaving a dense medium) times Mitsuba's
    unnormalised clearcoat and sheen otherwise."""
    k = _kind(p)
    rng = np.random.default_rng(5)
    n = 200_000
    z = np.concatenate([10.0 ** rng.uniform(-9, 0, n // 2), rng.uniform(-1, 1, n - n // 2)])
    phi = rng.uniform(0, 2 * np.pi, n)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    wo = np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)
    m = np.zeros(n, np.int64)
    s = k.sample(m, wo, rng.random(n), rng.random((n, 2)))
    f, pdf = k.eval_pdf(m, wo, _dirs(n, rng) * np.where(rng.random(n) < 0.5, 1.0, -1.0)[:, None])
    for x in (s.weight, s.pdf, f, pdf):
        assert np.all(np.isfinite(x)) and np.all(x >= 0.0)
    if p.get("metallic") == 1.0:
        assert s.weight.max() <= 1.0 + 1e-9
    assert s.weight.max() < 10.0 * max(1.0, p.get("eta", 1.0) ** 2)
