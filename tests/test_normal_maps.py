"""Normal and bump maps (Mitsuba 3.9's ``normalmap`` and ``bumpmap``): the perturbed BSDF's eval
and pdf against Mitsuba's, direction by direction, for a constant normal, a bump map's gradient
on arbitrary surface geometry and both orders of a ``twosided``; its sampling against its own
eval and pdf; and the loader's errors. Images: tests/test_mitsuba_parity.py (``normalmap*`` and
``bumpmap*`` cases)."""

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.kernels import bsdf_kernels as K
from nlnrc_style.kernels import texture_kernels as TK
from nlnrc_style.scene.loader import load_scene_dict

INNER = {
    "diffuse": {"type": "diffuse", "reflectance": [0.3, 0.6, 0.2]},
    "roughplastic": {"type": "roughplastic", "alpha": 0.3, "distribution": "ggx"},
    "roughconductor": {"type": "roughconductor", "alpha_u": 0.1, "alpha_v": 0.3, "distribution": "ggx"},
}
FLAGS = [(True, True), (True, False), (False, True), (False, False)]


def _mi():
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    return mi


def _mi_bsdf(d):
    """Our BSDF dict as Mitsuba's (colours as rgb spectra)."""
    out = dict(d)
    for k in ("reflectance",):
        if k in out:
            out[k] = {"type": "rgb", "value": out[k]}
    return out


def _scene(bsdf, **shape):
    return {"type": "scene", "s": {"type": "rectangle", "bsdf": bsdf, **shape}, "l": {"type": "constant"},
            "c": {"type": "perspective"}}


def _material(sc, name="s.bsdf"):
    m = sc.materials.names.index(name)
    return m, sc.mat_code[m], sc.mat_prm[m:m + 1].copy()


def _perturbed(prm, normal, back=False, frame=None):
    """Row 0 of ``prm`` as a normal-mapped hit leaves it: the map's 2 c - 1 = ``normal`` finished
    by TK.perturb_row for a hit with stored frame rows ``frame`` (``back``: flipped)."""
    prm[0, K.PN_SLOT:K.PN_SLOT + 3] = normal
    s, t, n = (tuple(float(x) for x in r) for r in (np.eye(3) if frame is None else frame))
    TK.perturb_row(prm, 0, back, 0, 0, 0.0, 0.0, 0.0, s, t, n, n, np.zeros((1, 3, 3)), np.zeros((1, 3, 2)),
                   np.zeros(1, np.int64), np.zeros((1, 12)))
    return prm


def _dirs(n, rng):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _mitsuba_eval(bsdf, si_setup, wo, wi):
    """Mitsuba's eval (n, 3) and pdf (n,) with si.wi = wo[j] (toward the viewer) and the light
    direction wi[j], on an interaction set up by ``si_setup(si)``."""
    mi = _mi()
    import drjit as dr

    ctx = mi.BSDFContext()
    f, p = np.zeros((len(wo), 3)), np.zeros(len(wo))
    for j in range(len(wo)):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si_setup(si)
        si.wi = si.sh_frame.to_local(mi.Vector3f(*wo[j]))
        w = si.sh_frame.to_local(mi.Vector3f(*wi[j]))
        f[j] = np.array(bsdf.eval(ctx, si, w))
        p[j] = float(bsdf.pdf(ctx, si, w))
    return f, p


def _close(ours, want, tol=2e-5):
    scale = np.maximum(np.abs(want).max(axis=-1, keepdims=True) if want.ndim > 1 else np.abs(want), 1e-3)
    np.testing.assert_allclose(ours / scale, want / scale, atol=tol)


