"""Textures against Mitsuba 3 (``scalar_rgb``): texture lookups, texture coordinates at hits, and
textured parameter rows; bad texture input fails in one line.

Renders of textured scenes against Mitsuba's are cases of ``test_mitsuba_parity.py``.
"""

from __future__ import annotations

import copy
import os

import mitsuba_ref as mr  # tests/ is on sys.path (rootdir conftest)
import numpy as np
import pytest
from PIL import Image

from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators.vertex import interpolate_uv
from nlnrc_style.kernels import texture_kernels as TK
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.textures import parse_texture
from nlnrc_style.tracing import EmbreeTracer


@pytest.fixture(scope="module")
def image(tmp_path_factory):
    """A 5 x 7 8-bit RGB image of random texels (odd sizes catch swapped axes)."""
    rng = np.random.default_rng(3)
    px = rng.integers(0, 256, size=(5, 7, 3), dtype=np.uint8)
    path = str(tmp_path_factory.mktemp("tex") / "noise.png")
    Image.fromarray(px).save(path)
    return path


def _mitsuba_eval(mi, tex_dict, uv):
    t = mi.load_dict(tex_dict)
    si = mi.SurfaceInteraction3f()
    out, lum = [], []
    for u, v in uv:
        si.uv = mi.Point2f(float(u), float(v))
        out.append(np.array(t.eval(si)))
        lum.append(float(t.eval_1(si)))
    return np.array(out), np.array(lum)


def _ours_eval(tex_dict, uv, base_dir="."):
    """(RGB, one-channel value) lookups of a texture at uv, as the kernels make them."""
    tex = parse_texture(tex_dict, "t", base_dir)
    meta = tex.meta_row(0)[None]
    data = np.ascontiguousarray(tex.img.reshape(-1) if tex.img is not None else np.zeros(1), np.float32)
    t = np.zeros(len(uv), np.int64)
    rgb = TK.eval_textures(t, uv[:, 0].copy(), uv[:, 1].copy(), meta, data)
    one = TK.eval_textures(t, uv[:, 0].copy(), uv[:, 1].copy(), meta, data, True)
    return rgb, one @ np.array(TK.LUM)


@pytest.mark.parametrize("filt", ["bilinear", "nearest"])
@pytest.mark.parametrize("wrap", ["repeat", "mirror", "clamp"])
@pytest.mark.parametrize("raw", [False, True])
def test_bitmap_lookups_match_mitsuba(image, filt, wrap, raw):
    mi = mr.mitsuba()
    rng = np.random.default_rng(7)
    uv = rng.uniform(-1.7, 2.6, size=(300, 2))
    d = {"type": "bitmap", "filename": image, "filter_type": filt, "wrap_mode": wrap, "raw": raw}
    ref, ref_lum = _mitsuba_eval(mi, d, uv)
    ours, ours_lum = _ours_eval(d, uv)
    # Nearest lookups exactly on a texel edge may round either way in float32: allow a few.
    bad = np.abs(ours - ref).max(axis=1) > 2e-5
    assert bad.mean() <= (0.02 if filt == "nearest" else 0.0), (ours[bad][:3], ref[bad][:3])
    assert np.abs(ours_lum - ref_lum)[~bad].max() < 2e-5


def test_to_uv_and_checkerboard_match_mitsuba(image):
    mi = mr.mitsuba()
    rng = np.random.default_rng(8)
    uv = rng.uniform(-1.0, 2.0, size=(300, 2))
    to_uv = [{"translate": [0.3, -0.2, 0]}, {"rotate": {"axis": [0, 0, 1], "angle": 30}}, {"scale": [3, 2, 1]}]
    for d in ({"type": "checkerboard", "color0": [0.9, 0.1, 0.2], "color1": 0.3, "to_uv": to_uv},
              {"type": "bitmap", "filename": image, "to_uv": to_uv}, {"type": "checkerboard"}):
        md = copy.deepcopy(d)
        md.pop("to_uv", None)
        if "to_uv" in d:
            md["to_uv"] = mr._to_transform(d["to_uv"])
        for k in ("color0", "color1"):
            if k in md:
                md[k] = mr._spectrum(md[k])
        ref, ref_one = _mitsuba_eval(mi, md, uv)
        ours, ours_one = _ours_eval(d, uv)
        assert np.abs(ours - ref).max() < 2e-5, d["type"]
        # One-channel lookups (roughness, opacity): Mitsuba 3.9 swaps a checkerboard's colours.
        assert np.abs(ours_one - ref_one).max() < 2e-5, d["type"]


