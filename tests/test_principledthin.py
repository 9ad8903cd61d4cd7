"""The thin principled BSDF: its eval and pdf against Mitsuba 3's (direction by direction, both
sides of the sheet), its sampling against its own pdf and eval, and its parameters. Images:
tests/test_mitsuba_parity.py (``principledthin*`` cases)."""

import numpy as np
import pytest

from nlnrc_style.bsdfs import BSDF_PLUGINS
from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.params import parse_params

P = BSDF_PLUGINS["principledthin"]
CASES = {
    "default": {},
    "specular": {"spec_trans": 0.6, "roughness": 0.3, "eta": 1.4},
    "glassy": {"spec_trans": 1.0, "roughness": 0.1, "base_color": [0.9, 0.95, 1.0]},
    "tinted": {"spec_trans": 0.7, "spec_tint": 0.6, "base_color": [0.8, 0.3, 0.2], "roughness": 0.25},
    "low_eta": {"spec_trans": 0.8, "eta": 0.8, "spec_tint": 0.5, "roughness": 0.2},
    "leaf": {"diff_trans": 1.5, "roughness": 0.7, "base_color": [0.2, 0.6, 0.1]},
    "everything": {"base_color": [0.7, 0.4, 0.2], "spec_trans": 0.5, "roughness": 0.4, "anisotropic": 0.5,
                   "spec_tint": 0.4, "sheen": 0.6, "sheen_tint": 0.5, "flatness": 0.4, "diff_trans": 0.8,
                   "eta": 1.3, "specular_transmittance_sampling_rate": 2.0, "diffuse_reflectance_sampling_rate": 0.5},
}


def _kind(p):
    row = P.resolve(parse_params(P.params, p, "b", "principledthin"), "b")
    return P([row])


def _dirs(n, rng):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("name", sorted(CASES))
def test_eval_and_pdf_are_mitsubas(name):
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    p = CASES[name]
    ref = mi.load_dict({"type": "principledthin",
                        **{k: ({"type": "rgb", "value": v} if k == "base_color" else v) for k, v in p.items()}})
    rng = np.random.default_rng(len(name))
    wo, wi = _dirs(400, rng), _dirs(400, rng)  # both sides, reflected and transmitted
    ours, pdf = _kind(p).eval_pdf(np.zeros(400, np.int64), wo, wi)
    ctx = mi.BSDFContext()
    want, want_pdf = np.zeros((400, 3)), np.zeros(400)
    for j in range(400):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        si.wi = mi.Vector3f(*wo[j])
        want[j] = np.array(ref.eval(ctx, si, mi.Vector3f(*wi[j])))
        want_pdf[j] = float(ref.pdf(ctx, si, mi.Vector3f(*wi[j])))
    assert np.count_nonzero(want_pdf) > 150
    scale = np.maximum(np.abs(want).max(axis=1, keepdims=True), 1e-3)
    np.testing.assert_allclose(ours / scale, want / scale, atol=1e-5)
    np.testing.assert_allclose(pdf / np.maximum(want_pdf, 1e-3), want_pdf / np.maximum(want_pdf, 1e-3), atol=1e-5)


@pytest.mark.parametrize("name", sorted(CASES))
def test_samples_carry_eval_over_pdf_on_both_sides(name):
    k = _kind(CASES[name])
    rng = np.random.default_rng(3)
    n = 6000
    wo = _dirs(n, rng)
    s = k.sample(np.zeros(n, np.int64), wo, rng.random(n), rng.random((n, 2)))
    ok = s.weight.max(axis=1) > 0.0
    assert ok.mean() > 0.5 and not s.delta.any() and np.all(s.eta == 1.0)
    f, pdf = k.eval_pdf(np.zeros(ok.sum(), np.int64), wo[ok], s.wi[ok])
    np.testing.assert_allclose(s.pdf[ok], pdf, rtol=1e-9)
    np.testing.assert_allclose(s.weight[ok] * s.pdf[ok, None], f, rtol=1e-9, atol=1e-14)
    # the sheet is the same seen from either side: mirrored pairs evaluate alike
    f2, pdf2 = k.eval_pdf(np.zeros(ok.sum(), np.int64), -wo[ok], -s.wi[ok])
    np.testing.assert_allclose(f2, f, rtol=1e-12)
    np.testing.assert_allclose(pdf2, pdf, rtol=1e-12)


def test_sampled_directions_follow_the_pdf():
    """Histogram of sampled directions (both hemispheres) against the pdf's integral per bin (lobes
    broad enough for the quadrature: roughness 0.9)."""
    k = _kind({**CASES["everything"], "roughness": 0.9, "eta": 1.5})
    rng = np.random.default_rng(8)
    wo = np.tile(_dirs(1, rng) * [1, 1, 1], (1, 1))
    wo[0, 2] = abs(wo[0, 2])
    n = 200_000
    s = k.sample(np.zeros(n, np.int64), np.repeat(wo, n, axis=0), rng.random(n), rng.random((n, 2)))
    ok = s.pdf > 0
    z = s.wi[ok, 2]
    hist = np.histogram(z, bins=10, range=(-1, 1))[0] / n
    # the pdf's mass per bin of cos theta, by uniform sphere quadrature
    m = 400_000
    u = _dirs(m, rng)
    pdf = k.eval_pdf(np.zeros(m, np.int64), np.repeat(wo, m, axis=0), u)[1]
    mass = np.histogram(u[:, 2], bins=10, range=(-1, 1), weights=pdf * 4 * np.pi / m)[0]
    np.testing.assert_allclose(hist, mass, atol=0.01)


def test_textured_parameters_and_bad_values():
    tex = {"type": "checkerboard", "color0": 0.2, "color1": 1.6}
    d = {"type": "scene", "c": {"type": "perspective"}, "l": {"type": "constant"},
         "s": {"type": "sphere", "bsdf": {"type": "principledthin", "diff_trans": tex,
                                          "base_color": {"type": "checkerboard"}}}}
    sc = load_scene_dict(d)
    slots = sorted(int(b[1]) for b in sc.mats.tex.bind)
    assert slots == [0, 11]
    with pytest.raises(ConfigError, match="diff_trans"):
        load_scene_dict({**d, "s": {"type": "sphere", "bsdf": {"type": "principledthin", "diff_trans": 2.5}}})
    with pytest.raises(ConfigError, match="no lobe to sample"):
        P.resolve(parse_params(P.params, {"diffuse_reflectance_sampling_rate": 0.0}, "b", "principledthin"), "b")
    with pytest.raises(ConfigError, match="unknown parameter 'metallic'"):
        load_scene_dict({**d, "s": {"type": "sphere", "bsdf": {"type": "principledthin", "metallic": 0.5}}})