@pytest.mark.parametrize("inner", sorted(INNER))
@pytest.mark.parametrize("flip, shadow", FLAGS)
def test_normalmap_eval_is_mitsubas(inner, flip, shadow):
    """A constant tilted normal: every direction pair's eval and pdf equal Mitsuba's (float32)."""
    mi = _mi()
    c = [0.3, 0.65, 0.9]
    opts = {"flip_invalid_normals": flip, "use_shadowing_function": shadow}
    sc = load_scene_dict(_scene({"type": "normalmap", "normalmap": c, "bsdf": INNER[inner], **opts}))
    m, code, prm = _material(sc)
    assert code == K.PERTURBED + sc.mat_code[sc.materials.names.index("s.bsdf.bsdf")]
    _perturbed(prm, 2.0 * np.array(c) - 1.0)
    ref = mi.load_dict({"type": "normalmap", "normalmap": {"type": "rgb", "value": c},
                        "bsdf": _mi_bsdf(INNER[inner]), **opts})
    rng = np.random.default_rng(7)
    wo, wi = _dirs(300, rng), _dirs(300, rng)
    wo[:, 2] = np.abs(wo[:, 2])

    def setup(si):
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        si.n = mi.Vector3f(0, 0, 1)
        si.dp_du, si.dp_dv = mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0)

    f_m, p_m = _mitsuba_eval(ref, setup, wo, wi)
    f, p = K.eval_pdf_batch(np.full(300, code), np.repeat(prm, 300, axis=0), wo, wi)
    assert np.count_nonzero(p_m) > 50 and np.count_nonzero(p_m == 0.0) > 50  # both sides of the tilt
    _close(f, f_m)
    _close(p, p_m)


def _bump_scene(tmp_path, inner, scale, **opts):
    import OpenEXR

    rng = np.random.default_rng(11)
    h = rng.random((6, 9)).astype(np.float32)
    path = str(tmp_path / "h.exr")
    with OpenEXR.File({"type": OpenEXR.scanlineimage}, {"RGB": np.repeat(h[..., None], 3, axis=2)}) as f:
        f.write(path)
    d = _scene({"type": "bumpmap", "scale": scale, "bsdf": INNER[inner], **opts,
                "heights": {"type": "bitmap", "filename": path, "raw": True, "to_uv": {"scale": [1.5, 0.7, 1]}}})
    return d, h


def _frame(n, dpdu):
    s = dpdu - n * (n @ dpdu)
    s /= np.linalg.norm(s)
    return s, np.cross(n, s)