def _uv_scene(shape: dict) -> dict:
    return {"type": "scene", "s": shape,
            "cam": {"type": "perspective", "to_world": {"lookat": {"origin": [0, 0, 5], "target": [0, 0, 0]}}}}


def _write_uv_meshes(tmp_path):
    obj = tmp_path / "q.obj"
    obj.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0.1 0.2\nvt 0.9 0.1\nvt 0.8 0.7\nvt 0.2 0.95\n"
                   "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    ply = tmp_path / "q.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                   "property float u\nproperty float v\nelement face 2\nproperty list uchar int vertex_indices\n"
                   "end_header\n-1 -1 0 0.1 0.2\n1 -1 0 0.9 0.1\n1 1 0 0.8 0.7\n-1 1 0 0.2 0.95\n3 0 1 2\n3 0 2 3\n")
    return str(obj), str(ply)


def _texture_rows(sc, tri, b1, b2, p):
    """TK.texture_rows of hits on material 0 (no perturbed materials: any frame will do)."""
    n = len(tri)
    frame = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    return TK.texture_rows(tri, b1, b2, p, np.zeros(n, np.int64), sc.mats, frame, np.tile([0.0, 0.0, 1.0], (n, 1)),
                           np.zeros(n, bool), sc.geo.tri_p)


def test_hit_texture_coordinates_match_mitsuba(tmp_path):
    """uv at ray hits: meshes with and without uv (OBJ's v is flipped, as Mitsuba reads it), the
    analytic sphere (rotated, scaled and moved), the disk, the rectangle and the cube."""
    mi = mr.mitsuba()
    obj, ply = _write_uv_meshes(tmp_path)
    tw = [{"translate": [0.1, -0.2, 0.3]}, {"rotate": {"axis": [0.6, 0.8, 0], "angle": 40}}, {"scale": 0.9}]
    shapes = {"obj": {"type": "obj", "filename": obj, "to_world": tw},
              "ply": {"type": "ply", "filename": ply, "to_world": tw},
              "sphere": {"type": "sphere", "center": [0.2, -0.1, 0.0], "radius": 0.8, "to_world": tw},
              "sphere_flipped": {"type": "sphere", "flip_normals": True, "to_world": tw},
              "disk": {"type": "disk",
                       "to_world": [{"rotate": {"axis": [0, 1, 0], "angle": 25}}, {"scale": [1.2, 0.8, 1]}]},
              "rectangle": {"type": "rectangle", "to_world": tw},
              "cube": {"type": "cube", "to_world": [{"rotate": {"axis": [0.8, 0, 0.6], "angle": 50}}, {"scale": 0.7}]}}
    rng = np.random.default_rng(2)
    n = 400
    o = np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n), np.full(n, 5.0)])
    dirs = np.tile([0.0, 0.0, -1.0], (n, 1))
    for name, shape in shapes.items():
        sc = load_scene_dict(_uv_scene(shape))
        hits = EmbreeTracer(sc).intersect(o.astype(np.float32), dirs.astype(np.float32))
        ok = hits.tri >= 0
        assert ok.sum() > 40, name
        p = o[ok] + hits.t[ok, None] * dirs[ok]
        ours = interpolate_uv(sc, hits.tri[ok], hits.u[ok], hits.v[ok], p)
        ms = mi.load_dict(mr.to_mitsuba(_uv_scene(shape)))
        ref = []
        for oi in o[ok]:
            si = ms.ray_intersect(mi.Ray3f(mi.Point3f(*oi), mi.Vector3f(0, 0, -1)))
            assert si.is_valid(), name
            ref.append(np.array(si.uv))
        ref = np.array(ref)
        err = np.abs(ours - ref)
        if name in ("sphere", "sphere_flipped", "disk"):
            err = np.minimum(err, np.abs(1.0 - err))  # u = 0 and u = 1 are the same seam
        # Spheres are traced as tessellations: the hit lies up to the sagitta off the true surface.
        tol = 2e-3 if "sphere" in name else 1e-4
        assert err.max() < tol, (name, err.max())


