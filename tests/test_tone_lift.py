"""Lifting vertices to image coordinates (nlnrc_style.tone, S2.2-S2.3): the anchor prefix tree,
the candidate search and the inversion, against answers known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from nlnrc_style.kernels import tone_fit as TF
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.tone.anchors import build_anchors
from nlnrc_style.tone.lift import Lifter, initial_state
from nlnrc_style.tone.params import ToneConfig
from nlnrc_style.tracing import EmbreeTracer, spawn_origin

W, H = 160, 120


def scene_with(mirror: dict) -> dict:
    return {
        "type": "scene",
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": {"lookat": {"origin": [0, 0.4, 4.0], "target": [0, 0.0, 0], "up": [0, 1, 0]}},
                   "film": {"type": "hdrfilm", "width": W, "height": H}},
        "mirror": {**mirror, "bsdf": {"type": "conductor"}},
        # a wall behind the camera: what the mirror shows
        "wall": {"type": "rectangle", "to_world": [{"translate": [0, 0, 6.0]}, {"rotate": {"axis": [0, 1, 0],
                                                                                            "angle": 180}},
                                                   {"scale": 8}],
                 "bsdf": {"type": "diffuse"}},
        "sky": {"type": "constant", "radiance": [1, 1, 1]},
    }


PLANE = {"type": "rectangle", "to_world": [{"scale": 3}]}
SPHERE = {"type": "sphere", "center": [0, 0, 0], "radius": 1.2}


def mirror_paths(sc, tr, s):
    """Trace camera -> mirror -> wall from film positions s (n, 2) through the pinhole.
    Returns (x, prev, wo, normal, shapes (n, 2), ok (n,))."""
    cam = sc.camera
    o, d, tmax = cam.generate_rays(s[:, 0] / W, s[:, 1] / H, None)
    h1 = tr.intersect(o, d, tmax)
    ok = h1.tri >= 0
    p1 = o + h1.t[:, None] * d
    t1 = np.where(ok, h1.tri, 0)
    from nlnrc_style.kernels import path_kernels as K

    n1 = K.shading_normals(t1, h1.u, h1.v, np.ascontiguousarray(d), sc.geo)
    r = d - 2.0 * np.einsum("ij,ij->i", d, n1)[:, None] * n1
    o2 = spawn_origin(p1, sc.tri_ng[t1], r, sc.extent)
    h2 = tr.intersect(o2, r)
    ok &= h2.tri >= 0
    t2 = np.where(h2.tri >= 0, h2.tri, 0)
    x = o2 + h2.t[:, None] * r
    shapes = np.stack([sc.tri_shape[t1], sc.tri_shape[t2]], axis=1).astype(np.int64)
    ok &= shapes[:, 0] == 0
    n2 = K.shading_normals(t2, h2.u, h2.v, np.ascontiguousarray(r), sc.geo)
    return x, o2, -r, n2, shapes, ok


def lift_at(lifter, sc, tr, s_true, s_query):
    x, prev, wo, nrm, shapes, ok = mirror_paths(sc, tr, s_true)
    x, prev, wo, nrm, shapes = x[ok], prev[ok], wo[ok], nrm[ok], shapes[ok]
    tone = initial_state(len(x))
    rows = np.arange(len(x))
    lifter.walk(tone, rows, shapes[:, 0], np.ones(len(x), bool))
    lifter.walk(tone, rows, shapes[:, 1], np.zeros(len(x), bool))
    s, used, ext = lifter.lift(x, wo, prev, nrm, tone, s_query[ok], 1)
    return s, used, ext, ok


@pytest.fixture(scope="module")
def plane():
    sc = load_scene_dict(scene_with(PLANE))
    tr = EmbreeTracer(sc)
    return sc, tr, build_anchors(sc, tr, ToneConfig(closed_form=False, reference_width=W, search_radius=40.0))


@pytest.fixture(scope="module")
def sphere():
    sc = load_scene_dict(scene_with(SPHERE))
    tr = EmbreeTracer(sc)
    return sc, tr, build_anchors(sc, tr, ToneConfig(closed_form=False, reference_width=W, search_radius=40.0))


def test_prefix_tree_separates_mirror_paths(plane):
    sc, _, a = plane
    # camera -> mirror, camera -> wall? (the wall is behind the camera: not seen), mirror -> wall
    assert a.child[0, 0] > 0 and a.child[a.child[0, 0], 1] > 0
    node = a.child[a.child[0, 0], 1]
    sl = slice(a.node_start[node], a.node_start[node] + a.node_count[node])
    assert np.all(a.depth[sl] == 1) and a.node_count[node] > 1000
    # every anchor of that node lies on the wall (z = 6)
    assert np.allclose(a.pos[sl, 2], 6.0, atol=1e-4)


def test_planar_mirror_inverts_to_the_analytic_reflection(plane):
    sc, tr, a = plane
    lifter = Lifter(sc, a, ToneConfig(closed_form=False, reference_width=W, search_radius=40.0))
    rng = np.random.default_rng(1)
    s_true = np.stack([rng.uniform(30, W - 30, 400), rng.uniform(30, H - 30, 400)], axis=1)
    # the query path's own pixel is off by up to 15 px (a rough reflection's spread)
    s_query = s_true + rng.uniform(-15, 15, s_true.shape)
    s, used, ext, ok = lift_at(lifter, sc, tr, s_true, s_query)
    assert ok.mean() > 0.9
    # the analytic answer: mirror the wall point across the plane z = 0 and project it
    x, *_ = mirror_paths(sc, tr, s_true[ok])
    x_img = x * np.array([1, 1, -1])
    analytic = sc.camera.project(x_img)
    assert np.allclose(analytic, s_true[ok], atol=1e-3)
    assert np.all(used == TF.MLS_LINEAR)
    err = np.linalg.norm(s - analytic, axis=1)
    assert err.max() < 0.05, err.max()


def test_spherical_mirror_error_under_half_a_pixel_where_interpolating(sphere):
    sc, tr, a = sphere
    lifter = Lifter(sc, a, ToneConfig(closed_form=False, reference_width=W, search_radius=40.0))
    rng = np.random.default_rng(2)
    s_true = np.stack([rng.uniform(50, 110, 600), rng.uniform(30, 90, 600)], axis=1)
    s_query = s_true + rng.uniform(-8, 8, s_true.shape)
    s, used, ext, ok = lift_at(lifter, sc, tr, s_true, s_query)
    assert ok.sum() > 300
    inter = ~ext & (used == TF.MLS_LINEAR)
    assert inter.mean() > 0.8
    err = np.linalg.norm(s - s_true[ok], axis=1)
    assert np.all(np.isfinite(s))
    assert err[inter].max() < 0.5, err[inter].max()


def test_fit_method_and_distance_choices_all_invert_the_plane(plane):
    sc, tr, a = plane
    rng = np.random.default_rng(3)
    s_true = np.stack([rng.uniform(40, W - 40, 100), rng.uniform(30, H - 30, 100)], axis=1)
    for method, tol in (("mls_quadratic", 0.05), ("mls_mixed", 0.05), ("barycentric", 0.2), ("moebius", 0.5),
                        ("mvc", 0.6), ("nearest", 1.0)):
        for distance in ("angular", "minimum", "plane"):
            cfg = ToneConfig(closed_form=False, reference_width=W, search_radius=40.0, method=method,
                             distance=distance)
            s, used, ext, ok = lift_at(Lifter(sc, a, cfg), sc, tr, s_true, s_true + 5.0)
            err = np.linalg.norm(s - s_true[ok], axis=1)
            assert np.median(err) < tol, (method, distance, np.median(err))


def test_no_compatible_prefix_falls_back_to_the_first_edge(plane):
    sc, tr, a = plane
    lifter = Lifter(sc, a, ToneConfig(closed_form=False))
    tone = initial_state(3)
    tone[:, 0] = -1
    pix = np.array([[10.0, 20.0], [30.5, 40.5], [1.0, 2.0]])
    p = np.array([[0.0, 0.0, 6.0]] * 3)
    s, used, _ = lifter.lift(p, np.array([[0, 0, -1.0]] * 3), np.zeros((3, 3)), np.array([[0, 0, -1.0]] * 3), tone,
                             pix, 1)
    assert np.array_equal(s, pix) and np.all(used == TF.FIRST_EDGE)


def test_closed_form_for_seen_and_camera_specular_vertices(plane):
    sc, tr, a = plane
    lifter = Lifter(sc, a, ToneConfig())
    rng = np.random.default_rng(4)
    s_true = np.stack([rng.uniform(0, W, 50), rng.uniform(0, H, 50)], axis=1)
    o, d, _ = sc.camera.generate_rays(s_true[:, 0] / W, s_true[:, 1] / H, None)
    h = tr.intersect(o, d)
    ok = h.tri >= 0
    p = (o + h.t[:, None] * d)[ok]
    tone = initial_state(len(p))
    s, used, _ = lifter.lift(p, -d[ok], o[ok], -d[ok], tone, s_true[ok] + 3.0, 0)
    assert np.all(used == TF.CLOSED_FORM)
    assert np.allclose(s, s_true[ok], atol=1e-6)
    # through the mirror by delta events only: the path's own film position
    s2, used2, ext2, ok2 = lift_at(lifter, sc, tr, s_true, s_true)
    assert np.all(used2 == TF.MLS_LINEAR)  # walked with a non-delta last edge
    tone = initial_state(2)
    s3, used3, _ = lifter.lift(np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 3)), np.ones((2, 3)), tone,
                               np.array([[5.0, 6.0], [7.0, 8.0]]), 2)
    assert np.array_equal(s3, [[5.0, 6.0], [7.0, 8.0]]) and np.all(used3 == TF.CLOSED_FORM)


def test_anchor_region_limits_the_prepass(plane):
    sc, tr, _ = plane
    a = build_anchors(sc, tr, ToneConfig(anchor_region=(0.0, 0.0, 0.5, 1.0)))
    assert len(a) and a.s[:, 0].max() < W / 2


@pytest.mark.parametrize("sensor", [{"type": "perspective", "fov": 45},
                                    {"type": "thinlens", "fov": 30, "aperture_radius": 0.2, "focus_distance": 3.0},
                                    {"type": "orthographic"}])
def test_projection_paths_start_on_the_cameras_lens_centre_rays(sensor):
    """The prepass's compiled camera (kernels.anchor_kernels.lens_centre_rays) gives the rays of
    Camera.generate_rays without a lens sample, for pinhole, thin-lens and orthographic cameras."""
    from nlnrc_style.kernels import anchor_kernels as AK

    d = scene_with(PLANE)
    d["sensor"] = {**{k: v for k, v in d["sensor"].items() if k != "fov"}, **sensor}
    cam = load_scene_dict(d).camera
    s = np.random.default_rng(0).uniform(0, 1, (500, 2)) * [W, H]
    want = cam.generate_rays(s[:, 0] / W, s[:, 1] / H, None)
    got = AK.lens_centre_rays(s, W, H, cam.tan_x, cam.tan_y, cam.R, cam.origin, cam.near_clip, cam.far_clip,
                              cam.kernel_aperture, cam.focus_distance)
    o, d, o32, d32, tmax = got
    np.testing.assert_allclose(o, want[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(d, want[1], rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(o32, o.astype(np.float32))
    np.testing.assert_array_equal(d32, d.astype(np.float32))
    assert tmax.dtype == np.float32
    np.testing.assert_allclose(tmax, want[2], rtol=1e-6)


def _fresnel(cos_i, eta=1.5):
    """Unpolarized Fresnel reflectance of a ray entering a dielectric of relative IOR eta."""
    ct = np.sqrt(1.0 - (1.0 - cos_i**2) / eta**2)
    a_s = (cos_i - eta * ct) / (cos_i + eta * ct)
    a_p = (eta * cos_i - ct) / (eta * cos_i + ct)
    return 0.5 * (a_s**2 + a_p**2)


def test_branches_below_the_min_weight_are_not_followed_through_glass():
    # A glass ball (shape 0) in front of the wall behind the camera (shape 1): its mirror branch
    # carries F of the path's weight, the refraction branch 1 - F.
    d = scene_with(SPHERE)
    d["mirror"]["bsdf"] = {"type": "dielectric", "int_ior": 1.5}
    sc = load_scene_dict(d)
    tr = EmbreeTracer(sc)

    def reflected_to_wall(a):
        """Anchors camera -> ball -> (mirror branch) -> wall: positions and the F of their ball hit."""
        node = a.child[a.child[0, 0], 1]
        if node < 0:
            return np.zeros((0, 3)), np.zeros(0)
        sl = slice(a.node_start[node], a.node_start[node] + a.node_count[node])
        r = a.pos[sl] - a.prev[sl]
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        n = a.prev[sl] / np.linalg.norm(a.prev[sl], axis=1, keepdims=True)  # the ball is at the origin
        return a.pos[sl], _fresnel(np.abs(np.sum(r * n, axis=1)))

    full = build_anchors(sc, tr, ToneConfig(reference_width=W, max_depth=4, min_branch_weight=0.0))
    pos_full, f_full = reflected_to_wall(full)
    # Head-on the ball reflects 4 % (F = 0.04), more towards its rim: cut at the median F.
    assert len(f_full) > 1000 and 0.039 < f_full.min() < 0.041
    cut_at = float(np.median(f_full))
    cut = build_anchors(sc, tr, ToneConfig(reference_width=W, max_depth=4, min_branch_weight=cut_at))
    assert cut.rays < 0.8 * full.rays and len(cut) < len(full)
    pos_cut, f_cut = reflected_to_wall(cut)
    # Only the mirror branches with F >= the cut reach the wall, and they are those of the full prepass.
    # (F here is rebuilt from the spawned origin and the analytic normal: a few 1e-4 off the kernel's.)
    tol = 3e-4
    assert np.all(f_cut >= cut_at - tol)
    assert np.count_nonzero(f_full >= cut_at + tol) <= len(pos_cut) <= np.count_nonzero(f_full >= cut_at - tol)
    key = {tuple(np.round(p, 9)) for p in pos_full}
    assert all(tuple(np.round(p, 9)) in key for p in pos_cut)
    # The refraction branch (weight 0.96 head-on) goes on: every camera ray on the ball goes inside.
    inside = cut.child[cut.child[0, 0], 0]
    assert inside > 0 and cut.node_count[inside] == full.node_count[full.child[full.child[0, 0], 0]]
    # The default cut (1 %) drops the chains of internal reflections (0.96 x 0.04 x 0.04 head-on)
    # and keeps the single ones.
    default = build_anchors(sc, tr, ToneConfig(reference_width=W, max_depth=4))
    assert cut.rays < default.rays < full.rays
    assert default.node_count[default.child[0, 0]] == full.node_count[full.child[0, 0]]


def _glass_run(width=64, height=48):
    import os

    from nlnrc_style.render import RenderOptions
    from nlnrc_style.resolved_run import resolve_run

    cfg = os.path.join(os.path.dirname(__file__), "..", "configs", "tone-halftone-mirror-glass.yaml")
    return resolve_run(cfg, RenderOptions(width=width, height=height, progress=False), "render")


def test_prefix_nodes_are_numbered_by_their_first_row(monkeypatch):
    """The prepass traces a depth in chunks on two threads and numbers each chunk's prefix nodes
    when the chunks before it are done (whichever thread finishes them); the numbering must be
    that of one row at a time: a node's id is the order in which its (parent, shape) key first
    appears in row order, depth by depth (checked against a dict). Chunks of 128 rays at 64x48
    through glass: dozens per depth, finishing out of order on the pool. The anchor cache must
    equal the one built from a single chunk per thread, array for array."""
    from nlnrc_style.kernels import anchor_kernels as AK
    from nlnrc_style.tone import anchors as A

    run = _glass_run()
    sc = run.scene
    whole = build_anchors(sc, run.tracer, run.cfg.tone)
    calls = []
    nodes = AK.chunk_nodes

    def record(a, b, tri, tri_shape, node, *rest):
        out = nodes(a, b, tri, tri_shape, node, *rest)
        child = rest[-1]
        calls.append((a, tri[a:b].copy(), node[a:b].copy(), child[a:b].copy()))
        return out

    monkeypatch.setattr(AK, "chunk_nodes", record)
    monkeypatch.setattr(A, "_TRACE_CHUNK", 128)
    a = build_anchors(sc, run.tracer, run.cfg.tone)  # keep = every shape: one record per hit
    ids = {}
    tri_shape = np.asarray(sc.geo.tri_shape)
    starts = []
    for start, tri, node, got in calls:
        starts.append(start)
        hit = tri >= 0
        want = [ids.setdefault((int(p), int(sh)), len(ids) + 1) for p, sh in zip(node[hit], tri_shape[tri[hit]],
                                                                                 strict=True)]
        np.testing.assert_array_equal(got[hit], want)
    assert len(ids) + 1 == a.n_nodes and len(calls) > 4 * run.cfg.tone.max_depth
    assert sum(s == 0 for s in starts) >= 4  # several depths, each numbered from its first chunk on
    for name, v in vars(whole).items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(getattr(a, name), v, err_msg=name)


def test_a_failing_prepass_chunk_raises_and_leaves_no_thread_waiting(monkeypatch):
    """An error in one chunk's stage (here the records' write of the fifth chunk) reaches the
    caller; no later chunk is numbered after it, and the tracer's pool still serves the next
    prepass, which builds the same cache as before."""
    from nlnrc_style.kernels import anchor_kernels as AK
    from nlnrc_style.tone import anchors as A

    run = _glass_run()
    sc = run.scene
    good = build_anchors(sc, run.tracer, run.cfg.tone)
    write = AK.chunk_write
    seen = []

    def failing(*args):
        seen.append(args[0])
        if len(seen) == 5:
            raise FloatingPointError("chunk five")
        return write(*args)

    monkeypatch.setattr(A, "_TRACE_CHUNK", 256)
    monkeypatch.setattr(AK, "chunk_write", failing)
    with pytest.raises(FloatingPointError, match="chunk five"):
        build_anchors(sc, run.tracer, run.cfg.tone)
    assert len(seen) == 5  # chunk 6 on was never numbered or written
    monkeypatch.setattr(AK, "chunk_write", write)
    again = build_anchors(sc, run.tracer, run.cfg.tone)
    np.testing.assert_array_equal(again.pos, good.pos)
    np.testing.assert_array_equal(again.node_start, good.node_start)