@pytest.mark.parametrize("inner", ["diffuse", "roughconductor"])
@pytest.mark.parametrize("back", [False, True])
def test_bumpmap_eval_is_mitsubas(tmp_path, inner, back):
    """A bump map over a triangle with oblique dp/du, dp/dv and a shading normal tilted from the
    geometric one: our bumped frame (perturb_row from the triangle's uv map and the bitmap's
    gradient) gives Mitsuba's eval and pdf at every direction pair, hit from either side of a
    twosided material (``back``: the stored frame is flipped)."""
    mi = _mi()
    d, h = _bump_scene(tmp_path, inner, 0.05)
    if back:
        d["s"]["bsdf"] = {"type": "twosided", "bsdf": d["s"]["bsdf"]}
    sc = load_scene_dict(d)
    m, code, prm = _material(sc)
    tx = sc.mats.tex
    rng = np.random.default_rng(5)
    dpdu, dpdv = np.array([0.9, 0.2, 0.1]), np.array([-0.3, 1.1, 0.25])
    ng = np.cross(dpdu, dpdv)
    ng /= np.linalg.norm(ng)
    ns = ng + np.array([0.15, -0.1, 0.05])
    ns /= np.linalg.norm(ns)
    tri_p = np.array([[[0.0, 0.0, 0.0], dpdu, dpdv]])
    tri_uv = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]])
    uv = (0.37, 0.58)
    # Our side: the textured row (the scaled gradient) and the perturbed normal in the stored frame.
    row = np.zeros((1, K.NPARAM))
    TK.textured_row(m, uv[0], uv[1], sc.mat_prm, row, 0, tx.mat_tex, tx.bind, tx.meta, tx.data, sc.mat_albedo)
    n_st = -ns if back else ns
    s, t = _frame(n_st, dpdu)
    TK.perturb_row(row, 0, back, 0, 0, 0.0, 0.0, 0.0, tuple(s), tuple(t), tuple(n_st), tuple(ng), tri_p, tri_uv,
                   np.zeros(1, np.int64), np.zeros((1, 12)))
    ref = mi.load_dict({"type": "bumpmap", "scale": 0.05, "bsdf": _mi_bsdf(INNER[inner]),
                        "heights": {"type": "bitmap", "data": mi.TensorXf(h[..., None]), "raw": True,
                                    "to_uv": mi.ScalarTransform4f().scale([1.5, 0.7, 1])}})
    if back:
        ref = mi.load_dict({"type": "twosided", "bsdf": ref})
    s_m, t_m = _frame(ns, dpdu)

    def setup(si):
        si.sh_frame = mi.Frame3f(mi.Vector3f(*s_m), mi.Vector3f(*t_m), mi.Vector3f(*ns))
        si.n = mi.Vector3f(*ng)
        si.dp_du, si.dp_dv = mi.Vector3f(*dpdu), mi.Vector3f(*dpdv)
        si.uv = mi.Point2f(*uv)

    wo, wi = _dirs(300, rng), _dirs(300, rng)
    wo *= np.sign(wo @ n_st)[:, None]  # the viewer on the stored normal's side
    f_m, p_m = _mitsuba_eval(ref, setup, wo, wi)
    F = np.stack([s, t, n_st])
    f, p = K.eval_pdf_batch(np.full(300, code), np.repeat(row, 300, axis=0), wo @ F.T, wi @ F.T)
    assert np.count_nonzero(p_m) > 50
    _close(f, f_m, 1e-4)  # Mitsuba builds the bumped frame in float32
    _close(p, p_m, 1e-4)


@pytest.mark.parametrize("inside", [False, True])
def test_twosided_order_is_mitsubas_from_the_back(inside):
    """twosided(normalmap(x)) and normalmap(twosided(x)) differ seen from the back; both are
    Mitsuba's (the stored frame flipped, the normal restated by perturb_row)."""
    mi = _mi()
    c = [0.25, 0.7, 0.85]
    nm = {"type": "normalmap", "normalmap": c}
    inner = INNER["roughconductor"]
    ours = {**nm, "bsdf": {"type": "twosided", "bsdf": inner}} if inside else {"type": "twosided",
                                                                               "bsdf": {**nm, "bsdf": inner}}
    sc = load_scene_dict(_scene(ours))
    m, code, prm = _material(sc)
    assert bool(int(prm[0, K.PFLAG_SLOT]) & K.PFLAG_TWOSIDED_IN) == inside
    F = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # the stored (flipped) frame
    _perturbed(prm, 2.0 * np.array(c) - 1.0, back=True, frame=F)
    mnm = {**nm, "normalmap": {"type": "rgb", "value": c}}
    mref = {**mnm, "bsdf": {"type": "twosided", "bsdf": inner}} if inside else {"type": "twosided",
                                                                                "bsdf": {**mnm, "bsdf": inner}}
    ref = mi.load_dict(mref)
    rng = np.random.default_rng(3)
    wo, wi = _dirs(300, rng), _dirs(300, rng)
    wo[:, 2] = -np.abs(wo[:, 2])  # from the back

    def setup(si):
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        si.n = mi.Vector3f(0, 0, 1)

    f_m, p_m = _mitsuba_eval(ref, setup, wo, wi)
    f, p = K.eval_pdf_batch(np.full(300, code), np.repeat(prm, 300, axis=0), wo @ F.T, wi @ F.T)
    assert np.count_nonzero(p_m) > 50
    _close(f, f_m)
    _close(p, p_m)