def test_textured_rows_follow_the_texture(image):
    """A textured plastic's row at a hit: diffuse = texture / (1 - F_dr), albedo = texture, the
    specular sampling weight from the texture's mean (as Mitsuba); without textures the row is the
    material's."""
    tex = {"type": "bitmap", "filename": image, "filter_type": "nearest"}
    sc = load_scene_dict(_uv_scene({"type": "rectangle", "bsdf": {"type": "plastic", "diffuse_reflectance": tex}}))
    img = parse_texture(tex, "t", ".").img
    mean = img.reshape(-1, 3).mean(0)
    m = 0
    nm = len(sc.mats.code)
    tri = np.zeros(3, np.int64)
    # Rectangle triangle 0 = corners 0, 1, 2: (b1, b2) -> p and uv = ((x + 1) / 2, (y + 1) / 2).
    b1 = np.array([0.3, 0.6, 0.1])
    b2 = np.array([0.2, 0.3, 0.05])
    P = sc.tri_p[0]
    p = (1 - b1 - b2)[:, None] * P[0] + b1[:, None] * P[1] + b2[:, None] * P[2]
    row, code, prm, smooth, albedo = _texture_rows(sc, tri, b1, b2, p)
    assert list(row) == [nm, nm + 1, nm + 2]
    uv = (p[:, :2] + 1.0) / 2.0
    texel = img[np.minimum((uv[:, 1] * 5).astype(int), 4), np.minimum((uv[:, 0] * 7).astype(int), 6)]
    from nlnrc_style.microfacet import fresnel_diffuse_reflectance

    f = float(fresnel_diffuse_reflectance(1.0 / sc.mat_prm[m, 0]))
    np.testing.assert_allclose(prm[row, 1:4], texel / (1.0 - f), rtol=1e-6)
    np.testing.assert_allclose(albedo[row], texel, rtol=1e-6)
    sw = sc.mat_prm[m, 7]
    assert np.all(prm[row, 7] == sw)
    np.testing.assert_allclose(sw, 1.0 / (mean.mean() + 1.0), rtol=1e-6)
    # Untextured: the material's own row.
    sc2 = load_scene_dict(_uv_scene({"type": "rectangle", "bsdf": {"type": "plastic"}}))
    row2, *_ = _texture_rows(sc2, tri, b1, b2, p)
    assert list(row2) == [0, 0, 0]


@pytest.mark.parametrize("bad, msg", [
    ({"type": "bitmap"}, "needs a 'filename'"),
    ({"type": "bitmap", "filename": "missing.png"}, "texture file not found"),
    ({"type": "bitmap", "filename": "NOISE", "wrap_mode": "wrap"}, "must be one of repeat, mirror, clamp"),
    ({"type": "bitmap", "filename": "NOISE", "filter": "nearest"}, "unknown parameter 'filter'"),
    ({"type": "checkerboard", "color0": [1, 2]}, "list of 3 floats"),
])
def test_bad_textures_fail_in_one_line(image, bad, msg):
    bad = {k: (image if v == "NOISE" else v) for k, v in bad.items()}
    with pytest.raises(ConfigError, match=msg) as e:
        load_scene_dict(_uv_scene({"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": bad}}))
    assert "\n" not in str(e.value) and "reflectance" in str(e.value)


def test_texture_where_mitsuba_takes_none_fails(image, tmp_path):
    tex = {"type": "bitmap", "filename": image}
    with pytest.raises(ConfigError, match="'int_ior' of 'dielectric' cannot take a texture"):
        load_scene_dict(_uv_scene({"type": "rectangle", "bsdf": {"type": "dielectric", "int_ior": tex}}))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(ConfigError, match="cannot read the texture"):
        load_scene_dict(_uv_scene({"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": {
            "type": "bitmap", "filename": str(bad)}}}))


def test_top_level_texture_by_reference(image):
    d = _uv_scene({"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": {"type": "ref", "id": "tex"}}})
    d["tex"] = {"type": "bitmap", "filename": os.path.basename(image)}
    sc = load_scene_dict(d, base_dir=os.path.dirname(image))
    assert sc.textured and sc.mats.tex.mat_tex[0, 1] == 1


