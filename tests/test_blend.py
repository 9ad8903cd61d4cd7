"""blendbsdf: its eval and pdf against Mitsuba's (direction by direction), its sampling against
its own pdf and eval, its render against the linear mix of its two BSDFs' renders, and the
loader's checks. Images against Mitsuba: tests/test_mitsuba_parity.py (``blendbsdf*``)."""

import copy

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_dict

PAIRS = {
    "diffuse_gold": ({"type": "diffuse", "reflectance": [0.2, 0.6, 0.4]},
                     {"type": "roughconductor", "material": "Au", "alpha": 0.15, "distribution": "ggx"}),
    "plastic_principled": ({"type": "plastic", "diffuse_reflectance": [0.1, 0.3, 0.7]},
                           {"type": "principled", "base_color": [0.9, 0.5, 0.2], "metallic": 0.6, "roughness": 0.3}),
    "roughplastic_glass": ({"type": "roughplastic", "diffuse_reflectance": [0.7, 0.3, 0.1], "alpha": 0.3,
                            "distribution": "ggx"},
                           {"type": "roughdielectric", "int_ior": 1.5, "alpha": 0.2, "distribution": "ggx"}),
}


def _scene(bsdf, sky=1.0):
    return {"type": "scene", "integrator": {"type": "path", "max_depth": 6},
            "sensor": {"type": "perspective", "fov": 30,
                       "to_world": {"lookat": {"origin": [0, 0, -4], "target": [0, 0, 0], "up": [0, 1, 0]}},
                       "film": {"type": "hdrfilm", "width": 16, "height": 16}},
            "ball": {"type": "sphere", "radius": 0.9, "bsdf": bsdf},
            "sky": {"type": "constant", "radiance": sky}}


def _blend(pair, weight):
    a, b = PAIRS[pair]
    return {"type": "blendbsdf", "weight": weight, "a": copy.deepcopy(a), "b": copy.deepcopy(b)}


def _kind(sc, name="ball.bsdf"):
    m = sc.materials.names.index(name)
    return sc.materials.kinds[sc.materials.mat_kind[m]], sc.materials.mat_row[m]


def _dirs(n, rng):
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_eval_and_pdf_are_mitsubas(pair):
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    import mitsuba_ref as mr

    d = _blend(pair, 0.35)
    kind, row = _kind(load_scene_dict(_scene(d)))
    ref = mi.load_dict(mr._bsdf(d, {}))
    rng = np.random.default_rng(1)
    wo, wi = _dirs(300, rng), _dirs(300, rng)
    wi[:30, 2] *= -1  # transmission (the glass's) and below-the-surface directions
    f, pdf = kind.eval_pdf(np.full(300, row), wo, wi)
    ctx = mi.BSDFContext()
    want_f, want_pdf = np.zeros((300, 3)), np.zeros(300)
    for j in range(300):
        si = mi.SurfaceInteraction3f()
        si.wi = mi.Vector3f(*wo[j])
        si.sh_frame = mi.Frame3f(mi.Normal3f(0, 0, 1))
        want_f[j] = np.array(ref.eval(ctx, si, mi.Vector3f(*wi[j])))
        want_pdf[j] = ref.pdf(ctx, si, mi.Vector3f(*wi[j]))
    # rtol: our smooth plastic's diffuse lobe is within 1.2e-3 of Mitsuba's (float32) itself.
    assert np.allclose(f, want_f, rtol=2e-3, atol=1e-6), np.abs(f - want_f).max()
    assert np.allclose(pdf, want_pdf, rtol=2e-4, atol=1e-6), np.abs(pdf - want_pdf).max()