@pytest.mark.parametrize("inner", sorted(INNER))
def test_sampling_matches_eval_and_pdf(inner):
    """A perturbed BSDF's samples carry eval / pdf and the pdf eval_pdf gives; none lies on
    opposite sides of the two frames, and failed samples have zero weight."""
    sc = load_scene_dict(_scene({"type": "normalmap", "normalmap": [0.2, 0.6, 0.8], "bsdf": INNER[inner]}))
    m, code, prm = _material(sc)
    _perturbed(prm, [-0.6, 0.2, 0.6])
    rng = np.random.default_rng(9)
    n = 4000
    wo = _dirs(n, rng)
    wo[:, 2] = np.abs(wo[:, 2])
    codes, prms = np.full(n, code), np.repeat(prm, n, axis=0)
    wi, weight, pdf, delta, _ = K.sample_batch(codes, prms, wo, rng.random(n), rng.random((n, 2)))
    ok = weight.max(axis=1) > 0.0
    assert ok.mean() > 0.3 and not delta.any()
    f, p = K.eval_pdf_batch(codes[ok], prms[ok], wo[ok], wi[ok])
    np.testing.assert_allclose(pdf[ok], p, rtol=1e-9)
    np.testing.assert_allclose(weight[ok] * pdf[ok, None], f, rtol=1e-9, atol=1e-12)
    pn = np.tile(np.array([-0.6, 0.2, 0.6]) / np.linalg.norm([-0.6, 0.2, 0.6]), (n, 1))
    flip = wo[:, 2] * np.einsum("ij,ij->i", wo, pn) <= 0.0  # flip_invalid_normals (the default)
    pn[flip, :2] *= -1.0
    assert flip.any() and np.all(wi[ok, 2] * np.einsum("ij,ij->i", wi[ok], pn[ok]) > 0.0)


def test_loader_builds_both_maps_and_wrappers(tmp_path):
    """The adapters compose with mask and twosided in either order and keep the nested BSDF's
    textures; a map's material is anisotropic (its frame follows dp/du) and always textured."""
    d, _ = _bump_scene(tmp_path, "diffuse", 2.0, use_shadowing_function=False)
    d["s"]["bsdf"] = {"type": "mask", "opacity": 0.7, "bsdf": {"type": "twosided", "bsdf": d["s"]["bsdf"]}}
    sc = load_scene_dict(d)
    m = sc.materials.names.index("s.bsdf")
    assert sc.mat_code[m] == K.MASKED + K.PERTURBED + K.DIFFUSE
    assert int(sc.mat_prm[m, K.PFLAG_SLOT]) == K.PFLAG_FLIP | K.PFLAG_BUMP
    assert sc.mat_aniso[m] and sc.materials.twosided[m] and sc.mats.tex.mat_tex[m, 1] == 1
    assert sc.perturbed
    nm = {"type": "normalmap", "normalmap": [0.5, 0.5, 1.0],
          "bsdf": {"type": "diffuse", "reflectance": {"type": "checkerboard"}}}
    sc = load_scene_dict(_scene(nm))
    m = sc.materials.names.index("s.bsdf")
    assert sc.mats.tex.mat_tex[m, 1] == 2  # the checkerboard and the normal
    assert not load_scene_dict(_scene({"type": "diffuse"})).perturbed
    # a twosided reached through a reference is inside the map too
    d = _scene({"type": "normalmap", "normalmap": [0.5, 0.5, 1.0], "bsdf": {"type": "ref", "id": "paper"}})
    d["paper"] = {"type": "twosided", "bsdf": {"type": "diffuse"}}
    sc = load_scene_dict(d)
    m = sc.materials.names.index("s.bsdf")
    assert int(sc.mat_prm[m, K.PFLAG_SLOT]) & K.PFLAG_TWOSIDED_IN and sc.materials.twosided[m]
    # a bump map's heights by reference to a top-level texture (as Mitsuba's XML <ref id=.../>)
    d, _ = _bump_scene(tmp_path, "diffuse", 0.5)
    d["heights"] = d["s"]["bsdf"].pop("heights")
    d["s"]["bsdf"]["h"] = {"type": "ref", "id": "heights"}
    sc = load_scene_dict(d)
    m = sc.materials.names.index("s.bsdf")
    assert sc.mat_code[m] == K.PERTURBED + K.DIFFUSE and sc.mats.tex.bind[sc.mats.tex.mat_tex[m, 0], 3] == TK.MODE_GRAD