# -- textured hits on every route ----------------------------------------------------------------
def _tree(scene, styles, bindings, inner=(1,)):
    from nlnrc_style.integrators import PathTreeIntegrator
    from nlnrc_style.run_config import ExactConfig
    from nlnrc_style.styles import make_style
    from nlnrc_style.styles.binding import BindingSpec, StyleSet

    st = {k: make_style(v, f"styles.{k}", k) for k, v in styles.items()}
    ss = StyleSet(scene, st, [BindingSpec(**b) for b in bindings], None)
    return PathTreeIntegrator(scene, EmbreeTracer(scene), ss, ExactConfig(inner_samples=list(inner)))


def _stats(render, seeds):
    ims = np.stack([render(sd) for sd in seeds])
    return ims.mean(0), ims.std(0, ddof=1) / np.sqrt(len(seeds))


def _textured_cornell(cornell_dict, image, **kw):
    from conftest import cornell

    d = copy.deepcopy(cornell_dict)
    d["white"] = {"type": "diffuse", "reflectance": {"type": "bitmap", "filename": image, "to_uv": {"scale": 2}}}
    d["red"] = {"type": "plastic", "diffuse_reflectance": {"type": "checkerboard", "color0": [0.8, 0.1, 0.1],
                                                           "to_uv": {"scale": 3}}}
    d["green"] = {"type": "roughconductor", "material": "Cu", "alpha": {"type": "checkerboard", "color0": 0.05,
                                                                         "color1": 0.4}}
    return cornell(d, **kw)


def test_textured_hits_agree_on_the_fused_and_general_routes(cornell_dict, image):
    """A cel-styled path tree over textured walls: its children traced in worker parts (the fused
    kernels' scratch row) and through the general route (textured rows of each batch) give the
    same image (the albedo AOV is checked by the next test)."""
    s = _textured_cornell(cornell_dict, image, width=6, height=5, spp=2, max_depth=5, rr_depth=2)
    assert s.textured
    styles = {"c": {"type": "cel"}}
    binds = [{"bsdf": b, "style": "c", "then": "disable"} for b in ("white", "red", "green")]
    fused = _tree(s, styles, binds, inner=(8,)).render(2, 7).images()
    general = _tree(s, styles, binds, inner=(8,))
    general.fuse_plain_children = False
    ref = general.render(2, 7).images()
    assert np.count_nonzero(ref["rgb"]) > 0.5 * ref["rgb"].size
    assert np.allclose(fused["rgb"], ref["rgb"], rtol=1e-9, atol=1e-12)


def test_textured_exact_render_reproduces_the_plain_tracer(cornell_dict, image):
    """Identity styles at every vertex (the general route, textured rows) against the plain
    tracer (the fused kernel's scratch row): the same expectation, and the same albedo AOV."""
    from nlnrc_style.integrators import PathTracer

    s = _textured_cornell(cornell_dict, image, width=8, height=8, spp=1, max_depth=4, hide_emitters=True)
    pt = PathTracer(s, EmbreeTracer(s))
    ma, sa = _stats(lambda sd: pt.render(128, sd).images()["rgb"], range(6))
    it = _tree(s, {"x": {"type": "identity"}}, [{"bsdf": b, "style": "x"} for b in ("white", "red", "green")],
              inner=(2, 1))
    mb, sb = _stats(lambda sd: it.render(32, sd).images()["rgb"], range(100, 106))
    z = (mb - ma) / np.sqrt(sa**2 + sb**2)
    assert abs(z.mean()) < 0.35 and np.mean(np.abs(z) > 4) < 0.02
    # The image means agree within 4 of their standard errors (from the per-pixel spreads).
    se = np.sqrt((sa**2 + sb**2).sum(axis=(0, 1))) / (sa.shape[0] * sa.shape[1])
    assert np.all(np.abs(mb.mean(axis=(0, 1)) - ma.mean(axis=(0, 1))) < 4 * se), (mb.mean((0, 1)), ma.mean((0, 1)), se)
    a = pt.render(4, 0).images()["albedo"]
    b = it.render(4, 0).images()["albedo"]
    assert np.allclose(a, b, atol=1e-6)
    # The textured white: not one constant colour over the back wall.
    assert np.ptp(a[2:6, 2:6].reshape(-1, 3), axis=0).max() > 0.1