@pytest.mark.parametrize("pair", sorted(PAIRS))
def test_sampling_matches_its_pdf_and_eval(pair):
    kind, row = _kind(load_scene_dict(_scene(_blend(pair, 0.35))))
    rng = np.random.default_rng(2)
    n = 300_000
    wo = np.tile(_dirs(1, rng), (n, 1))
    m = np.full(n, row)
    s = kind.sample(m, wo, rng.random(n), rng.random((n, 2)))
    smooth = (s.pdf > 0) & ~s.delta
    f, pdf = kind.eval_pdf(m[smooth], wo[smooth], s.wi[smooth])
    assert np.allclose(pdf, s.pdf[smooth], rtol=1e-9) and np.allclose(f / pdf[:, None], s.weight[smooth], rtol=1e-9)
    # The non-delta part: pdf and eval integrated over the sphere of directions with half the
    # directions uniform, half the sampler's non-delta ones (density 1 / (8 pi) + pdf / 2).
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u = np.where(np.arange(n)[:, None] % 2 == 0, u, s.wi)
    valid = (np.arange(n) % 2 == 0) | smooth
    fu, pu = kind.eval_pdf(m, wo, u)
    q = 1.0 / (8.0 * np.pi) + 0.5 * pu
    assert abs(np.mean(np.where(valid, pu / q, 0.0)) - smooth.mean()) < 0.01
    albedo = np.mean(np.where(valid[:, None], fu / q[:, None], 0.0), 0)
    assert np.allclose(np.where(smooth[:, None], s.weight, 0.0).mean(0), albedo, rtol=0.02, atol=2e-3)


@pytest.mark.parametrize("pair,weight", [("diffuse_gold", 0.3), ("plastic_principled", 0.1),
                                         ("plastic_principled", 0.8)])
def test_render_is_the_linear_mix_of_its_bsdfs(pair, weight):
    """An opaque convex ball under a constant sky sees nothing but the sky, so its image is linear
    in its BSDF: the blend's render is (1 - w) A + w B of the two BSDFs' renders (not so for
    glass, whose inside sees the blend again). (Mitsuba 3.9's blend
    misses this by +0.64 % in red for plastic and copper at w = 0.1: it gives MIS the picked
    BSDF's pdf.)"""
    from nlnrc_style.integrators import PathTracer
    from nlnrc_style.tracing import EmbreeTracer

    def mean(bsdf, seeds):
        sc = load_scene_dict(_scene(bsdf))
        pt = PathTracer(sc, EmbreeTracer(sc))
        ims = np.stack([pt.render(64, s).images()["rgb"].mean((0, 1)) for s in seeds])
        return ims.mean(0), ims.std(0, ddof=1) / np.sqrt(len(seeds))

    a, b = PAIRS[pair]
    mb, sb = mean(_blend(pair, weight), range(6))
    ma, sa = mean(a, range(10, 16))
    mc, sc_ = mean(b, range(20, 26))
    mix = (1 - weight) * ma + weight * mc
    se = np.sqrt(sb**2 + ((1 - weight) * sa) ** 2 + (weight * sc_) ** 2)
    assert np.all(np.abs(mb - mix) < 4 * se + 1e-4 * mix), (mb, mix, se)


def test_twosided_and_mask_around_a_blend():
    two = load_scene_dict(_scene({"type": "twosided", "bsdf": _blend("diffuse_gold", 0.5)}))
    m = two.materials.names.index("ball.bsdf")
    assert two.materials.twosided[m]
    inner = {"type": "blendbsdf", "weight": 0.5, "a": {"type": "twosided", "bsdf": PAIRS["diffuse_gold"][0]},
             "b": {"type": "twosided", "bsdf": PAIRS["diffuse_gold"][1]}}
    sc = load_scene_dict(_scene(inner))
    assert sc.materials.twosided[sc.materials.names.index("ball.bsdf")]
    masked = load_scene_dict(_scene({"type": "mask", "opacity": 0.4, "bsdf": _blend("diffuse_gold", 0.5)}))
    from nlnrc_style.kernels import bsdf_kernels as K

    mm = masked.materials.names.index("ball.bsdf")
    assert masked.mat_code[mm] == K.MASKED + K.BLEND and masked.mat_prm[mm, K.MASK_SLOT] == 0.4


def test_a_textured_weight_is_a_binding_of_the_weight_slot(tmp_path):
    from PIL import Image

    Image.fromarray(np.full((4, 4, 3), 128, np.uint8)).save(tmp_path / "w.png")
    d = _blend("diffuse_gold", {"type": "bitmap", "filename": str(tmp_path / "w.png")})
    sc = load_scene_dict(_scene(d))
    m = sc.materials.names.index("ball.bsdf")
    (b,) = sc.materials.bindings[m]
    assert (b.slot, b.nch) == (0, 1)
    assert np.isclose(sc.mat_prm[m, 0], ((128 / 255 + 0.055) / 1.055) ** 2.4, rtol=1e-3)  # the mean stands in