@pytest.mark.parametrize("bsdf, msg", [
    ({"type": "normalmap", "bsdf": {"type": "diffuse"}}, "needs its 'normalmap'"),
    ({"type": "normalmap", "normalmap": [0.5, 0.5, 1], "bsdf": {"type": "diffuse"}, "scale": 2},
     "unknown parameter 'scale'"),
    ({"type": "normalmap", "normalmap": [0.5, 0.5, 1]}, "exactly one nested BSDF, got 0"),
    ({"type": "normalmap", "normalmap": [0.5, 0.5, 1], "a": {"type": "diffuse"}, "b": {"type": "diffuse"}},
     "exactly one nested BSDF, got 2"),
    ({"type": "normalmap", "normalmap": [0.5, 0.5, 1], "flip_invalid_normals": "maybe", "bsdf": {"type": "diffuse"}},
     "flip_invalid_normals"),
    ({"type": "bumpmap", "bsdf": {"type": "diffuse"}}, "exactly one nested texture"),
    ({"type": "bumpmap", "t": {"type": "checkerboard"}, "bsdf": {"type": "diffuse"}}, "must be a bitmap"),
    ({"type": "normalmap", "normalmap": [0.5, 0.5, 1],
      "bsdf": {"type": "normalmap", "normalmap": [0.5, 0.5, 1], "bsdf": {"type": "diffuse"}}}, "inside a normalmap"),
    ({"type": "blendbsdf", "weight": 0.5, "a": {"type": "diffuse"},
      "b": {"type": "normalmap", "normalmap": [0.5, 0.5, 1], "bsdf": {"type": "diffuse"}}}, "inside a blendbsdf"),
])
def test_bad_maps_fail_in_one_line(bsdf, msg):
    with pytest.raises(ConfigError) as e:
        load_scene_dict(_scene(bsdf))
    assert msg in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("normal", [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0),
                                    (1e-300, 0.0, 1e-300), (3e10, -2e10, 1.0), (0.6, 0.8, 1e-12)])
@pytest.mark.parametrize("inner", ["roughplastic", "roughconductor"])
def test_degenerate_normals_stay_finite(normal, inner):
    """A texel of (0.5, 0.5, 0.5) (a zero normal), a normal along the unperturbed tangent or
    against the surface, tiny and huge ones, with grazing and exactly tangent directions: eval,
    pdf and samples are finite (Mitsuba would give NaN for the zero normal; we keep the
    unperturbed frame)."""
    sc = load_scene_dict(_scene({"type": "normalmap", "normalmap": [0.5, 0.5, 1.0], "bsdf": INNER[inner]}))
    m, code, prm = _material(sc)
    _perturbed(prm, list(normal))
    if normal == (0.0, -1.0, 0.0):
        prm[0, K.PTAN_SLOT:K.PTAN_SLOT + 3] = 0.0  # a bump map's zero dp/du as the tangent hint
    rng = np.random.default_rng(1)
    n = 2000
    wo, wi = _dirs(n, rng), _dirs(n, rng)
    wo[:100, 2] = 0.0  # tangent views
    wi[100:200, 2] = 1e-9  # grazing lights
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    codes, prms = np.full(n, code), np.repeat(prm, n, axis=0)
    f, p = K.eval_pdf_batch(codes, prms, wo, wi)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(p)) and np.all(f >= 0.0) and np.all(p >= 0.0)
    w, wt, pdf, _, _ = K.sample_batch(codes, prms, wo, rng.random(n), rng.random((n, 2)))
    assert np.all(np.isfinite(w)) and np.all(np.isfinite(wt)) and np.all(np.isfinite(pdf))