def test_albedo_lines_follow_the_edges_of_a_checkerboard(tmp_path):
    """Feature lines of the albedo metric on a checkerboard plane seen head-on lie on the
    checker's edges (where its value changes), and nowhere else."""
    import yaml

    from nlnrc_style.render import RenderOptions, integrator_of, resolve_run

    cells = 4
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
             "sensor": {"type": "perspective", "fov": 40,
                        "to_world": {"lookat": {"origin": [0, 0, 2.0], "target": [0, 0, 0], "up": [0, 1, 0]}},
                        "film": {"type": "hdrfilm", "width": 64, "height": 64}},
             "plane": {"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": {
                 "type": "checkerboard", "color0": 0.8, "color1": 0.1, "to_uv": {"scale": cells / 2}}}},
             "sky": {"type": "constant", "radiance": 0.2}}
    white = {"type": "constant", "colour": [1.0, 1.0, 1.0]}
    line = {"metric": "albedo", "stencil": {"type": "disk", "radius": 1.5}, "comparisons": 16, "appearance": white}
    cfg = {"scene": scene, "lines": {"types": [line], "reference_width": None, "n_aux": 16}}
    path = tmp_path / "lines.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run = resolve_run(str(path), RenderOptions(spp=8, width=64, height=64, seed=3))
    img = integrator_of(run).render(8, 1).images()["rgb"][..., 0]
    # Pixel centres -> the plane (z = 0) -> checker coordinate; distance to the nearest edge in px.
    sc = run.scene
    half = np.tan(np.radians(20.0)) * 2.0  # the plane's half extent in view at z = 0
    x = (np.arange(64) + 0.5) / 64 * 2 - 1
    px = x * half  # world x (and -y) of each pixel column (row)
    # checker u = (x + 1) / 2 * cells / 2 ... edges where (x + 1) * cells / 4 is a multiple of 1/2
    edge_pitch = 2.0 / cells  # world units between edges of the checker (u from 0 to cells/2 over 2)
    to_edge = np.abs((px + 1.0) / edge_pitch - np.round((px + 1.0) / edge_pitch)) * edge_pitch
    px_per_world = 64 / (2 * half)
    dcol = to_edge * px_per_world
    dist = np.minimum(dcol[None, :], dcol[:, None])
    inside = (np.abs(px)[None, :] < 0.95) & (np.abs(px)[:, None] < 0.95)
    got = img > 0.5
    assert got[inside & (dist < 1.0)].mean() > 0.6
    assert got[inside & (dist > 3.0)].mean() < 0.02
    assert sc.textured


def test_textured_area_light_looks_its_radiance_up_at_the_point(image):
    """An area light whose radiance is a texture: the scene keeps the texture (em_pos[e, 0] its
    index, the radiance its mean), and light sampling brings the texture's value at the sampled
    point's uv (a rectangle's (x + 1) / 2, (y + 1) / 2), as does a hit seen directly."""
    from nlnrc_style.kernels import path_kernels as K
    from nlnrc_style.scene.textures import parse_texture

    tex = {"type": "bitmap", "filename": image}
    d = _uv_scene({"type": "rectangle", "emitter": {"type": "area", "radiance": tex}})
    sc = load_scene_dict(d)
    t = int(sc.em_pos[0, 0])
    assert t >= 0 and np.allclose(sc.emitter_radiance[0], parse_texture(tex, "t", ".").mean())
    n = 64
    p = np.tile([0.0, 0.0, 2.0], (n, 1))
    frame = np.broadcast_to(np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]), (n, 3, 3)).copy()
    wo_l = np.tile([0.0, 0.0, 1.0], (n, 1))
    lit = load_scene_dict({**d, "floor": {"type": "rectangle", "to_world": {"translate": [0, 0, 2]},
                                          "bsdf": {"type": "diffuse"}}})
    key = np.arange(n, dtype=np.uint64) * np.uint64(7919)
    mat = np.full(n, lit.shape_material[1], np.int64)  # the floor above the light, facing it
    fw, le, ytri, y, *_, valid = K.light_terms(key, 0, p, frame[:, 2].copy(), frame, wo_l, mat, np.ones((n, 3)),
                                               lit.mats, lit.lights, lit.geo, lit.extent)
    assert valid.sum() > n // 2
    uv = (y[valid, :2] + 1.0) / 2.0
    want = TK.eval_textures(np.full(valid.sum(), t), uv[:, 0], uv[:, 1], lit.mats.tex.meta, lit.mats.tex.data)
    np.testing.assert_allclose(le[valid], want, rtol=1e-9)
    assert np.ptp(le[valid], axis=0).max() > 0.1  # the texture varies over the light