@pytest.mark.parametrize("bsdf,match", [
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"}}, "exactly two nested BSDFs, got 1"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"}, "b": {"type": "diffuse"},
      "c": {"type": "diffuse"}}, "exactly two nested BSDFs, got 3"),
    ({"type": "blendbsdf", "a": {"type": "diffuse"}, "b": {"type": "diffuse"}},
     r"ball\.bsdf: missing required parameter 'weight' of plugin 'blendbsdf'"),
    ({"type": "blendbsdf", "weight": 1.5, "a": {"type": "diffuse"}, "b": {"type": "diffuse"}},
     r"ball\.bsdf\.weight.*must be"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
      "b": {"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"}, "b": {"type": "diffuse"}}},
     r"ball\.bsdf\.b: a blendbsdf inside a blendbsdf"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
      "b": {"type": "mask", "opacity": 0.5, "bsdf": {"type": "diffuse"}}}, r"ball\.bsdf\.b: a mask inside"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
      "b": {"type": "normalmap", "normalmap": [0.5, 0.5, 1.0], "bsdf": {"type": "diffuse"}}},
     r"ball\.bsdf\.b: a bump or normal map inside a blendbsdf"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
      "b": {"type": "twosided", "bsdf": {"type": "diffuse"}}}, "both be twosided or neither"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"}, "b": {"type": "diffuse"}, "tint": 1.0},
     r"unknown parameter 'tint' of 'blendbsdf'"),
])
def test_bad_blends_fail_in_one_line(bsdf, match):
    with pytest.raises(ConfigError, match=match) as e:
        load_scene_dict(_scene(bsdf))
    assert "\n" not in str(e.value)


def test_textured_nested_bsdfs_get_rows_of_their_own_at_each_hit():
    """A blend of textured BSDFs: at a hit, rows r + 1 and r + 2 are its nested BSDFs' own
    textured rows (as they are where they stand alone), the blend's row names them, and its
    albedo is theirs mixed by the (textured) weight."""
    from nlnrc_style.kernels import bsdf_kernels as K
    from nlnrc_style.kernels import texture_kernels as TK

    a = {"type": "roughplastic", "alpha": 0.2, "diffuse_reflectance": {"type": "checkerboard", "to_uv": {"scale": 3}}}
    b = {"type": "roughconductor", "material": "Cu", "alpha": {"type": "checkerboard", "color0": 0.05,
                                                             "color1": 0.4, "to_uv": {"scale": 5}}}
    w = {"type": "checkerboard", "color0": 0.2, "color1": 0.9, "to_uv": {"scale": 2}}
    sc = load_scene_dict({**_scene({"type": "blendbsdf", "weight": w, "a": a, "b": b}), "pa": {
        "type": "sphere", "center": [5, 0, 0], "bsdf": copy.deepcopy(a)}, "pb": {
        "type": "sphere", "center": [-5, 0, 0], "bsdf": copy.deepcopy(b)}})
    names = sc.materials.names
    m, ma, mb = names.index("ball.bsdf"), names.index("pa.bsdf"), names.index("pb.bsdf")
    tx = sc.mats.tex
    assert tx.mat_tex[m, 3] == 3
    rng = np.random.default_rng(2)
    for u, v in rng.random((40, 2)):
        out = np.zeros((3, K.NPARAM))
        alb = TK.textured_row(m, u, v, sc.mat_prm, out, 0, tx.mat_tex, tx.bind, tx.meta, tx.data, sc.mat_albedo)
        assert out[0, 2] == 1 and out[0, 4] == 2 and out[0, 1] == K.ROUGHPLASTIC and out[0, 3] == K.ROUGHCONDUCTOR
        for k, mk in ((1, ma), (2, mb)):
            own = np.zeros((1, K.NPARAM))
            ak = TK.textured_row(mk, u, v, sc.mat_prm, own, 0, tx.mat_tex, tx.bind, tx.meta, tx.data, sc.mat_albedo)
            n = tx.mat_tex[mk, 2]
            np.testing.assert_array_equal(out[k, :n], own[0, :n])
            if k == 1:
                a1 = np.array(ak)
            else:
                a2 = np.array(ak)
        wt = out[0, 0]
        assert wt in (pytest.approx(0.2), pytest.approx(0.9))
        np.testing.assert_allclose(alb, (1 - wt) * a1 + wt * a2, rtol=1e-12)
        assert TK.textured_albedo(m, u, v, tx.mat_tex, tx.bind, tx.meta, tx.data, sc.mat_albedo,
                                  sc.mat_prm) == pytest.approx(alb)
